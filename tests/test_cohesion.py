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
