"""Property-based fuzzing of the public API with hypothesis.

Valid scenes: random small scenes (1-30 spheres of radius 1-5 mm on a jittered lattice, so nothing
overlaps at the start; 1-2 random valid materials; 0-6 planes of a box around them; random velocities
and spins; random precision, integrator, damping and rolling model; dt automatic or 0.1-100 times the
automatic one). ``Simulation(...)`` then ``sim.step(n)`` either completes with finite positions and
velocities, every centre still in front of every wall, and kinetic + gravitational energy no higher
than its initial value (plus the initial elastic energy, zero here) by more than the energy detector's
tolerance; or it raises ``wd.SimulationError``. Any other exception, or a silent NaN, fails.

Invalid inputs: a valid configuration with one parameter corrupted (NaN, inf, negative, zero where a
positive value is needed, a string, None, a bool, a complex number, a wrong shape, ...) always raises
ValueError or TypeError whose message names that parameter.

Profiles (environment variable HYPOTHESIS_PROFILE):

* ``ci`` (default): derandomized (the same examples on every run), no example database, no shrinking,
  deadline=None; 300 valid scenes and 1000 corrupted configurations. Each new combination of compiled
  features (precision x friction x walls x damping x rolling x integrator x one/many materials x
  specialize) costs about 3 s of kernel compilation on this CPU the first time, so the CI profile draws
  the features from 12 fixed recipes (``CI_RECIPES``) that cover every value of every feature.
  Measured on this machine (2 CPU cores, Warp 1.20.1, commit 907c0c0): 15-20 s with a warm kernel
  cache; 57 s with a cold one (37 kernel modules compiled), measured with
  ``WARP_CACHE_PATH=$(mktemp -d) python -m pytest -q tests/test_fuzz.py`` (Warp reads its cache
  location from WARP_CACHE_PATH, else ~/.cache/warp/<version>).
* ``thorough``: random, with shrinking, 1000 valid scenes drawing from all 384 feature combinations, and
  5000 corrupted configurations:

      HYPOTHESIS_PROFILE=thorough python -m pytest -q tests/test_fuzz.py

  measured at 3 min 14 s the first time (with the CI kernels already cached; ~210 more kernel modules
  compiled) and 1 min 35 s once those are cached too.
"""

from __future__ import annotations

import math
import os
import re
from collections import namedtuple

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, Phase, event, given, note, settings
from hypothesis import strategies as st

import warp_dem as wd

_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
settings.register_profile("ci", deadline=None, derandomize=True, database=None, max_examples=30,
                          phases=[Phase.explicit, Phase.generate], suppress_health_check=_SLOW_OK,
                          print_blob=True)
settings.register_profile("thorough", deadline=None, max_examples=400, suppress_health_check=_SLOW_OK,
                          print_blob=True)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(PROFILE)
#: examples per test: valid scenes (each compiles and runs a simulation), corrupted configurations (cheap)
EXAMPLES = {"ci": (300, 1000), "thorough": (1000, 5000)}.get(PROFILE, (None, None))

wp.init()
HAS_CUDA = wp.is_cuda_available()
NAN, INF = float("nan"), float("inf")

ENERGY_TOLERANCE = 0.01  # the Simulation default: 1 % of the scene's energy scale
INTEGRATORS = ("verlet", "verlet_predicted", "euler")


# --- valid configurations --------------------------------------------------------------------------------------------
def _log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


#: What the kernels are compiled for. Every new combination costs ~3 s of compilation (cold cache), so the
#: CI profile draws from this fixed set, which has every value of every feature, most pairs of values, and
#: at most 12 x 2 compiled force / integration kernels; ``thorough`` draws from the full product (384).
Recipe = namedtuple("Recipe", "precision integrator damping rolling friction walls rolling_friction materials "
                              "specialize")
