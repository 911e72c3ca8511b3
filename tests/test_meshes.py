"""Mesh walls, moving walls and wall loads (issue 11): each against a closed form or an equivalent plane."""

import numpy as np
import pytest

import warp_dem as wd

MAT = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.4, rolling_friction=0.05)
G = 9.81


def grid_floor(n=8, half=0.05, z=0.0):
    """A square of side 2 half at height z as n x n x 2 triangles (every edge and vertex shared)."""
    xs = np.linspace(-half, half, n + 1)
    x, y = np.meshgrid(xs, xs, indexing="ij")
    v = np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]
    t = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            t += [[a, a + n + 1, a + n + 2], [a, a + n + 2, a + 1]]
    return v, np.array(t)


def box_mesh(lo, hi):
    """The closed surface of the box [lo, hi]: 8 vertices, 12 triangles, normals outwards."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]], [hi[0], hi[1], lo[2]], [lo[0], hi[1], lo[2]],
                  [lo[0], lo[1], hi[2]], [hi[0], lo[1], hi[2]], [hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]]])
    t = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5],
                  [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return v, t


def _run(scene, steps, every=500, **kw):
    sim = wd.Simulation(scene, check_every=100, **kw)
    rows = []
    for _ in range(steps // every):
        sim.step(every)
        rows.append(np.r_[sim.get("positions")[0], sim.get("velocities")[0], sim.get("angular_velocities")[0],
                          sim.get("forces")[0]])
    return sim, np.array(rows)


def test_a_triangulated_floor_is_the_plane():
    """A sphere that bounces, slides and rolls across 16 triangle edges and vertices: the same trajectory
    as on the plane, to round-off in float64, and no force spike where it crosses an edge."""
    runs = {}
    for kind in ("plane", "mesh"):
        s = wd.Scene()
        s.add_spheres([[0.0013, -0.021, 0.01]], 0.002, MAT, velocities=[[0.3, 0.17, 0.0]],
                      angular_velocities=[[5.0, 40.0, 3.0]])
        if kind == "plane":
            s.add_plane((0, 0, 0), (0, 0, 1))
        else:
            s.add_mesh(*grid_floor())
        runs[kind] = _run(s, 60_000, every=250, precision="float64", dt=2e-6)[1]
    p, m = runs["plane"], runs["mesh"]
    assert np.ptp(p[:, 0]) > 0.02 and (p[:, 2] < 0.002).any()  # it travelled over several triangles, in contact
    np.testing.assert_allclose(m[:, :3], p[:, :3], rtol=0, atol=1e-15)
    for cols in (slice(3, 6), slice(6, 9)):  # velocities and spins, to round-off of their size
        np.testing.assert_allclose(m[:, cols], p[:, cols], rtol=0, atol=1e-12 * np.abs(p[:, cols]).max())
    scale = np.abs(p[:, 9:]).max()
    assert scale > 0 and np.abs(m[:, 9:] - p[:, 9:]).max() <= 1e-9 * scale  # the force: no jump at any edge


def _one_contact_rebound(point_on_box, direction):
    """Drop a sphere along -direction onto the box mesh at ``point_on_box`` (an edge or a corner); return
    (rebound velocity, impact velocity, the most mesh contacts it had at once)."""
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_mesh(*box_mesh((0, 0, 0), (0.02, 0.02, 0.02)))
    r, v0 = 0.002, 0.5
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    s.add_spheres([np.asarray(point_on_box) + d * (r + 0.001)], r, MAT, velocities=[-v0 * d])
    sim = wd.Simulation(s, check_every=10, precision="float64")
    most = 0
    for _ in range(400):
        sim.step(10)
        most = max(most, int(np.count_nonzero(sim.contacts.mesh_key.numpy()[:4])))
    return sim.get("velocities")[0], -v0 * d, most


@pytest.mark.parametrize("where, direction", [((0.01, 0.02, 0.02), (0, 1, 1)),  # a convex edge, at 45 degrees
                                              ((0.02, 0.02, 0.02), (1, 1, 1))])  # a corner
def test_edge_and_corner_impacts_have_one_contact_and_the_restitution(where, direction):
    v_out, v_in, most = _one_contact_rebound(where, direction)
    assert most == 1  # one contact record, not two or three
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    speed_out = float(v_out @ d)
    assert np.linalg.norm(v_out - speed_out * d) < 1e-9  # back along the normal from the closest point
    assert abs(speed_out / np.linalg.norm(v_in) - MAT.restitution) < 0.02  # e, to the integration error


def test_a_sphere_on_a_shared_edge_rests_on_one_contact():
    s = wd.Scene()
    s.add_mesh(*grid_floor(n=2, half=0.01))  # the sphere sits on the diagonal edge and the centre vertex
    s.add_spheres([[0.0, 0.0, 0.002]], 0.002, MAT)
    sim = wd.Simulation(s, check_every=100, precision="float64")
    sim.step(20_000)
    m = sim.model.mass_np[0]
    assert np.count_nonzero(sim.contacts.mesh_key.numpy()[:4]) == 1
    assert abs(sim.wall_loads()[0]["mean_force"][2] + m * G) < 1e-6 * m * G  # the wall carries mg, once


@pytest.mark.parametrize("how", ["moving plate", "belt"])
def test_a_sphere_on_a_moving_plate_slides_then_rolls_at_2v_over_7(how):
    """Sliding friction mu_k g accelerates the centre and spins the sphere until its contact point moves
    with the plate: t* = 2 V / (7 mu g), then it rolls at 2V/7 (spin 5V/(7R))."""
    v_plate, mu = 0.2, 0.4
    mat = wd.Material(2500.0, 5e6, 0.3, 0.5, mu)
    s = wd.Scene()
    r = 0.002
    if how == "moving plate":
        s.add_plane((0, 0, 0), (0, 0, 1), motion=wd.Motion(linear_velocity=(v_plate, 0.0, 0.0)))
    else:
        s.add_plane((0, 0, 0), (0, 0, 1), surface_velocity=(v_plate, 0.0, 0.0))
    # resting at its static overlap, so the sliding starts at once
    m = 4 / 3 * np.pi * r**3 * 2500.0
    e_star = 5e6 / (2 * (1 - 0.3**2))
    delta = (3 * m * G / (4 * e_star * np.sqrt(r))) ** (2 / 3)
    s.add_spheres([[0.0, 0.0, r - delta]], r, mat)
    sim = wd.Simulation(s, check_every=50, precision="float64", dt=1e-6)
    t_star = 2 * v_plate / (7 * mu * G)
    sim.step(int(round(0.5 * t_star / sim.dt)) // 50 * 50)
    v_half = sim.get("velocities")[0, 0]
    assert abs(v_half - mu * G * sim.time) < 0.03 * mu * G * sim.time  # accelerating at mu g
    sim.step(int(round(1.5 * t_star / sim.dt)) // 50 * 50)
    v, w = sim.get("velocities")[0, 0], sim.get("angular_velocities")[0, 1]
    assert abs(v - 2 * v_plate / 7) < 0.01 * v_plate
    assert abs(-w * r - 5 * v_plate / 7) < 0.01 * v_plate  # rolling: contact point v - omega_y R = V


def _drum(n=48, radius=0.05, length=0.02):
    """The inside of a cylinder about the y axis (its open ends need no wall for one sphere)."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[radius * np.cos(a), np.zeros(n), radius * np.sin(a)]
    v = np.r_[ring + [0, -length / 2, 0], ring + [0, length / 2, 0]]
    t = [[k, (k + 1) % n, n + k] for k in range(n)] + [[(k + 1) % n, n + (k + 1) % n, n + k] for k in range(n)]
    return v, np.array(t)


