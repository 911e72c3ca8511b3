"""VtkWriter (warp_dem/vtk.py): ParaView .vtp/.pvd output. The format is checked three ways: through
read_vtp, by decoding the XML and base64 by hand here, and (when the vtk wheel is installed) by VTK's own
reader, the one ParaView uses."""

import base64
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from warp_dem import vtk as vtk_module
from warp_dem.vtk import VtkWriter, read_pvd, read_vtp

TET_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TET_T = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
Q_Z90 = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))  # (x, y, z, w): 90 degrees about +z


def spheres(rng, n, first_id=0):
    """Awkward float64 values (not float32-representable, wide exponents) so any narrowing shows."""
    scale = 10.0 ** rng.integers(-8, 8, size=(n, 1))
    return dict(ids=np.arange(first_id, first_id + n, dtype=np.int64) * 7919 + 2**40,
                positions=rng.normal(size=(n, 3)) * scale, radii=rng.uniform(1e-4, 1e-2, n) / 3.0,
                velocities=rng.normal(size=(n, 3)) / 7.0, angular_velocities=rng.normal(size=(n, 3)) * 1e3,
                materials=rng.integers(0, 5, n))


def cells(polys):
    connectivity, offsets = polys
    return np.split(connectivity, offsets[:-1]) if len(offsets) else []


def test_round_trip_three_frames_with_changing_n(tmp_path):
    rng = np.random.default_rng(1)
    times = [0.0, 0.1, 0.1 + 0.2]  # 0.30000000000000004: the pvd must keep it exactly
    frames = [spheres(rng, n, first_id=i * 100) for i, n in enumerate((50, 0, 7))]
    with VtkWriter(tmp_path / "out") as w:
        for k, (t, f) in enumerate(zip(times, frames)):
            assert w.write_frame(t, **f) == k
        assert w.frames == 3
    for k, f in enumerate(frames):
        d = read_vtp(tmp_path / "out" / f"particles_{k:06d}.vtp")
        n = len(f["ids"])
        assert d["points"].dtype == np.float64 and d["points"].shape == (n, 3)
        np.testing.assert_array_equal(d["points"], f["positions"])
        pd = d["point_data"]
        assert sorted(pd) == sorted(["id", "radius", "diameter", "velocity", "angular_velocity", "material"])
        assert pd["id"].dtype == np.int64 and pd["material"].dtype == np.int32
        np.testing.assert_array_equal(pd["id"], f["ids"])
        np.testing.assert_array_equal(pd["radius"], f["radii"])
        np.testing.assert_array_equal(pd["diameter"], 2.0 * f["radii"])
        np.testing.assert_array_equal(pd["velocity"].reshape(n, 3), f["velocities"])
        np.testing.assert_array_equal(pd["angular_velocity"].reshape(n, 3), f["angular_velocities"])
        np.testing.assert_array_equal(pd["material"], f["materials"])
        connectivity, offsets = d["verts"]
        np.testing.assert_array_equal(connectivity, np.arange(n))
        np.testing.assert_array_equal(offsets, np.arange(1, n + 1))
    entries = read_pvd(tmp_path / "out" / "run.pvd")
    assert entries == [(t, 0, f"particles_{k:06d}.vtp") for k, t in enumerate(times)]
    assert 'timestep="0.30000000000000004"' in (tmp_path / "out" / "run.pvd").read_text()
    assert not list((tmp_path / "out").glob("walls_*"))  # no walls: no walls files, no part 1


