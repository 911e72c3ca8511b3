"""Cohesion (warp_dem/cohesion.py): the SJKR law against a float64 NumPy reference, the pair rules, the
inputs refused, scene files, set_material, checkpoints and threads with a sticky scene, and a dry scene
compiled without it."""

import math

import numpy as np
import pytest
import warp as wp

import warp_dem as wd
from warp_dem import cohesion, scenefile
from warp_dem.materials import pair_parameters
from warp_dem.physics.constants import contact_geometry_struct, pair_constants_struct
from warp_dem.physics.hertz_mindlin import make_contact_law
from warp_dem.precision import types

from warp_dem.options import default_device

DEVICE = default_device()


def _sticky(k=3e5, friction=0.5, **kw):
    return wd.Material(2500.0, 5e6, 0.3, 0.5, friction, cohesion=wd.SJKR(k), **kw)


@pytest.fixture(scope="module")
def law_kernel():
    s = wp.float64
    vec3 = types(s).vec3
    geometry, constants = contact_geometry_struct(s, "sjkr"), pair_constants_struct(s, "sjkr")
    law = make_contact_law(s, True, "restitution", "incremental", "sjkr")

    @wp.kernel(module="unique")
    def cohesive_law(normal: wp.array(dtype=vec3), overlap: wp.array(dtype=s), v_contact: wp.array(dtype=vec3),
                     area: wp.array(dtype=s), adhesion: wp.array(dtype=s), mu: wp.array(dtype=s),
                     out_fn: wp.array(dtype=s), out_ft: wp.array(dtype=vec3), out_xi: wp.array(dtype=vec3)):
        i = wp.tid()
        g = geometry()
        g.normal = normal[i]
        g.overlap = overlap[i]
        g.v_contact = v_contact[i]
        g.v_damp = v_contact[i]
        g.twist = s(0.0)
        g.r_eff = s(5e-4)
        g.m_eff = s(1e-5)
        g.area = area[i]
        c = constants()
        c.youngs = s(2.7e6)
        c.shear = s(1.1e6)
        c.damping = s(0.5)
        c.static_friction = mu[i]
        c.friction = mu[i]
        c.rolling_friction = s(0.0)
        c.adhesion = adhesion[i]
        f_n, f_t, xi = law(g, c, vec3(s(0.0), s(0.0), s(0.0)), s(1.0), s(1e-6))
        out_fn[i] = f_n
        out_ft[i] = f_t
        out_xi[i] = xi

    return cohesive_law


def _reference(n, delta, v, area, k, mu):
    """The cohesive law in float64 NumPy (hertz_mindlin.py's docstring; a fresh spring, xi = 0)."""
    E, G, beta, R, m, dt = 2.7e6, 1.1e6, 0.5, 5e-4, 1e-5, 1e-6
    a = np.sqrt(R * delta)
    v_n = np.sum(v * n, 1)
    f_n = np.maximum(4.0 / 3.0 * E * a * delta + beta * np.sqrt(2.0 * E * a * m) * v_n, 0.0) - k * area
    v_t = v - v_n[:, None] * n
    k_t = 8.0 * G * a
    f_t = -k_t[:, None] * v_t * dt - (beta * np.sqrt(k_t * m))[:, None] * v_t
    size = np.linalg.norm(f_t, axis=1)
    cap = mu * np.abs(f_n)
    slide = size > cap
    f_t[slide] *= (cap[slide] / size[slide])[:, None]
    xi = v_t * dt
    xi[slide] = -f_t[slide] / k_t[slide, None]
    return f_n, f_t, xi


