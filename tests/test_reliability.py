"""Silent wrong answers that now stop, and diagnostics that name the real cause (issue: reliability).

Each test of section 1 failed before this change: the run went on with a wrong answer, or the input
was accepted as something else.
"""

import re

import numpy as np
import pytest

import warp_dem as wd
from warp_dem.scenes import drop_scene

STEEL = wd.Material(density=7800.0, youngs_modulus=2.0e11, poisson_ratio=0.3, restitution=0.9, friction=0.3)
R = 0.01


def _head_on(speed, offset=0.0, gap=0.03):
    """Two steel spheres (R = 10 mm) approaching at ``speed`` each, ``gap`` apart, ``offset`` sideways."""
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 0.0], [2 * R + gap, offset, 0.0]], R, STEEL,
                      velocities=[[speed, 0.0, 0.0], [-speed, 0.0, 0.0]])
    return scene


# --- 1. tunnelling ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed, dt", [(100.0, 2e-5), (500.0, 1e-5), (1000.0, 4e-6)])
def test_spheres_that_would_pass_through_each_other_stop_the_run(speed, dt):
    """Before: the pair jumped through each other between two steps and flew on with unchanged speeds
    (e.g. 500 m/s and dt = 1e-5 s: 5 mm per step, the 25 mm gap and 20 mm of overlap crossed unseen).
    Now the list build sees the pair closing faster than max_overlap of the radius per step."""
    sim = wd.Simulation(_head_on(speed), precision="float64", dt=dt, check_every=10)
    with pytest.raises(wd.SimulationError) as err:
        sim.step(200)
    e = err.value
    assert "tunnelling" in e.causes and set(e.particles[:2]) == {0, 1}, (e.causes, e.particles)
    msg = str(e)
    assert re.search(r"particles [01] and [01] approach each other", msg), msg
    assert "lower dt" in msg and e.step is not None and f"at step {e.step}" in msg
    assert e.step <= (0.03 + 2 * R) / (2 * speed * dt) + 1  # before they could have passed


def test_a_sphere_that_outruns_its_radius_per_step_is_stopped_when_built():
    """500 m/s at dt = 1e-4 s is 5 radii per step: caught at t = 0, before anything is integrated."""
    with pytest.raises(wd.SimulationError, match="moves more than its own radius in one step") as err:
        wd.Simulation(_head_on(500.0, gap=0.5), precision="float64", dt=1e-4)
    assert err.value.step == 0 and "tunnelling" in err.value.causes


def test_a_glancing_pass_is_caught_too():
    sim = wd.Simulation(_head_on(300.0, offset=1.5 * R), precision="float64", dt=1e-5, check_every=5)
    with pytest.raises(wd.SimulationError, match="approach each other"):
        sim.step(100)


def test_the_same_collision_at_the_automatic_dt_runs_and_rebounds():
    """The detector does not fire on a resolved collision: 100 m/s head-on at the automatic dt (which
    allows for the initial speeds) rebounds with e = 0.9."""
    sim = wd.Simulation(_head_on(100.0), precision="float64", check_every=100)
    sim.step(int(round(1e-3 / sim.dt)))
    v = sim.get("velocities")[:, 0]
    # the default integrator's restitution error at the automatic dt (t_c/20 or finer) is below 0.29/20 even
    # at e = 0.2 (README, accuracy table); at e = 0.9 it measured 4.9e-4
    assert v[0] == pytest.approx(-90.0, rel=5e-3) and v[1] == pytest.approx(90.0, rel=5e-3)


def test_fifty_times_the_automatic_dt_on_a_pile_stops():
    auto = wd.Simulation(drop_scene(nx=3, layers=2), precision="float64").dt
    sim = wd.Simulation(drop_scene(nx=3, layers=2), precision="float64", dt=50 * auto, check_every=50)
    with pytest.raises(wd.SimulationError):
        sim.step(int(0.3 / sim.dt))


# --- 1. coincident spheres ----------------------------------------------------------------------------------
@pytest.mark.parametrize("radii", [(R, R), (R, 0.3 * R)], ids=["same centre", "concentric"])
def test_coincident_spheres_are_rejected_naming_both(radii):
    """Before: accepted, and never pushed apart (the force pass skipped pairs at distance 0)."""
    scene = wd.Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], R, STEEL)
    scene.add_spheres([[0.0, 0.0, 0.0]], radii[1], STEEL)  # sphere 2 at sphere 0's centre
    with pytest.raises(ValueError, match=r"spheres 0 and 2 are at the same centre"):
        wd.Simulation(scene, precision="float64")