CI_RECIPES = [Recipe(*r) for r in [
    ("float32", "verlet", "restitution", "epsd2", True, True, True, 1, True),
    ("float64", "verlet", "viscous", "cdt", True, True, True, 2, True),
    ("float32", "verlet_predicted", "restitution", "cdt", True, False, True, 2, True),
    ("float64", "euler", "restitution", "epsd2", False, True, False, 1, True),
    ("float32", "euler", "viscous", "epsd2", True, True, False, 2, True),
    ("float64", "verlet_predicted", "viscous", "epsd2", False, False, False, 2, True),
    ("float32", "verlet", "viscous", "epsd2", False, True, False, 2, True),
    ("float64", "verlet", "restitution", "epsd2", True, False, True, 1, True),
    ("float64", "verlet_predicted", "restitution", "cdt", True, True, True, 1, True),
    ("float32", "euler", "restitution", "cdt", True, False, True, 1, True),
    ("float64", "euler", "viscous", "epsd2", False, True, True, 2, True),
    ("float32", "verlet", "restitution", "epsd2", True, True, False, 1, False),
]]


def recipes():
    if PROFILE == "ci":
        return st.sampled_from(CI_RECIPES)
    return st.builds(Recipe, st.sampled_from(["float32", "float64"]), st.sampled_from(INTEGRATORS),
                     st.sampled_from(["restitution", "viscous"]), st.sampled_from(["epsd2", "cdt"]), st.booleans(),
                     st.booleans(), st.booleans(), st.sampled_from([1, 2]), st.booleans())


@st.composite
def materials(draw, friction: bool, rolling: bool):
    """A valid material; ``friction``: mu_s > 0 (else mu_s = mu_k = 0); ``rolling``: mu_r > 0 (else 0)."""
    mu, static = 0.0, None
    if friction:
        mu = draw(st.one_of(st.just(0.0), st.floats(0.0, 1.0)))
        static = draw(st.one_of(st.none(), st.floats(0.01, 0.5).map(lambda d: mu + d)))
        if static is None and mu == 0.0:
            mu = 0.3
    return dict(density=draw(st.floats(500.0, 10000.0)), youngs_modulus=draw(_log_uniform(1e6, 1e11)),
                poisson_ratio=draw(st.floats(0.0, 0.45)), restitution=draw(st.floats(0.1, 1.0)),
                friction=mu, static_friction=static,
                rolling_friction=draw(st.floats(0.005, 0.2)) if rolling else 0.0)


FACES = [(axis, side) for axis in range(3) for side in (0, 1)]  # (axis, 0: low face / 1: high face)