def test_a_fast_drum_brings_a_sphere_to_co_rotation():
    """omega^2 R = 4.7 g: a sphere thrown along the wall at the drum's speed but not spinning is pinned
    to it; friction spins it up, and rolling resistance (mu_r F_n above the m g R that gravity can exert
    on it as it goes round) stops it rolling relative to the wall: rigid-body co-rotation. The energy
    detector stays quiet with the work the drum does counted (force and rolling couple)."""
    omega, radius, r = 30.0, 0.05, 0.004
    mat = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.8, rolling_friction=0.5)
    s = wd.Scene()
    s.add_mesh(*_drum(n=96, radius=radius), material=mat, motion=wd.Motion(angular_velocity=(0.0, omega, 0.0)))
    x0 = np.array([0.0, 0.0, -(radius - r)])
    s.add_spheres([x0], r, mat, velocities=[np.cross([0.0, omega, 0.0], x0)])
    sim = wd.Simulation(s, check_every=100, precision="float64")
    sim.step(int(0.3 / sim.dt) // 100 * 100)
    x, v, w = sim.get("positions")[0], sim.get("velocities")[0], sim.get("angular_velocities")[0]
    rho = np.hypot(x[0], x[2])
    face = radius * np.cos(np.pi / 96)  # the 96-gon's faces
    assert abs(rho - (face - r)) < 0.01 * r  # on the wall
    np.testing.assert_allclose(v, np.cross([0.0, omega, 0.0], x), rtol=0, atol=0.003 * omega * rho)  # with it
    assert abs(w[1] - omega) < 0.01 * omega and abs(w[0]) + abs(w[2]) < 1e-6  # spinning with it
    assert abs(sim.wall_loads()[0]["mean_torque"][1]) > 0.0


def test_loads_on_the_floor_are_the_weight_of_the_bed():
    s = wd.Scene()
    s.add_plane((0, 0, 0), (0, 0, 1))
    for point, normal in [((-0.01, 0, 0), (1, 0, 0)), ((0.01, 0, 0), (-1, 0, 0)), ((0, -0.01, 0), (0, 1, 0)),
                          ((0, 0.01, 0), (0, -1, 0))]:
        s.add_plane(point, normal)
    s.add_box_fill((-0.01, -0.01, 0.0), (0.01, 0.01, 0.03), MAT, radii=0.0015, count=120, seed=2)
    sim = wd.Simulation(s, check_every=500, precision="float64")
    sim.step(60_000)
    weight = float(np.sum(sim.model.mass_np[:sim.num_active])) * G
    loads = sim.wall_loads()
    total = sum(load["mean_force"][2] for load in loads)
    assert abs(total + weight) < 1e-9 * weight  # at rest: the walls together carry the bed's weight
    assert 0.9 * weight < -loads[0]["mean_force"][2] < 1.1 * weight  # the floor most of it
    np.testing.assert_allclose(loads[0]["force"], loads[0]["mean_force"], rtol=1e-9)  # at rest: now = mean


def test_switching_a_wall_off_and_turning_gravity():
    s = wd.Scene()
    plate = s.add_mesh(*grid_floor(n=2, half=0.01, z=0.01), motion=wd.Motion())  # an orifice plate
    s.add_plane((0, 0, 0), (0, 0, 1))
    s.add_spheres([[0.001, 0.002, 0.012]], 0.002, MAT)
    sim = wd.Simulation(s, check_every=100)
    graphs = sim._graphs
    sim.step(5000)
    assert abs(sim.get("positions")[0, 2] - 0.012) < 1e-4  # resting on the plate
    sim.set_wall(plate, enabled=False)
    sim.step(5000)
    assert sim.get("positions")[0, 2] < 0.0025  # fell through the opening onto the floor
    sim.set_gravity((0.0, 0.0, 9.81))
    sim.step(3000)
    assert sim.get("velocities")[0, 2] > 0.1  # now it falls up
    assert sim._graphs is graphs  # no re-capture
    with pytest.raises(ValueError, match=r"set_wall: wall=5"):
        sim.set_wall(5, enabled=True)
    with pytest.raises(ValueError, match=r"set_gravity: gravity"):
        sim.set_gravity((0.0, np.nan, 0.0))


def test_a_static_scene_refuses_motion_later():
    s = wd.Scene()
    s.add_plane()
    s.add_spheres([[0, 0, 0.01]], 0.002, MAT)
    sim = wd.Simulation(s)
    with pytest.raises(ValueError, match=r"motion=wd.Motion\(\)"):
        sim.set_wall(0, motion=wd.Motion(linear_velocity=(1.0, 0, 0)))


def test_a_blow_up_with_a_moving_wall_is_still_caught():
    s = wd.Scene()
    s.add_plane((0, 0, 0), (0, 0, 1), motion=wd.Motion(linear_velocity=(0.1, 0.0, 0.0)))
    s.add_box_fill((-0.01, -0.01, 0.0), (0.01, 0.01, 0.02), MAT, radii=0.0015, count=40, seed=1)
    sim = wd.Simulation(s, dt=4e-4, check_every=50, max_overlap=1.0)  # dt twice the Rayleigh time
    with pytest.raises(wd.SimulationError) as err:
        sim.step(20_000)
    assert err.value.causes == ("energy",) and len(err.value.particles) == 1  # the energy budget, work counted


def test_bad_meshes_are_named():
    v, t = grid_floor(n=1)
    with pytest.raises(ValueError, match=r"add_mesh: triangles\[0\]=\[0, 9, 1\] has a vertex index out of range"):
        wd.Scene().add_mesh(v, [[0, 9, 1]])
    bad = v.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"add_mesh: vertices\[1\]"):
        wd.Scene().add_mesh(bad, t)
    with pytest.raises(ValueError, match=r"all 1 triangles are degenerate"):
        wd.Scene().add_mesh(v, [[0, 0, 1]])
    with pytest.warns(RuntimeWarning, match=r"dropped 1 degenerate"):
        wd.Scene().add_mesh(v, np.r_[t, [[0, 1, 1]]])
    with pytest.raises(TypeError, match=r"motion"):
        wd.Scene().add_mesh(v, t, motion=(1, 0, 0))