def test_the_sjkr_law_matches_a_float64_reference(law_kernel):
    rng = np.random.default_rng(3)
    count = 400
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    delta = 10 ** rng.uniform(-9, -5, count)
    v = rng.normal(scale=0.05, size=(count, 3))
    area = np.pi * delta * 2 * 5e-4 * rng.uniform(0.5, 2.0, count)
    k = 10 ** rng.uniform(3, 7, count)  # from a weak to a strong pull: the net force takes both signs
    mu = rng.uniform(0.0, 1.0, count)
    arrays = [wp.array(a, dtype=t, device=DEVICE) for a, t in
              ((n, wp.vec3d), (delta, wp.float64), (v, wp.vec3d), (area, wp.float64), (k, wp.float64),
               (mu, wp.float64))]
    out = [wp.zeros(count, dtype=t, device=DEVICE) for t in (wp.float64, wp.vec3d, wp.vec3d)]
    wp.launch(law_kernel, dim=count, inputs=arrays, outputs=out, device=DEVICE)
    f_n, f_t, xi = (o.numpy() for o in out)
    r_n, r_t, r_xi = _reference(n, delta, v, area, k, mu)
    assert (r_n < 0).any() and (r_n > 0).any()  # pulled together and pushed apart
    assert np.allclose(f_n, r_n, rtol=1e-12, atol=1e-12 * np.abs(r_n).max())
    assert np.allclose(f_t, r_t, rtol=1e-10, atol=1e-12 * np.abs(r_t).max())
    assert np.allclose(xi, r_xi, rtol=1e-10, atol=1e-12 * np.abs(r_xi).max())
    # a sliding contact carries mu |F_n| of the net force, as LIGGGHTS' tangential models do
    assert (np.linalg.norm(f_t, axis=1) <= mu * np.abs(f_n) * (1 + 1e-12)).all()
    slid = np.linalg.norm(f_t, axis=1) >= mu * np.abs(f_n) * (1 - 1e-12)
    assert slid.sum() > count // 10 and (~slid).sum() > count // 10  # both branches tested


def test_pair_rules():
    a, b = _sticky(4e5), _sticky(1e5)
    dry = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5)
    assert pair_parameters(a, a).adhesion == 4e5 and pair_parameters(a, a).cohesion == "sjkr"
    assert pair_parameters(a, b).adhesion == pytest.approx(2e5, rel=1e-15)  # geometric mean
    assert pair_parameters(a, None).adhesion == 4e5  # a rigid wall takes the sphere's own
    assert pair_parameters(a, dry).cohesion == "" and pair_parameters(a, dry).adhesion == 0.0
    assert pair_parameters(dry, dry).cohesion == ""


def test_bad_cohesion_is_named():
    with pytest.raises(ValueError, match="SJKR: energy_density=-1"):
        wd.SJKR(-1.0)
    with pytest.raises(TypeError, match="SJKR: energy_density='x'"):
        wd.SJKR("x")
    with pytest.raises(TypeError, match="Material: cohesion=3.0 must be None or a cohesion model"):
        wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5, cohesion=3.0)
    with pytest.raises(ValueError, match="materials.m: cohesion"):
        cohesion.from_table("materials.m", {"model": "glue"})
    with pytest.raises(ValueError, match="allowed: 'energy_density'"):
        cohesion.from_table("materials.m", {"model": "sjkr", "k": 1.0})


def test_a_dry_scene_compiles_without_cohesion_and_a_sticky_one_with_it():
    def features(material):
        s = wd.Scene()
        s.add_spheres(np.array([[0.0, 0.0, 0.01]]), 0.001, material)
        s.add_plane((0, 0, 0), (0, 0, 1))
        return wd.Simulation(s, device=DEVICE).model.features

    dry = features(wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5))
    assert dry.cohesion == "" and dry.pair_constants is pair_constants_struct(dry.scalar)
    assert features(_sticky()).cohesion == "sjkr"
    assert features(_sticky(0.0)).cohesion == ""  # a zero strength costs nothing


def _sticky_scene():
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_plane((0, 0, 0), (0, 0, 1))
    s.add_box_fill((-0.004, -0.004, 0.0), (0.004, 0.004, 0.012), _sticky(friction=0.4), radii=0.0008, count=60,
                   seed=2)
    return s


def test_a_scene_file_keeps_the_cohesion(tmp_path):
    scene = _sticky_scene()
    scenefile.write(scene, tmp_path / "s.toml")
    text = (tmp_path / "s.toml").read_text()
    assert 'model = "sjkr"' in text
    back, _ = scenefile.read(tmp_path / "s.toml")
    assert back.materials == scene.materials and back.materials[0].cohesion == wd.SJKR(3e5)


def test_a_bad_cohesion_table_names_the_file_and_key(tmp_path):
    (tmp_path / "s.toml").write_text('[materials.m]\ndensity = 2500.0\nyoungs_modulus = 5e6\npoisson_ratio = 0.3\n'
                                     'restitution = 0.5\nfriction = 0.5\ncohesion = { model = "sjkr", energy_density = -2.0 }\n')
    with pytest.raises(scenefile.SceneFileError, match=r"materials.m.*energy_density=-2"):
        scenefile.read(tmp_path / "s.toml")