@st.composite
def configs(draw):
    """A valid configuration as plain data: built into objects by ``_build_scene``."""
    recipe = draw(recipes())
    mats = [draw(materials(recipe.friction, recipe.rolling_friction)) for _ in range(recipe.materials)]
    n = draw(st.integers(recipe.materials, 30))
    material_of = list(range(recipe.materials)) + draw(
        st.lists(st.integers(0, recipe.materials - 1), min_size=n - recipe.materials, max_size=n - recipe.materials))
    # the bulk random numbers come from one seed (far less data for hypothesis than 10 n floats)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    r0 = draw(st.floats(1e-3, 5e-3))  # largest radius
    spread = draw(st.sampled_from([0.0, 0.2, 0.8]))  # polydispersity: radii in [r0 (1 - spread), r0], >= 1 mm
    radii = np.maximum(r0 * (1.0 - spread * rng.uniform(0.0, 1.0, n)), 1e-3)
    # jittered lattice: spacing a > 2 r_max, jitter +-c/4 (c = a - 2 r_max) keeps every pair apart by >= c/2
    r_max = float(radii.max())
    a = 2.0 * r_max * (1.0 + draw(st.sampled_from([0.001, 0.01, 0.05, 0.3])))
    c = a - 2.0 * r_max
    side = 1
    while side**3 < n:
        side += 1
    cells = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pick = rng.permutation(len(cells))[:n]
    positions = cells[pick] * a + rng.uniform(-0.25, 0.25, (n, 3)) * c + np.array([0.0, 0.0, 0.05])
    speed = draw(st.sampled_from([0.0, 1.0, 3.0]))  # m/s per component, at most
    velocities = rng.uniform(-1.0, 1.0, (n, 3)) * speed
    if draw(st.booleans()):  # also converging on the centre, for more collisions
        inward = positions.mean(0) - positions
        velocities += speed * inward / np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-12)
    spin = draw(st.sampled_from([0.0, 20.0, 200.0]))  # rad/s per component, at most
    spins = rng.uniform(-1.0, 1.0, (n, 3)) * spin
    # planes: some faces of a box around the spheres, each 0.002-1 r_max clear of the nearest surface
    faces = draw(st.lists(st.sampled_from(FACES), unique=True, min_size=1, max_size=6)) if recipe.walls else []
    planes = []
    for axis, high in faces:
        gap = r_max * draw(st.sampled_from([0.002, 0.02, 0.2, 1.0]))
        normal = np.zeros(3)
        point = np.zeros(3)
        if high:
            point[axis], normal[axis] = float(np.max(positions[:, axis] + radii)) + gap, -1.0
        else:
            point[axis], normal[axis] = float(np.min(positions[:, axis] - radii)) - gap, 1.0
        planes.append(dict(point=point, normal=normal,
                           material=draw(st.one_of(st.none(), st.integers(0, len(mats) - 1)))))
    gravity = draw(st.sampled_from([(0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (3.0, -4.0, -9.0)]))
    options = dict(precision=recipe.precision, integrator=recipe.integrator, damping=recipe.damping,
                   rolling=recipe.rolling, specialize=recipe.specialize, check_every=draw(st.sampled_from([500, 64])),
                   use_graph=draw(st.booleans()))
    return dict(materials=mats, positions=positions, radii=radii, material_of=material_of, velocities=velocities,
                angular_velocities=spins, planes=planes, gravity=gravity, options=options,
                dt_factor=draw(st.one_of(st.none(), st.sampled_from([0.1, 0.5, 2.0, 5.0, 20.0, 50.0, 100.0]),
                                                   _log_uniform(0.1, 100.0))), steps=draw(st.integers(100, 400)))


def _build_scene(cfg):
    mats = [wd.Material(**m) for m in cfg["materials"]]
    scene = wd.Scene(gravity=cfg["gravity"])
    of = np.asarray(cfg["material_of"])
    for k, mat in enumerate(mats):
        sel = np.flatnonzero(of == k)
        if sel.size:
            scene.add_spheres(cfg["positions"][sel], cfg["radii"][sel], mat, velocities=cfg["velocities"][sel],
                              angular_velocities=cfg["angular_velocities"][sel])
    order = np.concatenate([np.flatnonzero(of == k) for k in range(len(mats))])  # scene index -> config index
    for p in cfg["planes"]:
        scene.add_plane(p["point"], p["normal"], None if p["material"] is None else mats[p["material"]])
    return scene, order


def _energy(sim, mass, inertia, gravity):
    """Kinetic (translation + spin) plus gravitational energy [J] (potential zero at the origin), float64."""
    x = sim.get("positions").astype(np.float64)
    v = sim.get("velocities").astype(np.float64)
    w = sim.get("angular_velocities").astype(np.float64)
    return float(0.5 * np.sum(mass * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * np.sum(w * w, 1))
                 - np.sum(mass * (x @ gravity)))


def _energy_scale(x, r_max, mass, inertia, v, w, gravity, planes, precision):
    """The detector's scale (README: initial kinetic + elastic energy + the potential energy of falling to
    the lowest sphere or floor), plus its allowance for positions rounded to the precision."""
    g = np.linalg.norm(gravity)
    kinetic = 0.5 * np.sum(mass * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * np.sum(w * w, 1))
    fall = 0.0
    if g > 0:
        down = gravity / g
        depth = x @ down
        lowest = depth.max()
        for point, normal in planes:
            if np.dot(normal, down) < -1e-12:
                lowest = max(lowest, float(point @ down))
        fall = float(np.sum(mass * g * np.clip(lowest - depth, 0.0, None)))
    eps = np.finfo(np.float32 if precision == "float32" else np.float64).eps
    noise = float(np.sum(mass) * g * 1e3 * eps * (np.abs(x).max() + r_max))
    return kinetic + fall + noise


@settings(max_examples=EXAMPLES[0])
@given(cfg=configs())
def test_valid_scenes_run_or_stop_with_simulation_error(cfg):
    scene, order = _build_scene(cfg)
    x_cfg, r_cfg = cfg["positions"][order], cfg["radii"][order]
    d = np.linalg.norm(x_cfg[:, None] - x_cfg[None], axis=-1) + np.eye(len(r_cfg)) * 1.0
    assert (d > r_cfg[:, None] + r_cfg[None]).all(), "the generator made an initial overlap"
    rho = np.array([cfg["materials"][k]["density"] for k in np.asarray(cfg["material_of"])[order]])
    mass = 4.0 / 3.0 * np.pi * r_cfg**3 * rho
    inertia = 0.4 * mass * r_cfg**2
    gravity = np.asarray(cfg["gravity"], dtype=np.float64)
    planes = [(np.asarray(p.point), np.asarray(p.normal)) for p in scene.planes]
    opts = dict(cfg["options"])
    note(f"options={opts}, dt_factor={cfg['dt_factor']}, spheres={len(r_cfg)}, planes={len(planes)}")
    f = cfg["dt_factor"]
    event("dt automatic" if f is None else f"dt {'<= 1' if f <= 1 else '1-10' if f <= 10 else '> 10'} x automatic")
    try:
        if cfg["dt_factor"] is not None:
            auto = wd.Simulation(scene, **{**opts, "use_graph": False}).dt
            opts["dt"] = cfg["dt_factor"] * auto
        sim = wd.Simulation(scene, **opts)
        note(f"dt={sim.dt:.3g} s")
        x0 = sim.get("positions").astype(np.float64)
        e0 = _energy(sim, mass, inertia, gravity)
        scale = _energy_scale(x0, float(r_cfg.max()), mass, inertia, sim.get("velocities").astype(np.float64),
                              sim.get("angular_velocities").astype(np.float64), gravity, planes,
                              opts["precision"])
        sim.step(cfg["steps"])
    except wd.SimulationError as e:  # a diagnosed stop is an allowed outcome
        note(f"SimulationError: {e}")
        event("stopped with SimulationError")
        return
    x, v, w = (sim.get(k).astype(np.float64) for k in ("positions", "velocities", "angular_velocities"))
    assert np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(w).all(), "silent non-finite state"
    dx = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(r_cfg))
    touching = (dx < r_cfg[:, None] + r_cfg[None]).any() or any(((x - p) @ nv < r_cfg).any() for p, nv in planes)
    free = cfg["velocities"][order] + gravity * sim.time  # the velocities if nothing had touched
    hit = np.linalg.norm(v - free, axis=1) > 1e-3 * (1.0 + np.linalg.norm(free, axis=1))
    event(f"completed, {'some' if touching else 'no'} contact at the end")
    event(f"completed, {'some' if hit.any() else 'no'} sphere deflected by a contact")
    assert sim.steps == cfg["steps"]
    for k, (point, normal) in enumerate(planes):
        behind = np.flatnonzero((x - point) @ normal <= 0.0)
        assert behind.size == 0, f"spheres {behind.tolist()} went through plane {k} without an error"
    gain = (_energy(sim, mass, inertia, gravity) - e0) / max(scale, 1e-300)  # scale 0: nothing moves
    assert gain <= ENERGY_TOLERANCE + 1e-9, (
        f"kinetic + gravitational energy grew by {gain:.3g} of the energy scale ({scale:.3g} J) without an error")