@pytest.mark.filterwarnings("ignore:inlet 0")
def test_inlet_places_nothing_into_a_mesh():
    from warp_dem.walls import distance_to_triangles

    v, t = wd.load_mesh(__import__("pathlib").Path(__file__).parents[1] / "assets" / "hopper.stl")
    s = wd.Scene()
    s.add_mesh(v, t)
    s.add_inlet((-0.02, -0.02, 0.04), (0.02, 0.02, 0.06), 0.002, MAT, rate=1e5, count=100)  # cuts the walls
    sim = wd.Simulation(s, check_every=100)
    sim.step(100)
    x, r = sim.get("positions"), sim.get("radii")
    assert len(x) > 20
    gaps = [distance_to_triangles(p, v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]).min() - rk for p, rk in zip(x, r)]
    assert min(gaps) >= 0.0


def test_distance_to_triangles_matches_brute_force():
    rng = np.random.default_rng(3)
    from warp_dem.walls import distance_to_triangles

    tri = rng.normal(size=(50, 3, 3))
    for p in rng.normal(size=(20, 3)) * 2:
        d = distance_to_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
        # brute force: the nearest of many barycentric samples, never nearer than the exact distance
        w = rng.dirichlet((1, 1, 1), 20000)
        for k in range(0, 50, 7):
            samples = w @ tri[k]
            brute = np.linalg.norm(samples - p, axis=1).min()
            assert d[k] <= brute + 1e-12 and brute - d[k] < 0.05