def test_xml_layout_decoded_by_hand(tmp_path):
    f = spheres(np.random.default_rng(2), 50)
    with VtkWriter(tmp_path, metadata={"command": "warp-dem run --steps 10 --", "note": "a<b & c"}) as w:
        w.write_frame(0.5, **f)
    root = ET.parse(tmp_path / "particles_000000.vtp").getroot()
    assert root.tag == "VTKFile"
    assert (root.get("type"), root.get("byte_order"), root.get("header_type")) == ("PolyData", "LittleEndian", "UInt64")
    piece = root.find("PolyData/Piece")
    assert (piece.get("NumberOfPoints"), piece.get("NumberOfVerts"), piece.get("NumberOfPolys")) == ("50", "50", "0")

    def decode(element, dtype):
        raw = base64.b64decode(element.text)
        assert int.from_bytes(raw[:8], "little") == len(raw) - 8  # the UInt64 header is the byte count
        return np.frombuffer(raw[8:], dtype)

    vel = piece.find("PointData/DataArray[@Name='velocity']")
    assert vel.attrib == {"type": "Float64", "Name": "velocity", "NumberOfComponents": "3", "format": "binary"}
    np.testing.assert_array_equal(decode(vel, "<f8").reshape(50, 3), f["velocities"])
    np.testing.assert_array_equal(decode(piece.find("PointData/DataArray[@Name='id']"), "<i8"), f["ids"])
    np.testing.assert_array_equal(decode(piece.find("PointData/DataArray[@Name='material']"), "<i4"), f["materials"])
    np.testing.assert_array_equal(decode(piece.find("Points/DataArray"), "<f8").reshape(50, 3), f["positions"])
    np.testing.assert_array_equal(decode(piece.find("Verts/DataArray[@Name='offsets']"), "<i8"), np.arange(1, 51))

    pvd = (tmp_path / "run.pvd").read_text()
    root = ET.fromstring(pvd)  # the metadata comment ("--" in it) must not break the XML
    assert [root.get(a) for a in ("type", "byte_order", "header_type")] == ["Collection", "LittleEndian", "UInt64"]
    assert [e.attrib for e in root.find("Collection")] == [
        {"timestep": "0.5", "part": "0", "file": "particles_000000.vtp"}]
    assert pvd.index("<!--") < pvd.index("<VTKFile") and "steps 10" in pvd and "a<b & c" in pvd


def test_vtk_library_reads_the_files(tmp_path):
    """VTK's XML reader is what ParaView runs (meshio reads .vtu but not .vtp, so it cannot check these)."""
    pytest.importorskip("vtkmodules.vtkIOXML")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    def load(path):
        reader = vtkXMLPolyDataReader()
        reader.SetFileName(str(path))
        reader.Update()
        assert reader.GetErrorCode() == 0
        return reader.GetOutput()

    f = spheres(np.random.default_rng(3), 20)
    with VtkWriter(tmp_path, meshes=[("tet", TET_V, TET_T)], planes=[((0, 0, 0), (0, 0, 1))]) as w:
        w.write_frame(0.0, **f, mesh_poses=[(Q_Z90, (1.0, 2.0, 3.0))])
        w.write_frame(1.0, **{k: v[:0] for k, v in f.items()})
    out = load(tmp_path / "particles_000000.vtp")
    assert (out.GetNumberOfPoints(), out.GetNumberOfVerts()) == (20, 20)
    np.testing.assert_array_equal(vtk_to_numpy(out.GetPoints().GetData()), f["positions"])
    np.testing.assert_array_equal(vtk_to_numpy(out.GetPointData().GetArray("velocity")), f["velocities"])
    np.testing.assert_array_equal(vtk_to_numpy(out.GetPointData().GetArray("id")), f["ids"])
    assert load(tmp_path / "particles_000001.vtp").GetNumberOfPoints() == 0
    walls = load(tmp_path / "walls_000000.vtp")
    assert walls.GetNumberOfPolys() == 5
    ours = read_vtp(tmp_path / "walls_000000.vtp")
    np.testing.assert_array_equal(vtk_to_numpy(walls.GetPoints().GetData()), ours["points"])
    np.testing.assert_array_equal(vtk_to_numpy(walls.GetCellData().GetArray("wall")), [0, 1, 1, 1, 1])