# --- invalid inputs ------------------------------------------------------------------------------------------------
_WEIRD = ["", "abc", "1.0", "nan", [1.0], (1.0,), {"v": 1.0}, 1.0 + 0j, 1j, True, False, np.array([1.0, 2.0]),
          object()]


def _not_real(allow_none=False):
    """Values that are never a real number (None too, unless the parameter accepts it)."""
    return st.one_of(st.sampled_from([NAN, INF, -INF, np.float64("nan"), np.float32("inf")]),
                     st.sampled_from(_WEIRD if allow_none else _WEIRD + [None]),
                     st.complex_numbers(allow_nan=False, allow_infinity=False), st.text(max_size=6))


def _positive(allow_none=False):  # > 0 required
    return st.one_of(_not_real(allow_none), st.floats(max_value=0.0), st.integers(max_value=0))


def _non_negative(allow_none=False):
    return st.one_of(_not_real(allow_none), st.floats(max_value=-1e-300, allow_infinity=False),
                     st.integers(max_value=-1))


def _positive_integer(allow_none=False):  # >= 1, an integer
    non_integral = st.floats(-1e6, 1e6).filter(lambda x: x != int(x))
    return st.one_of(_not_real(allow_none), non_integral, st.integers(max_value=0))


def _not_flag():
    return st.one_of(st.sampled_from(["no", "yes", "False", "", 0, 1, 1.0, 0.0, None, [True]]), st.integers(),
                     st.text(max_size=5))


