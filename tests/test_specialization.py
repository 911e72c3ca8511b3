"""Specialised kernels (only the physics a scene uses) give the same results as the general kernels."""

import numpy as np
import pytest

import warp_dem as wd


def _scene(material, walls=True):
    rng = np.random.default_rng(3)
    g = np.indices((4, 4, 4)).reshape(3, -1).T * 2.3e-3 + 1.5e-3 + rng.uniform(-1e-4, 1e-4, (64, 3))
    scene = wd.Scene(gravity=(0.0, 0.0, -9.81) if walls else (0.0, 0.0, 0.0))
    scene.add_spheres(g, 1e-3, material, velocities=rng.normal(0.0, 0.2, (64, 3)))
    if walls:
        scene.add_plane()
        scene.add_plane((0, 0, 0), (1, 0, 0))
        scene.add_plane((0.01, 0, 0), (-1, 0, 0))
    return scene


@pytest.mark.parametrize("name, material, walls", [
    ("frictionless gas in a box", wd.Material(2500.0, 5e6, 0.3, 0.9, 0.0), True),
    ("frictional cluster, no walls", wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5), False),
])
def test_specialised_equals_general(name, material, walls):
    runs = []
    for specialize in (True, False):
        sim = wd.Simulation(_scene(material, walls), dt=2e-5, precision="float64", specialize=specialize)
        sim.step(1500)
        runs.append((sim.model.features, sim.get("positions"), sim.get("velocities"),
                     sim.get("angular_velocities")))
    (f_spec, *a), (f_gen, *b) = runs
    assert f_spec != f_gen  # really two different kernels
    assert f_gen.friction and f_gen.walls and f_gen.rolling and not f_gen.single_material
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)
    assert np.abs(a[1]).max() > 0.05  # the particles moved and collided
