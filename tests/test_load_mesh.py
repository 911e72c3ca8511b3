"""wd.load_mesh: STL (binary and ASCII), OBJ and USD files give the same triangles; bad files are named."""

from pathlib import Path

import numpy as np
import pytest

import warp_dem as wd

ASSETS = Path(__file__).resolve().parents[1] / "assets"


def _area(v, t):
    return float(0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum())


def _quad_files(tmp_path):
    """A unit square at z = 1 (two triangles) as ASCII STL, OBJ (one quad face) and USDA (translated)."""
    (tmp_path / "q.stl").write_text(
        "solid q\n"
        " facet normal 0 0 1\n  outer loop\n   vertex 0 0 1\n   vertex 1 0 1\n   vertex 1 1 1\n  endloop\n endfacet\n"
        " facet normal 0 0 1\n  outer loop\n   vertex 0 0 1\n   vertex 1 1 1\n   vertex 0 1 1\n  endloop\n endfacet\n"
        "endsolid q\n")
    (tmp_path / "q.obj").write_text("v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 1 2 3 4\n")
    (tmp_path / "q.usda").write_text('''#usda 1.0
def Xform "World"
{
    double3 xformOp:translate = (0, 0, 1)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    def Mesh "Quad"
    {
        point3f[] points = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
    }
}
''')
    return [tmp_path / f"q.{ext}" for ext in ("stl", "obj", "usda")]


def test_every_format_gives_the_same_square(tmp_path):
    for path in _quad_files(tmp_path):
        v, t = wd.load_mesh(path)
        assert v.shape == (4, 3) and t.shape == (2, 3), path  # welded, fan-triangulated
        assert np.allclose(v[:, 2], 1.0) and abs(_area(v, t) - 1.0) < 1e-12, path
    v, t = wd.load_mesh(tmp_path / "q.obj", scale=0.01, transform=np.diag([1.0, 1.0, 1.0, 1.0]) + np.eye(4, k=3) * 0)
    assert abs(_area(v, t) - 1e-4) < 1e-15


def test_the_shipped_hopper_loads_and_walls_a_scene():
    v, t = wd.load_mesh(ASSETS / "hopper.stl")  # binary STL: 8 triangles, 24 corners welded to 8 vertices
    assert v.shape == (8, 3) and t.shape == (8, 3)
    s = wd.Scene()
    s.add_mesh(v, t, name="hopper")
    s.add_spheres([[0.0, 0.0, 0.05]], 0.007, wd.Material(2500.0, 5e6, 0.3, 0.5, 0.3))  # wider than the outlet
    sim = wd.Simulation(s, check_every=100)
    sim.step(4000)  # it falls into the funnel and is caught by its sloping walls
    assert sim.get("positions")[0, 2] > 0.03 and abs(sim.get("positions")[0, :2]).max() < 0.01


@pytest.mark.parametrize("content, text", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "not a readable mesh file"),
    ("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", r"vertices\[1\]=\[nan"),
    ("v 0 0 0\nv 1 0 0\n", "holds no triangles"),
])
def test_bad_obj_files_are_named(tmp_path, content, text):
    path = tmp_path / "bad.obj"
    path.write_text(content)
    with pytest.raises(ValueError, match=text) as err:
        wd.load_mesh(path)
    assert "bad.obj" in str(err.value)


def test_bad_paths_and_formats(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        wd.load_mesh(tmp_path / "none.stl")
    (tmp_path / "x.ply").write_text("ply\n")
    with pytest.raises(ValueError, match="unknown mesh format '.ply'"):
        wd.load_mesh(tmp_path / "x.ply")
    (tmp_path / "e.usda").write_text('#usda 1.0\ndef Xform "World"\n{\n}\n')
    with pytest.raises(ValueError, match="holds no UsdGeom.Mesh"):
        wd.load_mesh(tmp_path / "e.usda")
    _quad_files(tmp_path)
    with pytest.raises(ValueError, match="no UsdGeom.Mesh at prim_path='/World/Nope'"):
        wd.load_mesh(tmp_path / "q.usda", prim_path="/World/Nope")
    with pytest.raises(ValueError, match="load_mesh: scale=0"):
        wd.load_mesh(tmp_path / "q.obj", scale=0.0)