def _not_choice(allowed, allow_none=False):
    return st.one_of(st.text(max_size=12).filter(lambda s: s not in allowed), st.integers(), st.booleans(),
                     st.floats(allow_nan=False), st.sampled_from([[allowed[0]]] if allow_none else [[allowed[0]], None]))


def _bad_vec3(nonzero=False):
    wrong_len = st.integers(0, 6).filter(lambda k: k != 3).flatmap(
        lambda k: st.lists(st.floats(-10, 10), min_size=k, max_size=k))
    one_bad = st.tuples(st.integers(0, 2), st.sampled_from([NAN, INF, -INF])).map(
        lambda t: tuple(t[1] if i == t[0] else 0.0 for i in range(3)))
    kinds = [wrong_len, one_bad, st.sampled_from(["down", None, 9.81, (0.0, 0.0, 1j), (True, False, True),
                                                  ("0", "0", "1"), np.zeros((1, 3)), np.array([0, 0, 1], complex)])]
    if nonzero:
        kinds.append(st.just((0.0, 0.0, 0.0)))
    return st.one_of(*kinds)


def _bad_rows(n, allow_none, defines_n=False):
    """Bad (n, 3) arrays: a NaN/inf entry, a wrong shape, bool / complex / string data, None, no rows.
    ``defines_n`` (positions): any number of rows is a valid shape except none."""
    def with_bad(t):
        i, j, v = t
        a = np.zeros((n, 3))
        a[i % n, j] = v
        return a

    one_bad = st.tuples(st.integers(0, 10**6), st.integers(0, 2), st.sampled_from([NAN, INF, -INF])).map(with_bad)
    if defines_n:
        shape = st.tuples(st.integers(0, 5), st.integers(0, 5)).filter(lambda s: s[1] != 3 or s[0] == 0)
    else:
        shape = st.tuples(st.integers(0, 5), st.integers(0, 5)).filter(lambda s: s != (n, 3) and s != (1, 3))
    wrong_shape = st.one_of(shape.map(np.zeros), st.just(np.zeros((n, 3, 1))), st.just(np.zeros(4)))
    typed = st.sampled_from([np.ones((n, 3), dtype=bool), np.zeros((n, 3)) + 0j, np.full((n, 3), "0"), "abc", True])
    kinds = [one_bad, wrong_shape, typed]
    if not allow_none:
        kinds.append(st.just(None))
    return st.one_of(*kinds)