def test_deep_initial_overlap_names_the_pair_and_its_depth():
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [1.5 * R, 0.0, 0.0]], R, STEEL)
    with pytest.raises(ValueError, match=r"spheres 0 and 2 overlap by 0\.5 of the smaller radius"):
        wd.Simulation(scene, precision="float64")


# --- 1. dt that is not a time step --------------------------------------------------------------------------
def test_automatic_dt_that_underflows_to_zero_is_an_error():
    """Before: dt = 0.0 was accepted and the velocities became NaN. density 1e-30 kg/m^3 against
    E = 1e300 Pa puts rho/G below the smallest float64: t_R = 0."""
    odd = wd.Material(density=1e-30, youngs_modulus=1e300, poisson_ratio=0.3, restitution=0.9, friction=0.0)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], R, odd)
    with pytest.raises(ValueError, match=r"dt=0\.0 s \(automatic.*density and youngs_modulus"):
        wd.Simulation(scene, precision="float64")


def test_given_dt_that_rounds_to_zero_in_float32_is_an_error():
    with pytest.raises(ValueError, match=r"dt=1e-50 s \(given\).*float32"):
        wd.Simulation(_head_on(0.0), precision="float32", dt=1e-50)


# --- 1. input that changes meaning --------------------------------------------------------------------------
MEANING = [
    ("radii=True", lambda s: s.add_spheres([[0.0, 0.0, 0.0]], True, STEEL), "radii"),
    ("bool positions", lambda s: s.add_spheres(np.ones((2, 3), bool), R, STEEL), "positions"),
    ("complex positions", lambda s: s.add_spheres(np.zeros((1, 3)) + 1j, R, STEEL), "positions"),
    ("complex velocity", lambda s: s.add_spheres([[0.0, 0.0, 0.0]], R, STEEL, velocities=[[1j, 0, 0]]), "velocities"),
    ("complex friction", lambda s: wd.Material(7800.0, 2e11, 0.3, 0.9, 0.3 + 0j), "friction"),
    ("string density", lambda s: wd.Material("7800", 2e11, 0.3, 0.9, 0.3), "density"),
    ("bool restitution", lambda s: wd.Material(7800.0, 2e11, 0.3, True, 0.3), "restitution"),
    ("max_neighbors=1.5", lambda s: wd.Simulation(s, max_neighbors=1.5), "max_neighbors"),
    ("max_neighbors=True", lambda s: wd.Simulation(s, max_neighbors=True), "max_neighbors"),
    ("check_every=1.5", lambda s: wd.Simulation(s, check_every=1.5), "check_every"),
    ("use_graph='no'", lambda s: wd.Simulation(s, use_graph="no"), "use_graph"),
    ("use_graph=1", lambda s: wd.Simulation(s, use_graph=1), "use_graph"),
    ("specialize='no'", lambda s: wd.Simulation(s, specialize="no"), "specialize"),
    ("dt=True", lambda s: wd.Simulation(s, dt=True), "dt"),
    ("dt complex", lambda s: wd.Simulation(s, dt=1e-6 + 0j), "dt"),
    ("skin='0.1'", lambda s: wd.Simulation(s, skin="0.1"), "skin"),
    ("Simulation('scene')", lambda s: wd.Simulation("scene"), "scene"),
    ("device='tpu'", lambda s: wd.Simulation(s, device="tpu"), "device='tpu'"),
    ("device='cuda:0' without CUDA", lambda s: wd.Simulation(s, device="cuda:0"), "device='cuda:0'"),
    ("device=0", lambda s: wd.Simulation(s, device=0), "device=0"),
]


@pytest.mark.parametrize("what, build, name", MEANING, ids=[m[0] for m in MEANING])
def test_input_that_would_change_meaning_is_rejected(what, build, name):
    if "cuda" in what:
        import warp as wp

        wp.init()
        if wp.is_cuda_available():
            pytest.skip("this machine has CUDA: cuda:0 is a valid device here")
    scene = _head_on(0.0)
    with pytest.raises((TypeError, ValueError), match=re.escape(name)):
        build(scene)


def test_step_true_is_not_one_step():
    sim = wd.Simulation(_head_on(0.0), precision="float64")
    with pytest.raises(TypeError, match="steps"):
        sim.step(True)
    assert sim.steps == 0