def test_walls_pose_reuse_and_disabling(tmp_path):
    f = spheres(np.random.default_rng(4), 3)
    kw = dict(meshes=[("tet", TET_V, TET_T)], planes=[((5.0, 5.0, 0.0), (0.0, 0.0, 1.0))],
              bounds=((0.0, 0.0, 0.0), (2.0, 1.0, 1.0)))
    with VtkWriter(tmp_path / "posed", **kw) as w:
        w.write_frame(0.0, **f, mesh_poses=[(Q_Z90, (1.0, 2.0, 3.0))])
    d = read_vtp(tmp_path / "posed" / "walls_000000.vtp")
    np.testing.assert_array_equal(d["cell_data"]["wall"], [0, 1, 1, 1, 1])
    polys = cells(d["polys"])
    assert [len(c) for c in polys] == [4, 3, 3, 3, 3]
    mesh_pts = d["points"][4:]  # the mesh's vertices follow the quad's
    expected = np.column_stack([-TET_V[:, 1] + 1.0, TET_V[:, 0] + 2.0, TET_V[:, 2] + 3.0])  # R_z(90) v + t by hand
    np.testing.assert_allclose(mesh_pts, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.array(polys[1:]) - 4, TET_T)
    quad = d["points"][polys[0]]
    np.testing.assert_allclose(quad[:, 2], 0.0, atol=1e-15)  # in the plane z = 0
    np.testing.assert_allclose(quad.mean(axis=0), (1.0, 0.5, 0.0), atol=1e-12)  # bounds' centre projected
    edges = np.linalg.norm(np.roll(quad, -1, axis=0) - quad, axis=1)
    np.testing.assert_allclose(edges, 1.2 * 2.0, rtol=1e-12)  # 1.2 x the largest extent
    normal = np.cross(quad[1] - quad[0], quad[2] - quad[1])
    np.testing.assert_allclose(normal / np.linalg.norm(normal), (0, 0, 1), atol=1e-12)  # faces the domain

    d = tmp_path / "static"
    with VtkWriter(d, **kw) as w:
        for k in range(3):
            w.write_frame(0.1 * k, **f)
        w.write_frame(0.3, **f, walls_enabled=[True, False])
        w.write_frame(0.4, **f, walls_enabled=[True, False])
        w.write_frame(0.5, **f, walls_enabled=(True, True))
    assert sorted(p.name for p in d.glob("walls_*")) == ["walls_000000.vtp", "walls_000003.vtp", "walls_000005.vtp"]
    walls = [file for _, part, file in read_pvd(d / "run.pvd") if part == 1]
    assert walls == ["walls_000000.vtp"] * 3 + ["walls_000003.vtp"] * 2 + ["walls_000005.vtp"]
    assert "wall 0: plane\nwall 1: tet\n" in (d / "run.pvd").read_text()  # what the wall numbers mean
    at_rest = read_vtp(d / "walls_000000.vtp")
    np.testing.assert_array_equal(at_rest["points"][4:], TET_V)
    without_mesh = read_vtp(d / "walls_000003.vtp")
    assert len(without_mesh["points"]) == 4
    np.testing.assert_array_equal(without_mesh["cell_data"]["wall"], [0])
    assert [len(c) for c in cells(without_mesh["polys"])] == [4]

    with VtkWriter(tmp_path / "moving", **kw) as w:  # a moving mesh: a new walls file each frame
        for k in range(2):
            w.write_frame(k, **f, mesh_poses=[((0, 0, 0, 1), (0.0, 0.0, 0.1 * k))])
    assert [file for _, part, file in read_pvd(tmp_path / "moving" / "run.pvd") if part == 1] == \
        ["walls_000000.vtp", "walls_000001.vtp"]


def listed_frames(directory):
    """run.pvd's particle entries; it must parse as XML and every file it names must be complete."""
    ET.parse(directory / "run.pvd")
    entries = [e for e in read_pvd(directory / "run.pvd") if e[1] == 0]
    for _, _, file in entries:
        read_vtp(directory / file)
    return [file for _, _, file in entries]