def _bad_radii(n):
    def with_bad(t):
        i, v = t
        a = np.full(n, 2e-3)
        a[i % n] = v
        return a

    one_bad = st.tuples(st.integers(0, 10**6), st.one_of(st.floats(max_value=0.0), st.sampled_from([NAN, INF])))
    wrong_len = st.integers(0, 40).filter(lambda k: k not in (n, 1)).map(lambda k: np.full(k, 2e-3))
    typed = st.sampled_from([True, False, np.full(n, True), np.full(n, 2e-3, dtype=complex), "2e-3", None, 2e-3j])
    return st.one_of(_positive(), one_bad.map(with_bad), wrong_len, typed)


def _bad_material_arg():
    return st.sampled_from(["steel", 1.0, {"density": 2500.0}, [None]])




def _bad_device():
    names = ["tpu", "gpu", "cuda:99", "cpu:7", "", 3.5, [], "CPU0"]
    if not HAS_CUDA:
        names.append("cuda:0")
    return st.sampled_from(names)


# (parameter, where it goes, strategy for a bad value given the configuration)
CORRUPTIONS = {
    **{f: ("material", lambda cfg, f=f: s) for f, s in [
        ("density", _positive()), ("youngs_modulus", _positive()),
        ("poisson_ratio", st.one_of(_not_real(), st.floats(max_value=-1e-300, allow_infinity=False),
                                    st.floats(min_value=0.5, allow_infinity=False))),
        ("restitution", st.one_of(_not_real(), st.floats(max_value=0.0, allow_infinity=False),
                                  st.floats(min_value=1.0, exclude_min=True, allow_infinity=False))),
        ("friction", _non_negative()), ("rolling_friction", _non_negative())]},
    "static_friction": ("material", None),  # needs the material's friction: see _bad_value
    "gravity": ("scene", lambda cfg: _bad_vec3()),
    "positions": ("spheres", lambda cfg: _bad_rows(len(cfg["radii"]), allow_none=False, defines_n=True)),
    "velocities": ("spheres", lambda cfg: _bad_rows(len(cfg["radii"]), allow_none=True)),
    "angular_velocities": ("spheres", lambda cfg: _bad_rows(len(cfg["radii"]), allow_none=True)),
    "radii": ("spheres", lambda cfg: _bad_radii(len(cfg["radii"]))),
    "material": ("spheres", lambda cfg: st.one_of(_bad_material_arg(), st.just(None))),
    "point": ("plane", lambda cfg: _bad_vec3()),
    "normal": ("plane", lambda cfg: _bad_vec3(nonzero=True)),
    "plane material": ("plane", lambda cfg: _bad_material_arg()),
    "scene": ("simulation", lambda cfg: st.sampled_from(["abc", None, 42, [], wd.Material(1000.0, 1e7, 0.3, 0.5, 0.5)])),
    "dt": ("simulation", lambda cfg: _positive(allow_none=True)),
    "device": ("simulation", lambda cfg: _bad_device()),
    "precision": ("simulation", lambda cfg: _not_choice(("float32", "float64"))),
    "damping": ("simulation", lambda cfg: _not_choice(("restitution", "viscous"))),
    "rolling": ("simulation", lambda cfg: _not_choice(("epsd2", "cdt"))),
    "integrator": ("simulation", lambda cfg: _not_choice(INTEGRATORS, allow_none=True)),
    "skin": ("simulation", lambda cfg: _non_negative(allow_none=True)),
    "max_neighbors": ("simulation", lambda cfg: _positive_integer(allow_none=True)),
    "max_overlap": ("simulation", lambda cfg: _positive()),
    "damping_reference_speed": ("simulation", lambda cfg: _positive(allow_none=True)),
    "check_every": ("simulation", lambda cfg: _positive_integer()),
    "use_graph": ("simulation", lambda cfg: _not_flag()),
    "specialize": ("simulation", lambda cfg: _not_flag()),
    "energy_tolerance": ("simulation", lambda cfg: _positive()),
    "accuracy": ("simulation", lambda cfg: st.one_of(_positive(allow_none=True),
                                                     st.floats(min_value=1.0, allow_infinity=False))),
    "steps": ("step", lambda cfg: st.one_of(_not_real(), st.integers(max_value=-1),
                                            st.floats(-1e6, 1e6).filter(lambda x: x != int(x)),
                                            st.sampled_from([True, False, np.array([3]), np.float64(2.5)]))),
}


