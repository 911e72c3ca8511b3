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


def _mixing_scene():
    """A frictional, rolling, two-material cloud thrown into a box: it mixes, so the cell order decays."""
    rng = np.random.default_rng(4)
    idx = np.stack(np.meshgrid(*[np.arange(5)] * 3, indexing="ij"), -1).reshape(-1, 3)
    x = (idx + 0.5) * 3.9e-3  # touching neighbours from the start
    rolling = wd.Material(2500.0, 5e7, 0.25, 0.6, 0.4, rolling_friction=0.05)
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_spheres(x[:70], rng.uniform(1.7e-3, 2e-3, 70), rolling, velocities=rng.normal(0, 0.4, (70, 3)))
    s.add_spheres(x[70:], 1.6e-3, B, velocities=rng.normal(0, 0.4, (55, 3)))
    side = 5 * 3.9e-3
    s.add_plane()
    for axis in (0, 1):
        n = np.eye(3)[axis]
        s.add_plane(np.zeros(3), n)
        s.add_plane(side * n, -n, material=B)
    return s


def test_resorting_every_rebuild_changes_results_by_round_off_only():
    """The same run, re-sorted after every list build (pairs re-owned, springs flipped where the order of
    a pair's spheres flips) and never re-sorted, in float64: the same contacts and, to round-off, the
    same trajectory. Get a spring's sign or a pair's owner wrong and the runs part at the first re-sort."""
    plain = wd.Simulation(_mixing_scene(), precision="float64", check_every=20)
    sorted_ = wd.Simulation(_mixing_scene(), precision="float64", check_every=20, resort_every=1)
    for _ in range(15):  # 3000 steps, 34 list builds: round-off differences grow to ~1e-15 m by then
        plain.step(200)
        sorted_.step(200)
    assert not np.array_equal(sorted_.state.particle_id.numpy(), plain.state.particle_id.numpy())  # it re-sorted
    assert sorted_.rebuilds == plain.rebuilds
    size = np.abs(plain.get("positions")).max()
    # measured: 4.5e-15 m, 1.9e-12 m/s, 8.7e-10 rad/s (spins up to 217 rad/s); round-off grows ~10x per 400
    # steps here, so these bounds leave a factor 6-35, no more
    for name, atol in (("positions", 1e-12 * size), ("velocities", 5e-11), ("angular_velocities", 3e-8)):
        np.testing.assert_allclose(sorted_.get(name), plain.get(name), rtol=0, atol=atol, err_msg=name)
    pairs = [s.touching_pairs() for s in (plain, sorted_)]  # by id, whatever the storage order
    np.testing.assert_array_equal(pairs[0], pairs[1])
    assert len(pairs[0]) > 10
    assert np.abs(plain.contacts.contact_rolling.numpy()).max() > 0


def test_touching_pairs_are_ids_checked_against_a_numpy_reference():
    sim = wd.Simulation(_mixing_scene(), precision="float64")
    sim.step(300)
    x, r = sim.get("positions"), sim.get("radii")
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    i, j = np.nonzero(np.triu(d < r[:, None] + r[None], 1))  # brute force over every pair, by id
    np.testing.assert_array_equal(sim.touching_pairs(), np.stack([i, j], 1))