def test_crash_safety(tmp_path, monkeypatch):
    f = spheres(np.random.default_rng(5), 4)
    w = VtkWriter(tmp_path)
    for k in range(2):
        w.write_frame(float(k), **f)
        assert listed_frames(tmp_path) == [f"particles_{i:06d}.vtp" for i in range(k + 1)]

    # A failure before the rename (disk full, kill) leaves run.pvd as it was and the writer usable.
    real_fsync, calls = os.fsync, []

    def failing_fsync(fd):
        calls.append(fd)
        if len(calls) == 2:  # the particles file went through; run.pvd does not
            raise OSError(28, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(vtk_module.os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="No space"):
        w.write_frame(2.0, **f)
    monkeypatch.undo()
    assert w.frames == 2 and listed_frames(tmp_path) == ["particles_000000.vtp", "particles_000001.vtp"]
    assert not list(tmp_path.glob(".*.tmp*"))
    assert w.write_frame(2.0, **f) == 2 and len(listed_frames(tmp_path)) == 3

    # Killed without close(), leaving temporaries: the next writer removes ours and nothing of the user's.
    del w
    (tmp_path / ".particles_000003.vtp.tmp.vtp").write_bytes(b"<VTKFile half")
    (tmp_path / ".run.pvd.tmp.pvd").write_bytes(b"<VTKFile")
    (tmp_path / ".notes.tmp").write_text("the user's")
    w = VtkWriter(tmp_path)
    assert sorted(p.name for p in tmp_path.glob(".*")) == [".notes.tmp"]
    w.write_frame(0.0, **f)
    assert listed_frames(tmp_path) == ["particles_000000.vtp"]


def test_every_file_goes_through_an_fsynced_temporary_and_run_pvd_last(tmp_path, monkeypatch):
    """The mechanism behind crash safety, checked at each rename: the temporary sits beside its target,
    was fsync'ed, and run.pvd only becomes visible once every file it names is in place."""
    real_fsync, real_replace, synced, renamed = os.fsync, os.replace, set(), []

    def fsync(fd):
        st = os.fstat(fd)
        synced.add((st.st_dev, st.st_ino))
        real_fsync(fd)

    def replace(src, dst):
        src, dst = Path(src), Path(dst)
        st = os.stat(src)
        assert (st.st_dev, st.st_ino) in synced
        assert src.parent == dst.parent and src.name == f".{dst.name}.tmp{dst.suffix}"  # files.atomic_path's name
        if dst.name == "run.pvd":
            for _, _, file in read_pvd(src):
                read_vtp(tmp_path / file)
        renamed.append(dst.name)
        real_replace(src, dst)

    monkeypatch.setattr(vtk_module.os, "fsync", fsync)
    monkeypatch.setattr(vtk_module.os, "replace", replace)
    f = spheres(np.random.default_rng(8), 3)
    with VtkWriter(tmp_path, planes=[((0, 0, 0), (0, 0, 1))]) as w:
        w.write_frame(0.0, **f)
        w.write_frame(1.0, **f)
    assert renamed == ["particles_000000.vtp", "walls_000000.vtp", "run.pvd", "particles_000001.vtp", "run.pvd"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(set(renamed))  # no temporary left


def test_sigkill_mid_run_leaves_a_valid_collection(tmp_path):
    """A real kill -9 at an arbitrary point of a writing loop."""
    child = f"""
import numpy as np
import warp_dem.vtk as v
w = v.VtkWriter({str(tmp_path)!r}, planes=[((0, 0, 0), (0, 0, 1))])
for k in range(100000):
    n = 2000 + k
    w.write_frame(k, np.arange(n), np.zeros((n, 3)), np.ones(n), np.zeros((n, 3)), np.zeros((n, 3)),
                  np.zeros(n, int), walls_enabled=[k % 2 == 0])
"""
    root = str(Path(vtk_module.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-c", child], env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if (tmp_path / "run.pvd").exists() and len(read_pvd(tmp_path / "run.pvd")) >= 10:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the writing child exited early"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    entries = read_pvd(tmp_path / "run.pvd")
    assert len(entries) >= 10 and [e[1] for e in entries] == [0, 1] * (len(entries) // 2)
    for t, part, file in entries:
        d = read_vtp(tmp_path / file)
        assert len(d["points"]) == (2000 + int(t) if part == 0 else 4 * (int(t) % 2 == 0))
    VtkWriter(tmp_path)
    assert not list(tmp_path.glob(".*.tmp*"))


@pytest.mark.parametrize("change, message", [
    (dict(positions=np.zeros((4, 3))), r"positions: expected shape \(5, 3\), got \(4, 3\)"),
    (dict(velocities=np.where(np.arange(15).reshape(5, 3) == 7, np.nan, 0.0)),
     r"velocities: expected finite values, got nan at index \(2, 1\)"),
    (dict(radii=np.array([0.1, 0.1, 0.1, 0.0, 0.1])), r"radii: expected values > 0, got 0.0 at index 3"),
    (dict(ids=np.zeros((5, 1), int)), r"ids: expected shape \(N,\), got \(5, 1\)"),
    (dict(materials=np.zeros(5)), r"materials: expected integers, got dtype float64"),
    (dict(angular_velocities=np.full((5, 3), np.inf)), r"angular_velocities: expected finite values, got inf"),
    (dict(time=np.nan), r"time: expected finite values, got nan"),
    (dict(time=-1.0), r"time: expected a value > the previous frame's 0.0, got -1.0"),
    (dict(mesh_poses=[]), r"mesh_poses: expected 1 \(quaternion, translation\) pairs, got 0"),
    (dict(mesh_poses=[((0, 0, 0, 2), (0, 0, 0))]), r"mesh_poses\[0\] quaternion: expected a unit vector"),
    (dict(walls_enabled=[True]), r"walls_enabled: expected 2 booleans \(planes, then meshes\), got 1"),
])
def test_frame_errors_name_the_argument_and_write_nothing(tmp_path, change, message):
    w = VtkWriter(tmp_path, meshes=[("tet", TET_V, TET_T)], planes=[((0, 0, 0), (0, 0, 1))])
    good = dict(time=0.0, **spheres(np.random.default_rng(6), 5))
    w.write_frame(**good)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(ValueError, match=message):
        w.write_frame(**{**good, "time": 1.0, **change})
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before and w.frames == 1


def test_construction_errors(tmp_path):
    missing = tmp_path / "no_such_parent" / "out"
    with pytest.raises(OSError, match=r"directory=.*no_such_parent.*: directory .*no_such_parent' does not exist"):
        VtkWriter(missing)
    assert not missing.parent.exists()  # one level only: the parent is not created
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    with pytest.raises(OSError, match=r"directory=.*a_file' exists and is not a directory"):
        VtkWriter(a_file)
    with pytest.raises(ValueError, match=r"meshes\[0\] triangles: expected indices in \[0, 4\), got 1\.\.4"):
        VtkWriter(tmp_path / "x", meshes=[("tet", TET_V, TET_T + 1)])
    with pytest.raises(ValueError, match=r"planes\[0\] normal: expected a unit vector .* got \[0\.0, 0\.0, 0\.0\]"):
        VtkWriter(tmp_path / "x", planes=[((0, 0, 0), (0, 0, 0))])
    with pytest.raises(ValueError, match=r"bounds: expected shape \(2, 3\), got \(3,\)"):
        VtkWriter(tmp_path / "x", planes=[((0, 0, 0), (0, 0, 1))], bounds=(1, 2, 3))
    with pytest.raises(ValueError, match=r"metadata: expected a dict of str -> str"):
        VtkWriter(tmp_path / "x", metadata={"steps": 10})
    assert not (tmp_path / "x").exists()  # arguments are checked before the directory is made


def test_close_is_idempotent_and_runs_on_exceptions(tmp_path):
    with pytest.raises(RuntimeError, match="inside"):
        with VtkWriter(tmp_path) as w:
            raise RuntimeError("inside")
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write_frame(0.0, **spheres(np.random.default_rng(7), 1))
