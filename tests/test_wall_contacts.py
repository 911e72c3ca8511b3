"""The wall stage (physics/wall_contacts.py): the records its producers write, against a float64 NumPy
reference, and the overflow of the records' fixed capacity."""

import numpy as np
import pytest

import warp_dem as wd
from warp_dem import diagnostics as dg
from warp_dem.scenes.equipment import box_mesh

MAT = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.4)
PLANES = [((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), ((-0.02, 0.0, 0.0), (1.0, 0.0, 0.0)),
          ((0.0, 0.02, 0.0), (0.0, -1.0, 0.0)), ((0.0, 0.0, 0.03), (0.3, 0.0, -1.0))]


def _records(sim):
    """{scene id: [(wall id, normal, overlap, point)] sorted by wall id} from ``sim.wall_contacts()``."""
    w = sim.wall_contacts()
    out = {int(sid): [] for sid in sim.state.particle_id.numpy()[:sim.num_active]}
    for sid, wall, normal, overlap, point in zip(w["particle"], w["wall"], w["normal"], w["overlap"], w["point"]):
        out[int(sid)].append((int(wall), normal, float(overlap), point))
    return {sid: sorted(rows, key=lambda row: row[0]) for sid, rows in out.items()}


def test_plane_records_match_a_float64_reference_for_random_spheres():
    """Spheres scattered near four planes (one tilted), some in the corners: every plane a sphere reaches
    is one record with the plane's unit normal and overlap R - (x - p) . n, no other record."""
    rng = np.random.default_rng(7)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    walls = [scene.add_plane(p, n, MAT) for p, n in PLANES]
    units = [np.asarray(n) / np.linalg.norm(n) for _, n in PLANES]
    x, r = [], []
    while len(x) < 80:  # apart from each other, and no deeper than 0.2 R in any plane (the limit is 0.25)
        xk, rk = rng.uniform((-0.02, -0.01, 0.0), (0.0, 0.02, 0.03)), rng.uniform(0.001, 0.002)
        for k in rng.choice(len(PLANES), size=rng.integers(0, 3), replace=False):  # onto 0, 1 or 2 planes
            n = units[k]
            xk = xk - (np.dot(xk - np.asarray(PLANES[k][0]), n) - rng.uniform(0.85, 1.0) * rk) * n
        gaps = [np.dot(xk - np.asarray(p), n) for (p, _), n in zip(PLANES, units)]
        if min(gaps) > 0.8 * rk and all(np.linalg.norm(xk - xj) > rk + rj for xj, rj in zip(x, r)):
            x.append(xk)
            r.append(rk)
    x, r = np.array(x), np.array(r)
    scene.add_spheres(x, r, MAT)
    sim = wd.Simulation(scene, precision="float64", dt=1e-7)
    got = _records(sim)  # the records of the force pass at t = 0
    touching = 0
    for sid in range(len(x)):
        expected = []
        for k, ((p, _), n) in enumerate(zip(PLANES, units)):
            gap = float(np.dot(x[sid] - np.asarray(p), n))
            if gap < r[sid]:
                expected.append((walls[k], n, r[sid] - gap, x[sid] - gap * n))
        assert len(got[sid]) == len(expected), sid
        for (wall, normal, overlap, point), (w_ref, n_ref, o_ref, c_ref) in zip(got[sid], expected):
            assert wall == w_ref and np.allclose(normal, n_ref, rtol=0, atol=1e-15)
            assert abs(overlap - o_ref) < 1e-15 and np.allclose(point, c_ref, rtol=0, atol=1e-15)
        touching += len(expected)
    assert touching > 10 and any(len(v) >= 2 for v in got.values())  # the test has corners in it


def test_a_sphere_on_a_mesh_edge_and_on_a_corner_has_one_record_each():
    """The mesh producer's rule: one record per smooth surface; at a convex edge and a corner of a box
    mesh, the closest feature is shared by two or three faces, and gives one record, with the normal
    from the closest point on the box to the centre."""
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_mesh(*box_mesh((0.0, 0.0, 0.0), (0.02, 0.02, 0.02)), MAT)
    r = 0.002
    edge = np.array([0.01, -0.0013, 0.0213])  # over the edge y = 0, z = 0.02
    corner = np.array([0.0209, 0.0209, 0.0209])
    scene.add_spheres([edge, corner], r, MAT)
    sim = wd.Simulation(scene, precision="float64", dt=1e-7)
    got = _records(sim)
    for sid, point in [(0, np.array([0.01, 0.0, 0.02])), (1, np.array([0.02, 0.02, 0.02]))]:
        x = np.array([edge, corner][sid])
        assert len(got[sid]) == 1, got[sid]
        _, normal, overlap, c = got[sid][0]
        d = x - point
        assert np.allclose(normal, d / np.linalg.norm(d), rtol=0, atol=1e-12)
        assert abs(overlap - (r - np.linalg.norm(d))) < 1e-15 and np.allclose(c, point, rtol=0, atol=1e-15)


def test_more_touching_walls_than_record_slots_stops_the_run_naming_the_sphere():
    """Five copies of the floor under one sphere: five surfaces for its K_W = 4 slots. The run stops
    with the count, the capacity and the sphere's id, before any force of the fifth is lost silently."""
    scene = wd.Scene()
    for _ in range(dg.WALL_CONTACTS + 1):
        scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), MAT)
    scene.add_spheres([[0.5, 0.0, 0.01], [0.0, 0.0, 0.0099]], 0.01, MAT)
    with pytest.raises(wd.SimulationError, match=rf"particle 1 touches {dg.WALL_CONTACTS + 1} wall surfaces") as err:
        wd.Simulation(scene, dt=1e-6)
    assert "overflow" in err.value.causes and 1 in err.value.particles


def test_the_record_capacity_holds_a_box_corner_of_planes():
    """A sphere in a corner of a box of planes touches three of them: three records, within K_W."""
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    for p, n in [((0, 0, 0), (0, 0, 1)), ((0, 0, 0), (1, 0, 0)), ((0, 0, 0), (0, 1, 0))]:
        scene.add_plane(p, n, MAT)
    scene.add_spheres([[0.0099, 0.0099, 0.0099]], 0.01, MAT)
    sim = wd.Simulation(scene, precision="float64", dt=1e-7)
    assert [row[0] for row in _records(sim)[0]] == [0, 1, 2]
    assert 3 <= dg.WALL_CONTACTS


def test_a_sphere_deep_in_a_mesh_at_the_start_is_named_with_the_wall():
    """Before: the initial-overlap message listed pairs and planes only, and was empty for a mesh."""
    scene = wd.Scene()
    wall = scene.add_mesh(*box_mesh((0.0, 0.0, 0.0), (0.02, 0.02, 0.02)), MAT)
    scene.add_spheres([[0.01, 0.01, 0.0212]], 0.002, MAT)  # 0.4 R into the top face
    with pytest.raises(ValueError, match=rf"sphere 0 overlaps mesh wall {wall} by 0.4 of its radius"):
        wd.Simulation(scene)