def test_a_sticky_run_resumes_bit_for_bit_and_runs_on_two_threads(tmp_path):
    sim = wd.Simulation(_sticky_scene(), device=DEVICE, threads=1)
    sim.step(1500)
    sim.save(tmp_path / "c.npz")
    sim.step(1500)
    back = wd.Simulation.load(tmp_path / "c.npz")
    back.step(1500)
    for key in ("positions", "velocities", "angular_velocities"):
        assert np.array_equal(sim.get(key), back.get(key)), key
    two = wd.Simulation(_sticky_scene(), device=DEVICE, threads=2)
    two.step(3000)
    assert np.abs(two.get("positions") - sim.get("positions")).max() < 1e-4  # the same bed, within its chaos
    again = wd.Simulation(_sticky_scene(), device=DEVICE, threads=2)
    again.step(3000)
    assert np.array_equal(again.get("positions"), two.get("positions"))  # two threads: the same bits each time


def test_set_material_changes_the_strength_and_refuses_to_add_a_model():
    sim = wd.Simulation(_sticky_scene(), device=DEVICE)
    sim.set_material(0, cohesion=wd.SJKR(1e5))
    assert sim.model.pairs[0][0].adhesion == 1e5 and sim.model.pair_constants.numpy()[0]["adhesion"] == 1e5
    s = wd.Scene()
    s.add_spheres(np.array([[0.0, 0.0, 0.01]]), 0.001, wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5))
    dry = wd.Simulation(s, device=DEVICE)
    with pytest.raises(ValueError, match="needs the cohesion model 'sjkr'"):
        dry.set_material(0, cohesion=wd.SJKR(1e5))


def test_a_sticky_sphere_hangs_under_a_ceiling_a_dry_one_falls():
    """k A at the rest overlap must exceed the weight: k pi delta 2R > m g (here by a factor of ~100)."""
    for material, stays in ((_sticky(3e5, 0.0), True), (wd.Material(2500.0, 5e6, 0.3, 0.5, 0.0), False)):
        s = wd.Scene(gravity=(0.0, 0.0, -9.81))
        s.add_plane((0, 0, 0.01), (0, 0, -1))  # a ceiling, its normal down into the domain
        s.add_spheres(np.array([[0.0, 0.0, 0.01 - 0.001 + 1e-6]]), 0.001, material)
        sim = wd.Simulation(s, device=DEVICE, precision="float64")
        sim.step(20_000)
        z = float(sim.get("positions")[0, 2])
        assert (abs(z - (0.01 - 0.001)) < 1e-4) == stays, z
    assert math.isfinite(z)


# --------------------------------------------------------------------------------------------------
# JKR
# --------------------------------------------------------------------------------------------------

def _jkr(w=0.5, friction=0.5, restitution=0.5):
    return wd.Material(2500.0, 5e6, 0.3, restitution, friction, cohesion=wd.JKR(w))


def test_the_jkr_law_matches_a_float64_reference():
    from warp_dem.validation.cohesion_cases import jkr_force_ref

    s = wp.float64
    vec3 = types(s).vec3
    geometry, constants = contact_geometry_struct(s, "jkr"), pair_constants_struct(s, "jkr")
    law = make_contact_law(s, True, "restitution", "incremental", "jkr")

    @wp.kernel(module="unique")
    def jkr_law(overlap: wp.array(dtype=s), w: wp.array(dtype=s), v_t: wp.array(dtype=vec3),
                out_fn: wp.array(dtype=s), out_ft: wp.array(dtype=vec3)):
        i = wp.tid()
        g = geometry()
        g.normal = vec3(s(0.0), s(0.0), s(1.0))
        g.overlap = overlap[i]
        g.v_contact = v_t[i]
        g.v_damp = v_t[i]
        g.r_eff = s(5e-4)
        g.m_eff = s(1e-5)
        c = constants()
        c.youngs = s(2.7e6)
        c.shear = s(1.1e6)
        c.damping = s(0.0)
        c.static_friction = s(0.4)
        c.friction = s(0.4)
        c.adhesion = w[i]
        f_n, f_t, xi = law(g, c, vec3(s(0.0), s(0.0), s(0.0)), s(1.0), s(1e-6))
        out_fn[i] = f_n
        out_ft[i] = f_t

    rng = np.random.default_rng(5)
    count = 300
    w = 10 ** rng.uniform(-2, 0, count)
    d_c = cohesion.jkr_rupture(w, 2.7e6, 5e-4)
    delta = d_c * rng.uniform(-20.0, 0.999, count)  # from just inside the rupture to deep compression
    v_t = np.c_[rng.normal(scale=1e3, size=(count, 2)), np.zeros(count)]  # fast enough to slide
    out = [wp.zeros(count, dtype=t, device=DEVICE) for t in (wp.float64, wp.vec3d)]
    wp.launch(jkr_law, dim=count, inputs=[wp.array(a, dtype=t, device=DEVICE) for a, t in
                                          ((delta, wp.float64), (w, wp.float64), (v_t, wp.vec3d))],
              outputs=out, device=DEVICE)
    f_n, f_t = (o.numpy() for o in out)
    ref = np.array([jkr_force_ref(d, 2.7e6, 5e-4, x) for d, x in zip(delta, w)])
    f_c = cohesion.jkr_pull_off(w, 5e-4)
    assert (ref < 0).any() and (ref > 0).any()
    assert np.abs(f_n - ref).max() < 1e-10 * f_c.max()
    # fast tangential slip: the Coulomb limit rides on F + 2 F_c (Thornton & Yin)
    assert np.allclose(np.linalg.norm(f_t, axis=1), 0.4 * np.abs(ref + 2 * f_c), rtol=1e-9)