# --- 2. derived quantities and capacities -------------------------------------------------------------------
def test_values_whose_derived_quantities_overflow_float32_are_named():
    huge = wd.Material(density=7800.0, youngs_modulus=1e300, poisson_ratio=0.3, restitution=0.9, friction=0.3)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]], R, huge)
    with pytest.raises(ValueError, match="youngs_modulus=1e\\+300.*float32"):
        wd.Simulation(scene, precision="float32")
    big = wd.Scene(gravity=(0.0, 0.0, 0.0))
    big.add_spheres([[0.0, 0.0, 0.0], [1e31, 0.0, 0.0]], 1e30, STEEL)
    with pytest.raises(ValueError, match=r"radii\[0\]=1e\+30.*mass.*float32"):
        wd.Simulation(big, precision="float32")


def test_a_capacity_that_cannot_be_met_names_the_memory():
    with pytest.raises(ValueError, match=r"max_neighbors=1000000000 .*GB"):
        wd.Simulation(_head_on(0.0), max_neighbors=10**9)


# --- 3. diagnostics that point at the real cause -------------------------------------------------------------
def _soft_drop(dt_factor=1.0):
    """A sphere hitting a floor at 5 m/s: E = 1e5 Pa makes the Hertz peak overlap 0.96 R, a physical overlap."""
    soft = wd.Material(density=1000.0, youngs_modulus=1e5, poisson_ratio=0.3, restitution=0.9, friction=0.0)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 1.05 * R]], R, soft, velocities=[[0.0, 0.0, -5.0]])
    scene.add_plane()
    auto = wd.Simulation(scene, precision="float64").dt
    return wd.Simulation(scene, precision="float64", dt=auto * dt_factor, check_every=50)


@pytest.mark.parametrize("dt_factor", [1.0, 0.01])
def test_a_physical_overlap_blames_the_material_not_dt(dt_factor):
    sim = _soft_drop(dt_factor)
    with pytest.raises(wd.SimulationError) as err:
        sim.step(int(round(0.02 / sim.dt)))
    msg = str(err.value)
    assert "material is too soft for this impact speed" in msg and "raise youngs_modulus or max_overlap" in msg, msg
    assert "lower dt" not in msg
    frac = float(re.search(r"expected peak overlap ([0-9.e+-]+) of the radius", msg).group(1))
    m = 1000.0 * 4.0 / 3.0 * np.pi * R**3
    e_star = 1e5 / (1 - 0.3**2)
    assert frac == pytest.approx((15 * m * 25.0 / (16 * e_star * np.sqrt(R))) ** 0.4 / R, rel=5e-3)  # printed .3g


def test_overflow_is_named_as_the_cause_even_when_it_led_to_overlaps():
    """With max_neighbors=2 in a pile the missed pairs interpenetrate; with check_every large the run
    reaches deep overlaps before the host looks. The message must still lead with the overflow."""
    sim = wd.Simulation(drop_scene(nx=4, layers=3), precision="float32", max_neighbors=2, check_every=100_000)
    with pytest.raises(wd.SimulationError) as err:
        sim.step(int(0.5 / sim.dt))
    msg = str(err.value)
    assert msg.startswith("neighbour capacity exceeded") and "max_neighbors=2" in msg, msg
    assert err.value.causes[0] == "overflow"


def _fcc_block(n=3, radius=1e-3, offset=0.0):
    a = 2.0 * np.sqrt(2.0) * radius  # touching spheres
    cells = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 1, 3)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    return ((cells + basis) * a).reshape(-1, 3) + offset


@pytest.mark.parametrize("offset", [0.0, 10.0], ids=["at the origin", "10 m away"])
def test_energy_detector_is_quiet_on_a_float32_packing_at_rest(offset):
    """Before: an FCC block of touching spheres without gravity (energy ~1e-16 J) stopped with a false
    'energy runaway' even at dt/10: round-off of float32 positions moves that much elastic energy."""
    mat = wd.Material(2500.0, 5e7, 0.25, 0.5, 0.5)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres(_fcc_block(offset=offset), 1e-3, mat)
    auto = wd.Simulation(scene, precision="float32").dt
    for factor in (1.0, 0.1):
        sim = wd.Simulation(scene, precision="float32", dt=auto * factor, check_every=100)
        sim.step(3000)
        assert np.isfinite(sim.get("positions")).all()


def test_energy_detector_still_fires_on_a_float32_packing_blowing_up():
    """The floor is the precision's resolution, not a blindfold: the same block squeezed 2 % and run at
    3 t_R gains energy without bound and is stopped."""
    mat = wd.Material(2500.0, 5e7, 0.25, 0.5, 0.5)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres(_fcc_block() * 0.98, 1e-3, mat)
    probe = wd.Simulation(scene, precision="float32")
    sim = wd.Simulation(scene, precision="float32", dt=3.0 * probe.rayleigh_time, check_every=20)
    with pytest.raises(wd.SimulationError):
        sim.step(2000)


