"""Frozen spheres (``add_spheres(fixed=True)``): held at rest, in contacts as spheres of infinite mass, their
load summed by ``Simulation.fixed_load``; kept by scene files and checkpoints; a bad flag named."""

import numpy as np
import pytest

import warp_dem as wd
from warp_dem import scenefile
from warp_dem.options import default_device

DEVICE = default_device()
GRAIN = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5)
SMOOTH = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.0)  # frictionless side walls: the base carries the whole weight
R = 0.001


def _base_scene(count=40):
    s = wd.Scene()
    xs = (np.arange(9) - 4) * 2 * R
    s.add_spheres(np.array([[x, y, R] for x in xs for y in xs]), R, GRAIN, fixed=True)
    for axis in (0, 1):
        for sign in (1, -1):
            n = np.zeros(3)
            n[axis] = sign
            s.add_plane(-n * 9 * R, n, material=SMOOTH)
    s.add_box_fill((-8 * R, -8 * R, 3 * R), (8 * R, 8 * R, 14 * R), GRAIN, radii=R, count=count, seed=1)
    return s


def test_a_bed_on_a_frozen_base_weighs_on_it_and_the_base_never_moves():
    sim = wd.Simulation(_base_scene(), device=DEVICE)
    start = sim.get("positions")[:81]
    sim.set("velocities", np.where(sim.get("fixed")[:, None], 1.0, sim.get("velocities")))  # ignored: frozen
    sim.step(30_000)
    assert np.array_equal(sim.get("positions")[:81], start)
    assert not sim.get("velocities")[:81].any() and not sim.get("angular_velocities")[:81].any()
    assert sim.get("fixed").sum() == 81
    force, torque = sim.fixed_load()
    weight = 40 * 4.0 / 3.0 * np.pi * R**3 * 2500.0 * 9.81
    assert force[2] == pytest.approx(-weight, rel=2e-3)
    assert abs(force[0]) < 1e-3 * weight and abs(force[1]) < 1e-3 * weight
    assert np.isfinite(torque).all()


def test_a_sphere_bounces_off_a_frozen_one_as_off_a_wall():
    """m* is the moving sphere's own (LAMMPS' freeze group): the restitution asked for comes back, to the
    3e-3 that a plane gives at this dt."""
    for e in (0.3, 0.8):
        m = wd.Material(2500.0, 5e6, 0.3, e, 0.0)
        s = wd.Scene(gravity=(0.0, 0.0, 0.0))
        s.add_spheres(np.array([[0.0, 0.0, 0.0]]), R, m, fixed=True)
        s.add_spheres(np.array([[0.0, 0.0, 2 * R + 1e-5]]), R, m, velocities=np.array([[0.0, 0.0, -0.2]]))
        sim = wd.Simulation(s, device=DEVICE, precision="float64", dt=1.6e-6)
        sim.step(30_000)
        assert sim.get("velocities")[1, 2] / 0.2 == pytest.approx(e, rel=3e-3)
        assert not sim.get("velocities")[0].any()
        wall = wd.Scene(gravity=(0.0, 0.0, 0.0))  # the same impact on a plane: the same e to 1e-3
        wall.add_plane((0.0, 0.0, R), (0.0, 0.0, 1.0))
        wall.add_spheres(np.array([[0.0, 0.0, 2 * R + 1e-5]]), R, m, velocities=np.array([[0.0, 0.0, -0.2]]))
        on_wall = wd.Simulation(wall, device=DEVICE, precision="float64", dt=1.6e-6)
        on_wall.step(30_000)
        assert sim.get("velocities")[1, 2] == pytest.approx(on_wall.get("velocities")[0, 2], rel=1e-3)


def test_frozen_spheres_survive_a_checkpoint_and_a_scene_file(tmp_path):
    sim = wd.Simulation(_base_scene(12), device=DEVICE)
    sim.step(1000)
    sim.save(tmp_path / "c.npz")
    sim.step(1000)
    back = wd.Simulation.load(tmp_path / "c.npz")
    assert np.array_equal(back.get("fixed"), sim.get("fixed"))
    back.step(1000)
    assert np.array_equal(back.get("positions"), sim.get("positions"))
    scenefile.write(_base_scene(12), tmp_path / "s.toml")
    scene, _ = scenefile.read(tmp_path / "s.toml")
    assert scene.fixed.sum() == 81 and not scene.fixed[81:].any()
    (tmp_path / "f.toml").write_text('[materials.m]\ndensity = 2500.0\nyoungs_modulus = 5e6\npoisson_ratio = 0.3\n'
                                     'restitution = 0.5\nfriction = 0.5\n[[spheres]]\nmaterial = "m"\n'
                                     'positions = [[0.0, 0.0, 0.0]]\nradii = 0.001\nfixed = true\n'
                                     '[[spheres]]\nmaterial = "m"\npositions = [[0.0, 0.0, 0.003]]\nradii = 0.001\n')
    scene, _ = scenefile.read(tmp_path / "f.toml")
    assert scene.fixed.tolist() == [True, False]


def test_a_bad_fixed_flag_is_named():
    s = wd.Scene()
    with pytest.raises(TypeError, match="add_spheres: fixed='yes' must be True or False"):
        s.add_spheres(np.zeros((1, 3)), R, GRAIN, fixed="yes")
    with pytest.raises(ValueError, match=r"add_spheres: fixed must be True, False or \(2,\) flags"):
        s.add_spheres(np.zeros((2, 3)), R, GRAIN, fixed=[True, False, True])


def test_a_scene_without_frozen_spheres_compiles_without_them():
    s = wd.Scene()
    s.add_spheres(np.zeros((1, 3)), R, GRAIN)
    sim = wd.Simulation(s, device=DEVICE)
    assert not sim.model.features.frozen
    assert sim.fixed_load()[0].tolist() == [0.0, 0.0, 0.0]