def test_a_jkr_pair_holds_apart_across_a_rebuild_a_reorder_and_a_checkpoint(tmp_path):
    """Two spheres pressed together, then pulled 0.6 |delta_c| apart: still bonded (a force), and so after
    the list is rebuilt, the storage reordered and a checkpoint read back; a fresh pair at that gap has none."""
    r = 0.001
    d_c = cohesion.jkr_rupture(0.5, 1 / (2 * 0.91 / 5e6), r / 2)

    def pair(gap, fixed_first):
        s = wd.Scene(gravity=(0.0, 0.0, 0.0))
        s.add_spheres(np.array([[0.0, 0.0, 0.0]]), r, _jkr(restitution=1.0), fixed=fixed_first)
        s.add_spheres(np.array([[2 * r + gap, 0.0, 0.0]]), r, _jkr(restitution=1.0))
        return wd.Simulation(s, device=DEVICE, precision="float64", dt=1e-7)

    sim = pair(-1e-7, True)  # touching: the bond forms
    sim.set("positions", sim.get("positions") + np.array([[0, 0, 0], [1e-7 - 0.6 * d_c, 0, 0]]))
    held = sim.get("forces")[1, 0]
    assert held < 0  # pulled back by the held contact
    assert pair(-0.6 * d_c, True).get("forces")[1, 0] == 0.0  # never touched: no bond
    sim.resort()
    sim.save(tmp_path / "c.npz")
    back = wd.Simulation.load(tmp_path / "c.npz")
    sim.step(200)
    back.step(200)
    assert np.array_equal(sim.get("positions"), back.get("positions"))
    assert sim.get("forces")[1, 0] < 0 and np.array_equal(sim.get("forces"), back.get("forces"))


def test_a_named_skin_too_small_for_jkr_is_refused_and_an_automatic_one_grows():
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(np.array([[0.0, 0.0, 0.0], [0.0021, 0.0, 0.0]]), 0.001, _jkr(w=500.0))
    need = 1.25 * -cohesion.jkr_rupture(500.0, 1 / (2 * 0.91 / 5e6), 0.0005)
    assert need > 0.4 * 0.001  # (a strong adhesion, so that the automatic 0.4 R is too small)
    assert wd.Simulation(s, device=DEVICE).options.skin == pytest.approx(need, rel=1e-12)
    with pytest.raises(ValueError, match=r"skin=0.0001 is below what the held contacts need.*allowed: skin >="):
        wd.Simulation(s, device=DEVICE, skin=1e-4)


# --------------------------------------------------------------------------------------------------
# Liquid bridges
# --------------------------------------------------------------------------------------------------

def test_a_bridge_is_checked_mixed_and_written():
    with pytest.raises(ValueError, match=r"LiquidBridge: volume=0.0 is out of range; allowed: > 0 m\^3"):
        wd.LiquidBridge(0.0, 0.07)
    with pytest.raises(ValueError, match="LiquidBridge: contact_angle=2.0 is out of range"):
        wd.LiquidBridge(1e-12, 0.07, 2.0)
    with pytest.raises(ValueError, match="LiquidBridge: viscosity=-1"):
        wd.LiquidBridge(1e-12, 0.07, viscosity=-1.0)
    a = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5, cohesion=wd.LiquidBridge(1e-12, 0.072, 0.2, 1e-3))
    b = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5, cohesion=wd.LiquidBridge(3e-12, 0.018, 0.4, 3e-3))
    p = pair_parameters(a, b)
    assert p.cohesion == "bridge" and p.adhesion == pytest.approx(0.036, rel=1e-14)
    assert (p.bridge_volume, p.bridge_contact_angle, p.bridge_viscosity) == pytest.approx((2e-12, 0.3, 2e-3))
    with pytest.raises(ValueError, match="allowed: one model for both"):
        pair_parameters(a, _sticky())
    assert cohesion.from_table("m", cohesion.to_table(a.cohesion)) == a.cohesion
    assert cohesion.from_table("m", {"model": "bridge", "volume": 1e-12, "surface_tension": 0.07}) == \
        wd.LiquidBridge(1e-12, 0.07)


