"""Particles by id: ``ids``, ``get`` and ``set`` speak the scene's numbering whatever the storage order."""

import numpy as np
import pytest

import warp_dem as wd

A = wd.Material(2500.0, 5e7, 0.25, 0.6, 0.4)
B = wd.Material(7800.0, 1e8, 0.3, 0.8, 0.3)


def _scene():
    """Spheres added in an order far from the hash grid's, two materials, so storage order != id order."""
    rng = np.random.default_rng(2)
    x = rng.permutation(np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)) * 5e-3
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_spheres(x[:40] + 0.01, rng.uniform(1.5e-3, 2e-3, 40), A)
    s.add_spheres(x[40:] + 0.01, 1.8e-3, B, velocities=rng.normal(0, 0.1, (24, 3)))
    s.add_plane()
    return s


def test_get_returns_rows_in_id_order_whatever_the_storage_order():
    scene = _scene()
    sim = wd.Simulation(scene, precision="float64")
    assert not np.array_equal(sim.state.particle_id.numpy(), np.arange(64))  # storage order is another
    np.testing.assert_array_equal(sim.ids(), np.arange(64))
    np.testing.assert_array_equal(sim.get("positions"), scene.positions)
    np.testing.assert_array_equal(sim.get("velocities"), scene.velocities)
    np.testing.assert_array_equal(sim.get("radii"), scene.radii)
    np.testing.assert_array_equal(sim.get("material"), [0] * 40 + [1] * 24)
    slot_ids = sim.state.particle_id.numpy()
    np.testing.assert_array_equal(sim.state.positions.numpy(), scene.positions[slot_ids])  # raw = storage
    sim.step(200)
    x = sim.get("positions")
    assert np.array_equal(x[slot_ids], sim.state.positions.numpy())


def test_set_writes_by_id_and_restarts_the_energy_budget():
    sim = wd.Simulation(_scene(), precision="float64")
    v = np.zeros((64, 3))
    v[7] = (0.0, 0.0, 0.5)  # one sphere, by id, thrown upwards
    sim.set("velocities", v)
    np.testing.assert_array_equal(sim.get("velocities"), v)
    sim.step(100)  # the injected energy is not a runaway: the budget restarted
    assert sim.get("velocities")[7, 2] > 0.4


def test_set_positions_rebuilds_the_contacts_and_refuses_deep_overlaps():
    sim = wd.Simulation(_scene(), precision="float64")
    x, r = sim.get("positions"), sim.get("radii")
    top = int(np.argmax(x[:, 2] + 1e-9 * np.arange(64)))  # a sphere of the top layer (free space above it)
    k = 3 if top != 3 else 4
    moved = x.copy()
    moved[k] = x[top] + (0.0, 0.0, r[k] + r[top] - 5e-5)  # sphere k now rests on it, 0.05 mm deep
    sim.set("positions", moved)
    np.testing.assert_array_equal(sim.get("positions"), moved)
    assert sim.get("forces")[k, 2] > 0  # the contact is in the list and in the forces: pushed up
    deep = moved.copy()
    deep[k] = x[top]  # at that sphere's centre
    with pytest.raises(ValueError, match=f"spheres {min(k, top)} and {max(k, top)} are at the same centre"):
        sim.set("positions", deep)
    np.testing.assert_array_equal(sim.get("positions"), moved)  # left as it was
    sim.step(10)  # and the refused attempt left no stale error flags


@pytest.mark.parametrize("call, error", [
    (lambda s: s.get("mass"), ValueError), (lambda s: s.set("radii", np.ones(64)), ValueError),
    (lambda s: s.set("velocities", np.zeros((63, 3))), ValueError),
    (lambda s: s.set("velocities", np.full((64, 3), np.nan)), ValueError),
    (lambda s: s.set("velocities", np.ones((64, 3), bool)), TypeError)])
def test_bad_get_and_set_are_named(call, error):
    sim = wd.Simulation(_scene(), precision="float32")
    with pytest.raises(error, match=r"get: name|set: name|set: velocities"):
        call(sim)