def test_simulation_error_leaves_an_inspectable_state():
    sim = wd.Simulation(_head_on(500.0), precision="float64", dt=1e-5, check_every=10)
    with pytest.raises(wd.SimulationError) as err:
        sim.step(100)
    assert sim.steps == 10 and err.value.step <= sim.steps  # state at the end of the checked block
    assert sim.get("positions").shape == (2, 3)


def test_options_come_as_keywords_or_as_one_record_checked_alike():
    scene = _head_on(0.0)
    a = wd.Simulation(scene, precision="float64", max_overlap=0.3)
    b = wd.Simulation(scene, wd.Options(precision="float64", max_overlap=0.3))
    assert a.options == b.options and a.options.dt == a.dt and a.options.integrator == "verlet"
    with pytest.raises(TypeError, match="unknown option 'max_neighbours'"):
        wd.Simulation(scene, max_neighbours=8)  # a typo is not silently ignored
    with pytest.raises(TypeError, match="not both"):
        wd.Simulation(scene, wd.Options(), dt=1e-6)
    with pytest.raises(TypeError, match="options=1e-06 must be a warp_dem.Options"):
        wd.Simulation(scene, 1e-6)  # dt given by position
    with pytest.raises(ValueError, match="max_overlap=0"):
        wd.Options(max_overlap=0)


def _by_hand(**fields):
    base = dict(positions=np.zeros((1, 3)), radii=np.array([R]), velocities=np.zeros((1, 3)),
                angular_velocities=np.zeros((1, 3)), material_index=np.zeros(1, np.int32), materials=[STEEL])
    return wd.Scene(**{**base, **fields})


@pytest.mark.parametrize("fields, error, text", [
    (dict(radii=np.array([-R])), ValueError, "radii"),
    (dict(radii=np.array([R, R])), ValueError, "positions must have shape"),
    (dict(materials=["steel"]), TypeError, r"materials\[0\]"),
    (dict(material_index=np.array([2], np.int32)), ValueError, "material_index"),
    (dict(planes=[(0, 0, 1)]), TypeError, r"planes\[0\]"),
    (dict(velocities=np.full((1, 3), np.nan)), ValueError, "velocities")])
def test_a_scene_built_from_its_fields_is_checked_too(fields, error, text):
    with pytest.raises(error, match=text):
        _by_hand(**fields)


def test_a_scene_changed_after_it_was_built_is_checked_by_simulation():
    scene = _head_on(0.0)
    scene.positions[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"Scene: positions\[1, 0\]=nan"):
        wd.Simulation(scene)
    scene = _head_on(0.0)
    scene.radii = scene.radii[:1]  # one radius for two spheres
    with pytest.raises(ValueError, match="Scene: positions must have shape"):
        wd.Simulation(scene)


def test_a_scene_too_large_for_memory_is_a_cli_error(capsys):
    from warp_dem.cli import main

    assert main(["demo", "--nx", "100000", "--layers", "100000", "--out", "/tmp/never.usdc", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not enough memory" in err and "Traceback" not in err


def test_no_cuda_warning_on_a_machine_without_cuda_unless_cuda_is_asked_for(tmp_path):
    """Warp prints "Could not find or load the NVIDIA CUDA driver" on every CPU-only machine; a CPU run
    of ours says nothing of CUDA (where a driver exists Warp prints nothing either, and this holds too)."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-m", "warp_dem.cli", "demo", "--out", str(tmp_path / "d.usdc"), "--nx",
                          "2", "--layers", "2", "--duration", "0.02", "--quiet"], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert "CUDA" not in run.stderr, run.stderr


@pytest.mark.parametrize("field", ["positions", "velocities", "angular_velocities"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_component_of_any_field_stops_the_run_naming_the_sphere(field, bad):
    """The integrator tests one sum x + v + w for finiteness; any NaN or inf in any component of any of
    the three must still stop the run, naming the sphere by its id."""
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]], R, STEEL)
    sim = wd.Simulation(scene, dt=1e-6, check_every=5)
    arr = getattr(sim.state, field)
    values = arr.numpy()
    k = int(np.flatnonzero(sim.state.particle_id.numpy() == 1)[0])  # storage slot of id 1
    values[k, 1] = bad
    arr.assign(values)
    with pytest.raises(wd.SimulationError) as err:
        sim.step(5)
    assert "non-finite" in err.value.causes and set(err.value.particles) == {1}  # (an inf speed also tunnels)
