"""Periodic axes (``Scene.set_periodic``): a collision across a boundary equals the same one in the middle,
momentum is conserved in a fully periodic box, every touching nearest-image pair is found, positions wrap
and unwrap, scene files and checkpoints keep it, bad periods are named."""

import numpy as np
import pytest

import warp_dem as wd
from warp_dem import scenefile
from warp_dem.options import default_device
from warp_dem.periodic import nearest_image_np

DEVICE = default_device()
GRAIN = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5, rolling_friction=0.05)
R, L = 0.001, 0.02


def _pair(x0, x1):
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(np.array([x0, x1]), R, GRAIN, velocities=np.array([[0.1, 0.0, 0.0], [-0.1, 0.01, 0.0]]),
                  angular_velocities=np.array([[0.0, 0.0, 5.0], [3.0, 0.0, 0.0]]))
    s.set_periodic(x=(0.0, L), y=(0.0, L), z=(0.0, L))
    sim = wd.Simulation(s, device=DEVICE, precision="float64", dt=1e-6)
    sim.step(20_000)
    return sim


def test_a_collision_across_a_boundary_equals_one_in_the_middle():
    middle = _pair([0.008, 0.01, 0.01], [0.0115, 0.0101, 0.0102])
    across = _pair([0.018, 0.01, 0.01], [0.0015, 0.0101, 0.0102])  # the same pair, shifted by 10 mm in x
    v0, v1 = middle.get("velocities"), across.get("velocities")
    assert np.abs(v0[0, 0] - 0.1) > 0.05  # they did collide
    assert np.allclose(v1, v0, rtol=0, atol=1e-9 * 0.1)
    assert np.allclose(across.get("angular_velocities"), middle.get("angular_velocities"), rtol=0, atol=1e-9 * 5)
    shift = across.get("unwrapped_positions") - middle.get("unwrapped_positions")
    assert np.allclose(shift, [[0.01, 0, 0], [-0.01, 0, 0]], rtol=0, atol=1e-12)
    x = across.get("positions")
    assert ((x >= 0.0) & (x < L)).all()


def test_momentum_is_conserved_and_every_touching_image_pair_is_found_in_a_periodic_box():
    rng = np.random.default_rng(4)
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_box_fill((0.0, 0.0, 0.0), (L, L, L), GRAIN, radii=wd.Radii.uniform(0.8 * R, R), count=300, seed=3)
    s.velocities[:] = rng.normal(0.0, 0.1, s.velocities.shape)
    s.set_periodic(x=(0.0, L), y=(0.0, L), z=(0.0, L))
    sim = wd.Simulation(s, device=DEVICE, precision="float64")
    mass = 4.0 / 3.0 * np.pi * sim.get("radii") ** 3 * 2500.0
    p0 = (mass[:, None] * sim.get("velocities")).sum(0)
    crossed = 0
    for _ in range(6):
        sim.step(1000)
        x, r = sim.get("positions"), sim.get("radii")
        i, j = np.triu_indices(len(x), 1)
        d = np.linalg.norm(nearest_image_np(x[i] - x[j], np.full(3, L)), axis=1)
        touching = {(a, b) for a, b in zip(i[d < r[i] + r[j]], j[d < r[i] + r[j]])}
        assert touching == {tuple(p) for p in sim.touching_pairs()}
        crossed = max(crossed, int((np.abs(sim.get("unwrapped_positions") - x) > 0.5 * L).any(1).sum()))
    p1 = (mass[:, None] * sim.get("velocities")).sum(0)
    scale = (mass[:, None] * np.abs(sim.get("velocities"))).sum()
    assert np.abs(p1 - p0).max() < 1e-13 * scale
    assert crossed > 10  # spheres crossed the boundaries


def test_a_periodic_run_resumes_bit_for_bit_and_its_scene_file_keeps_the_periods(tmp_path):
    s = wd.Scene(gravity=(3.0, 0.0, -9.3))  # a chute: gravity along the periodic x
    s.add_plane((0, 0, 0), (0, 0, 1))
    s.add_box_fill((0.0, 0.0, 0.0), (L, L, 0.008), GRAIN, radii=R, count=80, seed=1)
    s.set_periodic(x=(0.0, L), y=(0.0, L))
    sim = wd.Simulation(s, device=DEVICE)
    sim.step(3000)
    sim.save(tmp_path / "c.npz")
    sim.step(3000)
    back = wd.Simulation.load(tmp_path / "c.npz")
    back.step(3000)
    for key in ("positions", "velocities", "unwrapped_positions"):
        assert np.array_equal(sim.get(key), back.get(key)), key
    assert (np.abs(sim.get("unwrapped_positions") - sim.get("positions"))[:, 0] > 0.5 * L).any()  # ran down the chute
    scenefile.write(s, tmp_path / "s.toml")
    assert scenefile.read(tmp_path / "s.toml")[0].periodic == ((0.0, L), (0.0, L), None)