RESUME = """
import sys
import numpy as np
import warp_dem as wd
sim = wd.Simulation.load(sys.argv[1])
sim.step(int(sys.argv[2]))
np.savez(sys.argv[3], ids=sim.ids(), x=sim.get("positions"), v=sim.get("velocities"), w=sim.get("angular_velocities"),
         loads=sim.wall_loads()[0]["mean_force"])
"""


@pytest.mark.filterwarnings("ignore:inlet 0")
def test_a_run_with_a_moving_mesh_resumes_bit_for_bit(tmp_path):
    import subprocess
    import sys

    def scene():
        s = wd.Scene()
        s.add_mesh(*grid_floor(n=4, half=0.02), motion=wd.Motion(linear_velocity=(0.05, 0.0, 0.0),
                                                                  angular_velocity=(0.0, 0.0, 2.0)))
        s.add_plane((0, 0, -0.01), (0, 0, 1), surface_velocity=(0.0, 0.1, 0.0))
        s.add_inlet((-0.01, -0.01, 0.01), (0.01, 0.01, 0.02), 0.0015, MAT, rate=5000, count=60)
        return s

    steps = 3000
    whole = wd.Simulation(scene(), check_every=100)
    whole.step(2 * steps)
    first = wd.Simulation(scene(), check_every=100)
    first.step(steps)
    first.set_wall(0, motion=wd.Motion(linear_velocity=(-0.05, 0.0, 0.0)))  # changed mid-run...
    whole2 = wd.Simulation(scene(), check_every=100)
    whole2.step(steps)
    whole2.set_wall(0, motion=wd.Motion(linear_velocity=(-0.05, 0.0, 0.0)))
    whole2.step(steps)
    first.save(tmp_path / "c.npz")  # ...and saved with its new motion
    out = tmp_path / "end.npz"
    subprocess.run([sys.executable, "-c", RESUME, str(tmp_path / "c.npz"), str(steps), str(out)], check=True,
                   timeout=300, capture_output=True)
    with np.load(out) as end:
        np.testing.assert_array_equal(end["ids"], whole2.ids())
        for key, name in (("x", "positions"), ("v", "velocities"), ("w", "angular_velocities")):
            np.testing.assert_array_equal(end[key], whole2.get(name))
        np.testing.assert_array_equal(end["loads"], whole2.wall_loads()[0]["mean_force"])
    assert not np.array_equal(whole.get("positions")[:5], whole2.get("positions")[:5])  # the change mattered