def _names(message: str, name: str) -> bool:
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", message) is not None


@st.composite
def corrupted(draw):
    cfg = draw(configs())
    param = draw(st.sampled_from(sorted(CORRUPTIONS)))
    where, strategy = CORRUPTIONS[param]
    if param == "static_friction":
        mu = cfg["materials"][0]["friction"]
        bad = draw(st.one_of(_not_real(allow_none=True), st.floats(max_value=mu, exclude_max=True,
                                                                   allow_infinity=False)))
    else:
        bad = draw(strategy(cfg))
    return cfg, param, where, bad


def _build_corrupted(cfg, param, where, bad):
    """Build ``cfg`` with ``param`` replaced by ``bad``; returns the Simulation if one got built."""
    built = {}
    mats = []
    for k, m in enumerate(cfg["materials"]):
        kw = dict(m)
        if where == "material" and k == 0:
            kw[param] = bad
        mats.append(wd.Material(**kw))
    scene = wd.Scene(gravity=bad if param == "gravity" else cfg["gravity"])
    of = np.asarray(cfg["material_of"])
    n = len(cfg["radii"])
    if where == "spheres":  # all spheres in one call, with the bad argument
        kw = dict(positions=cfg["positions"], radii=cfg["radii"], material=mats[of[0]],
                  velocities=cfg["velocities"], angular_velocities=cfg["angular_velocities"])
        kw[param] = bad
        scene.add_spheres(**kw)
    else:
        for k, mat in enumerate(mats):
            sel = np.flatnonzero(of == k)
            if sel.size:
                scene.add_spheres(cfg["positions"][sel], cfg["radii"][sel], mat, velocities=cfg["velocities"][sel],
                                  angular_velocities=cfg["angular_velocities"][sel])
    planes = list(cfg["planes"])
    if where == "plane":
        if not planes:
            planes = [dict(point=np.array([0.0, 0.0, float(np.min(cfg["positions"][:, 2] - cfg["radii"])) - 1e-3]),
                           normal=np.array([0.0, 0.0, 1.0]), material=None)]
        k = len(planes) - 1
        key = "material" if param == "plane material" else param
        planes[k] = {**planes[k], key: bad}
    for k, p in enumerate(planes):
        m = p["material"]
        if not (where == "plane" and param == "plane material" and k == len(planes) - 1):
            m = None if m is None else mats[m]  # an index into the configuration's materials
        scene.add_plane(p["point"], p["normal"], m)
    assert scene.num_spheres == n
    opts = dict(cfg["options"])
    target = scene
    if where == "simulation":
        if param == "scene":
            target = bad
        else:
            opts[param] = bad
            if param == "accuracy":  # accuracy excludes dt and integrator
                opts.pop("integrator")
    built["sim"] = sim = wd.Simulation(target, **opts)
    if where == "step":
        built["x0"] = sim.get("positions")
        try:
            sim.step(bad)
        finally:
            assert sim.steps == 0, f"sim.step({bad!r}) advanced the simulation to step {sim.steps}"
        return
    sim.step(1)
    raise AssertionError(f"{param}={bad!r} was accepted: a simulation was built and stepped")


@settings(max_examples=EXAMPLES[1])
@given(case=corrupted())
def test_one_corrupted_parameter_is_rejected_naming_it(case):
    cfg, param, where, bad = case
    name = "material" if param == "plane material" else param
    note(f"corrupted {param} ({where}) = {bad!r}")
    event(f"corrupted {where}")
    with pytest.raises((ValueError, TypeError)) as info:
        _build_corrupted(cfg, param, where, bad)
    err = info.value
    assert not isinstance(err, wd.SimulationError)
    assert _names(str(err), name), f"{type(err).__name__} for {param}={bad!r} does not name {name!r}: {err}"