def test_bad_periods_are_named():
    s = wd.Scene()
    s.add_spheres(np.array([[0.002, 0.005, 0.005]]), R, GRAIN)
    with pytest.raises(ValueError, match=r"set_periodic: x=\(0.01, 0\): hi must exceed lo"):
        s.set_periodic(x=(0.01, 0.0))
    with pytest.raises(TypeError, match="set_periodic: y=3.0 must be \\(lo, hi\\)"):
        s.set_periodic(y=3.0)
    with pytest.raises(ValueError, match=r"positions\[0\] = 0.005 m on the periodic axis z is outside its period"):
        s.set_periodic(z=(0.006, 0.02))
    s.set_periodic(x=(0.0, 0.0045))  # (2 x (2 mm + the 0.4 mm skin) = 4.8 mm is the least)
    with pytest.raises(ValueError, match=r"set_periodic: x=\(0, 0.0045\) is 0.0045 m long; allowed: longer than 2 x"):
        wd.Simulation(s, device=DEVICE)


def test_the_cell_stress_is_the_pairs_virial_and_the_kinetic_part():
    """Frictionless elastic spheres on a lattice squeezed by 1 % overlap in a periodic cell: the contact
    stress equals (1/V) sum k_n delta^(3/2) |d| n (x) n over the touching nearest-image pairs (float64
    NumPy); and a gas (no contact) has the kinetic stress sum m u (x) u / V alone."""
    smooth = wd.Material(2500.0, 5e6, 0.3, 1.0, 0.0)
    n, spacing = 6, 2 * R * 0.99
    side = n * spacing
    g = (np.arange(n) + 0.5) * spacing
    x = np.array([[a, b, c] for a in g for b in g for c in g])
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(x, R, smooth)
    s.set_periodic(x=(0.0, side), y=(0.0, side), z=(0.0, side))
    sim = wd.Simulation(s, device=DEVICE, precision="float64")
    pairs = sim.touching_pairs()
    d = nearest_image_np(x[pairs[:, 1]] - x[pairs[:, 0]], np.full(3, side))
    dist = np.linalg.norm(d, axis=1)
    e_star = 5e6 / (2 * (1 - 0.09))
    f = 4.0 / 3.0 * e_star * np.sqrt(R / 2) * (2 * R - dist) ** 1.5
    ref = np.einsum("p,pi,pj->ij", f / dist, d, d) / side**3
    assert len(pairs) == 3 * n**3  # six neighbours each
    stress = sim.stress()
    assert np.allclose(stress, ref, rtol=1e-10, atol=1e-10 * np.abs(ref).max())
    assert stress[0, 0] > 0 and abs(stress[0, 1]) < 1e-9 * stress[0, 0]  # compressive, no shear on a cubic lattice
    gas = wd.Scene(gravity=(0.0, 0.0, 0.0))
    gas.add_spheres(x[::7] * 1.0, 0.3 * R, smooth, velocities=np.random.default_rng(1).normal(0, 0.1, (len(x[::7]), 3)))
    gas.set_periodic(x=(0.0, side), y=(0.0, side), z=(0.0, side))
    sim = wd.Simulation(gas, device=DEVICE, precision="float64")
    m = 4.0 / 3.0 * np.pi * (0.3 * R) ** 3 * 2500.0
    u = sim.get("velocities") - sim.get("velocities").mean(0)
    assert np.allclose(sim.stress(), m * u.T @ u / side**3, rtol=1e-12)
    with pytest.raises(ValueError, match="stress: volume=None needs all three axes periodic"):
        _pair_sim_xy().stress()


def _pair_sim_xy():
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(np.array([[0.005, 0.005, 0.0]]), R, GRAIN)
    s.set_periodic(x=(0.0, L), y=(0.0, L))
    return wd.Simulation(s, device=DEVICE)


def test_a_periodic_box_on_two_threads_keeps_its_bits_and_its_momentum():
    runs = []
    for _ in range(2):
        s = wd.Scene(gravity=(0.0, 0.0, 0.0))
        s.add_box_fill((0.0, 0.0, 0.0), (L, L, L), GRAIN, radii=R, count=250, seed=5)
        s.velocities[:] = np.random.default_rng(2).normal(0.0, 0.1, s.velocities.shape)
        s.set_periodic(x=(0.0, L), y=(0.0, L), z=(0.0, L))
        sim = wd.Simulation(s, device=DEVICE, precision="float64", threads=2)
        p0 = sim.get("velocities").sum(0)
        sim.step(3000)
        assert np.abs(sim.get("velocities").sum(0) - p0).max() < 1e-13 * np.abs(sim.get("velocities")).sum()
        runs.append(sim.get("unwrapped_positions"))
    assert np.array_equal(runs[0], runs[1])


def test_an_inlet_feeds_a_periodic_cell_with_sticky_frozen_company():
    """Periodic axes beside an inlet, a plane, frozen spheres and cohesion: all compiled together, run."""
    sticky = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5, cohesion=wd.SJKR(1e4))
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_plane((0, 0, 0), (0, 0, 1))
    s.add_spheres(np.array([[0.005, 0.005, R], [0.015, 0.015, R]]), R, sticky, fixed=True)
    s.add_inlet((0.002, 0.002, 0.01), (0.018, 0.018, 0.015), R, sticky, rate=1000.0, start=0.0, stop=0.05)
    s.set_periodic(x=(0.0, L), y=(0.0, L))
    sim = wd.Simulation(s, device=DEVICE, capacity=200)
    f = sim.model.features
    assert f.periodic and f.frozen and f.cohesion == "sjkr"
    sim.step(8000)
    x = sim.get("positions")
    assert sim.num_active > 40 and ((x[:, :2] >= 0.0) & (x[:, :2] < L)).all()
    assert np.array_equal(x[sim.get("fixed")], np.array([[0.005, 0.005, R], [0.015, 0.015, R]], dtype=x.dtype))