def test_a_wet_bed_resumes_bit_for_bit_with_its_bridges(tmp_path):
    wet = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.4, cohesion=wd.LiquidBridge(1e-13, 0.072, 0.0, 1e-3))
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_plane((0, 0, 0), (0, 0, 1))
    s.add_box_fill((-0.004, -0.004, 0.0), (0.004, 0.004, 0.012), wet, radii=0.0008, count=60, seed=2)
    sim = wd.Simulation(s, device=DEVICE)
    sim.step(2000)
    bonds = sim.contacts.contact_bond.numpy()
    assert (bonds != 0).sum() > 0  # bridges formed
    sim.save(tmp_path / "c.npz")
    back = wd.Simulation.load(tmp_path / "c.npz")
    sim.step(1000)
    back.step(1000)
    for key in ("positions", "velocities", "angular_velocities"):
        assert np.array_equal(sim.get(key), back.get(key)), key


@pytest.mark.parametrize("wall", ["plane", "mesh"])
@pytest.mark.parametrize("kind", ["jkr", "bridge"])
def test_a_held_wall_contact_lets_go_at_its_rupture(kind, wall):
    """A sphere set on a plane or a triangulated floor and drawn off at a constant speed stays held until
    JKR's delta_c (R* = R, E* of a rigid wall) or the bridge's S_c (R = 2 R), within one step."""
    from warp_dem.scenes.equipment import grid_floor

    r = 2.0**-10
    model = wd.JKR(0.5) if kind == "jkr" else wd.LiquidBridge(4e-3 * r**3, 0.072, 0.2)
    s = wd.Scene(gravity=(0.0, 0.0, 0.0))
    if wall == "plane":
        s.add_plane((0, 0, 0), (0, 0, 1))
    else:
        s.add_mesh(*grid_floor())
    s.add_spheres(np.array([[0.0013, -0.0021, r - 1e-7]]), r, wd.Material(2500.0, 5e6, 0.3, 1.0, 0.0, cohesion=model))
    sim = wd.Simulation(s, device=DEVICE, precision="float64", dt=1e-7)
    limit = (-cohesion.jkr_rupture(0.5, 5e6 / 0.91, r) if kind == "jkr"
             else cohesion.bridge_rupture(4e-3 * r**3, 0.2, 2 * r))
    speed = 0.02 if kind == "jkr" else 0.5
    gap = None
    for _ in range(int(2 * limit / (speed * 1e-7))):
        sim.set("velocities", np.array([[0.0, 0.0, speed]]))
        sim.step(1)
        if sim.get("forces")[0, 2] == 0.0:
            break
        gap = float(sim.get("positions")[0, 2]) - r
    assert gap is not None and abs(gap - limit) <= 1.5 * speed * 1e-7, (gap, limit)


def test_a_wet_bed_on_two_threads_keeps_its_bits_from_run_to_run():
    wet = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.4, cohesion=wd.LiquidBridge(1e-13, 0.072, 0.0, 1e-3))
    runs = []
    for _ in range(2):
        s = wd.Scene(gravity=(0.0, 0.0, -9.81))
        s.add_plane((0, 0, 0), (0, 0, 1))
        s.add_box_fill((-0.004, -0.004, 0.0), (0.004, 0.004, 0.012), wet, radii=0.0008, count=60, seed=2)
        sim = wd.Simulation(s, device=DEVICE, threads=2)
        sim.step(2000)
        runs.append(sim.get("positions"))
        assert (sim.contacts.contact_bond.numpy() != 0).any()
    assert np.array_equal(runs[0], runs[1])


def test_the_contact_network_refuses_what_it_does_not_evaluate():
    from warp_dem.analysis.network import contact_network

    sim = wd.Simulation(_sticky_scene(), device=DEVICE)
    with pytest.raises(ValueError, match="contact_network: the scene has cohesion"):
        contact_network(sim)
