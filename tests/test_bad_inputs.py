"""Bad input to every public entry point is rejected, and silent wrong answers stop with SimulationError.

Written from the specification of the input-validation issue, not from the code:

* ``wd.Material``, ``wd.Scene(gravity=)``, ``Scene.add_spheres``, ``Scene.add_plane``, ``wd.Simulation``,
  ``Simulation.step``, ``warp_dem.record.record`` and ``warp_dem.usd.read_usd`` reject wrong types, NaN,
  infinities and out-of-range values with a ``ValueError`` or ``TypeError`` whose message names the
  parameter (a raw NumPy / Warp message does not), before any stepping: no kernel runs for a bad
  argument or option, and a simulation that exists is left at ``steps == 0``. (Checks that need the
  scene's derived quantities, such as float32 overflow or the neighbour capacity, may come after the
  spatial sort's kernel; there only allocating more than 1 GiB is forbidden.)
* Values that are finite but whose derived quantities are not (a modulus or radius that overflows
  float32, an automatic dt that underflows to 0 or overflows to inf), coincident spheres and huge
  capacities are rejected when the Simulation is built, naming the input.
* Spheres that would tunnel through each other, and a dt far too large for a frictional pile, stop with
  ``wd.SimulationError`` instead of running on.

Scenes are tiny (1-10 spheres of radius 1 cm) so each valid Simulation builds in milliseconds once its
kernels are cached.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import warp as wp

import warp_dem as wd
from warp_dem.record import record
from warp_dem.usd import read_usd

wp.init()
HAS_CUDA = wp.is_cuda_available()

R = 0.01  # m
MAT = dict(density=2500.0, youngs_modulus=5.0e7, poisson_ratio=0.25, restitution=0.5, friction=0.5)
SOFT = wd.Material(**MAT)
TWO = [[0.0, 0.0, 0.02], [0.04, 0.0, 0.02]]  # two spheres of radius R, 2 cm gap between surfaces
NAN, INF = float("nan"), float("inf")


# --- helpers ------------------------------------------------------------------------------------------------
def _names(message: str, name: str) -> bool:
    """``name`` appears in ``message`` as a whole identifier ('friction' is not found in 'static_friction',
    'dt' not in 'dtype')."""
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", message) is not None


def _integers_in(message: str) -> set[str]:
    """Stand-alone integers of a message (not digits of a decimal, an exponent or a longer word)."""
    return set(re.findall(r"(?<![\w.+-])\d+(?![\w.])", message))


def _assert_rejected(build, *names):
    """``build()`` raises ValueError or TypeError whose message names one of ``names``. Returns it."""
    with pytest.raises((ValueError, TypeError)) as info:
        build()
    err = info.value
    msg = str(err)
    assert not isinstance(err, wd.SimulationError), f"a bad input is not a run-time failure: {msg}"
    assert any(_names(msg, n) for n in names), (
        f"{type(err).__name__} does not name {' or '.join(map(repr, names))}: {msg!r}")
    return err


def _scene(positions=TWO, radii=R, material=SOFT, gravity=(0.0, 0.0, -9.81), **kw):
    scene = wd.Scene(gravity=gravity)
    scene.add_spheres(positions, radii, material, **kw)
    return scene


def _material(**change):
    return wd.Material(**{**MAT, **change})


ALLOCATION_LIMIT = 1 << 30  # bytes: no single array of a 1-2 sphere scene comes near this


def _guard_allocations(monkeypatch):
    """A wp.zeros / wp.empty of more than 1 GiB fails the test instead of exhausting the machine."""
    for fname in ("zeros", "empty"):
        original = getattr(wp, fname)

        def checked(*args, _original=original, _fname=fname, **kw):
            shape = kw.get("shape", args[0] if args else 0)
            dtype = kw.get("dtype", args[1] if len(args) > 1 else float)
            count = int(np.prod(shape, dtype=np.float64))
            try:
                width = wp.types.type_size_in_bytes(dtype)
            except Exception:  # noqa: BLE001 - unknown dtype: assume 8 bytes
                width = 8
            if count * width > ALLOCATION_LIMIT:
                raise AssertionError(f"wp.{_fname} of {count * width / 1e9:.3g} GB was attempted: the input "
                                     "should have been rejected first")
            return _original(*args, **kw)

        monkeypatch.setattr(wp, fname, checked)


def _forbid_kernels(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a kernel ran (or a graph was replayed) before the bad input was rejected")

    monkeypatch.setattr(wp, "launch", boom)
    monkeypatch.setattr(wp, "capture_launch", boom)
    monkeypatch.setattr(wp.HashGrid, "build", boom)


@pytest.fixture
def no_kernels(monkeypatch):
    """Validation comes first: any kernel launch, graph replay, grid build or huge allocation fails."""
    _forbid_kernels(monkeypatch)
    _guard_allocations(monkeypatch)


@pytest.fixture
def no_huge_allocations(monkeypatch):
    _guard_allocations(monkeypatch)


# --- 1. Material ----------------------------------------------------------------------------------------------
FIELDS = ["density", "youngs_modulus", "poisson_ratio", "restitution", "friction", "static_friction",
          "rolling_friction"]
#: values that are never a valid real number: (id, value)
NOT_REAL = [("nan", NAN), ("inf", INF), ("-inf", -INF), ("np.nan", np.float64("nan")), ("str", "0.3"),
            ("None", None), ("list", [0.3]), ("complex", 0.3 + 0j), ("bool", True)]

MATERIAL_CASES = [(f"{field}={label}", {field: value}, field)
                  for field in FIELDS for label, value in NOT_REAL
                  if not (field == "static_friction" and label == "None")]  # None: equal to friction
MATERIAL_CASES += [
    ("density=0", {"density": 0.0}, "density"),
    ("density<0", {"density": -2500.0}, "density"),
    ("youngs_modulus=0", {"youngs_modulus": 0.0}, "youngs_modulus"),
    ("youngs_modulus<0", {"youngs_modulus": -5e7}, "youngs_modulus"),
    ("poisson_ratio=0.5", {"poisson_ratio": 0.5}, "poisson_ratio"),
    ("poisson_ratio<0", {"poisson_ratio": -0.1}, "poisson_ratio"),
    ("restitution=0", {"restitution": 0.0}, "restitution"),
    ("restitution>1", {"restitution": 1.5}, "restitution"),
    ("friction<0", {"friction": -0.1}, "friction"),
    ("static_friction<friction", {"friction": 0.5, "static_friction": 0.4}, "static_friction"),
    ("rolling_friction<0", {"rolling_friction": -0.01}, "rolling_friction"),
    ("youngs_modulus=array", {"youngs_modulus": np.array([5e7, 5e7])}, "youngs_modulus"),
]


@pytest.mark.parametrize("change,name", [c[1:] for c in MATERIAL_CASES], ids=[c[0] for c in MATERIAL_CASES])
def test_material_rejects(no_kernels, change, name):
    _assert_rejected(lambda: _material(**change), name)


# --- 2. Scene(gravity=) ---------------------------------------------------------------------------------------
GRAVITY_CASES = [
    ("nan", (0.0, 0.0, NAN)), ("inf", (0.0, INF, 0.0)), ("str", "down"), ("None", None), ("2 numbers", (0.0, -9.81)),
    ("scalar", -9.81), ("(1,3)", [[0.0, 0.0, -9.81]]), ("complex", (0.0, 0.0, -9.81j)), ("bools", (True, False, True)),
    ("strings", ("0", "0", "-9.81")),
]


@pytest.mark.parametrize("gravity", [c[1] for c in GRAVITY_CASES], ids=[c[0] for c in GRAVITY_CASES])
def test_scene_gravity_rejects(no_kernels, gravity):
    _assert_rejected(lambda: wd.Scene(gravity=gravity), "gravity")


# --- 3. Scene.add_spheres ---------------------------------------------------------------------------------------
Z2 = np.zeros((2, 3))
SPHERE_CASES = [  # (id, keyword changes to add_spheres(TWO, R, SOFT), name)
    ("positions nan", {"positions": [[0.0, NAN, 0.02], [0.04, 0.0, 0.02]]}, "positions"),
    ("positions inf", {"positions": [[0.0, 0.0, 0.02], [INF, 0.0, 0.02]]}, "positions"),
    ("positions (2,2)", {"positions": np.zeros((2, 2))}, "positions"),
    ("positions (2,3,1)", {"positions": np.zeros((2, 3, 1))}, "positions"),
    ("positions 4 numbers", {"positions": [0.0, 0.0, 0.0, 0.0]}, "positions"),
    ("positions empty (0,3)", {"positions": np.zeros((0, 3)), "radii": np.zeros(0)}, "positions"),
    ("positions empty list", {"positions": []}, "positions"),
    ("positions bool array", {"positions": np.ones((2, 3), dtype=bool)}, "positions"),
    ("positions complex array", {"positions": np.array(TWO) + 0j}, "positions"),
    ("positions str", {"positions": "abc"}, "positions"),
    ("positions None", {"positions": None}, "positions"),
    ("positions ragged", {"positions": [[0.0, 0.0, 0.0], [1.0, 2.0]]}, "positions"),
    ("positions strings", {"positions": [["0", "0", "0"], ["0.04", "0", "0"]]}, "positions"),
    ("positions True", {"positions": True}, "positions"),
    ("radii True", {"radii": True}, "radii"),
    ("radii bool array", {"radii": [True, True]}, "radii"),
    ("radii nan", {"radii": NAN}, "radii"),
    ("radii inf", {"radii": INF}, "radii"),
    ("radii < 0", {"radii": -R}, "radii"),
    ("radii 0", {"radii": 0.0}, "radii"),
    ("radii str", {"radii": "0.01"}, "radii"),
    ("radii None", {"radii": None}, "radii"),
    ("radii complex", {"radii": R + 0j}, "radii"),
    ("radii complex array", {"radii": np.array([R, R], dtype=complex)}, "radii"),
    ("radii wrong length", {"radii": [R]}, "radii"),
    ("radii one nan", {"radii": [R, NAN]}, "radii"),
    ("radii (2,2)", {"radii": np.full((2, 2), R)}, "radii"),
    ("velocities nan", {"velocities": [[NAN, 0.0, 0.0], [0.0, 0.0, 0.0]]}, "velocities"),
    ("velocities inf", {"velocities": [[0.0, 0.0, 0.0], [0.0, -INF, 0.0]]}, "velocities"),
    ("velocities (2,2)", {"velocities": np.zeros((2, 2))}, "velocities"),
    ("velocities (3,3)", {"velocities": np.zeros((3, 3))}, "velocities"),
    ("velocities complex", {"velocities": Z2 + 1j}, "velocities"),
    ("velocities bool", {"velocities": np.zeros((2, 3), dtype=bool)}, "velocities"),
    ("velocities str", {"velocities": "fast"}, "velocities"),
    ("angular_velocities nan", {"angular_velocities": [[0.0, 0.0, 0.0], [0.0, 0.0, NAN]]}, "angular_velocities"),
    ("angular_velocities inf", {"angular_velocities": [[INF, 0.0, 0.0], [0.0, 0.0, 0.0]]}, "angular_velocities"),
    ("angular_velocities (3,3)", {"angular_velocities": np.zeros((3, 3))}, "angular_velocities"),
    ("angular_velocities complex", {"angular_velocities": Z2 + 0j}, "angular_velocities"),
    ("angular_velocities bool", {"angular_velocities": np.ones((2, 3), dtype=bool)}, "angular_velocities"),
    ("angular_velocities str", {"angular_velocities": "spin"}, "angular_velocities"),
    ("material str", {"material": "steel"}, "material"),
    ("material None", {"material": None}, "material"),
    ("material dict", {"material": dict(MAT)}, "material"),
]


@pytest.mark.parametrize("change,name", [c[1:] for c in SPHERE_CASES], ids=[c[0] for c in SPHERE_CASES])
def test_add_spheres_rejects(no_kernels, change, name):
    scene = wd.Scene(gravity=(0.0, 0.0, -9.81))
    kw = {"positions": TWO, "radii": R, "material": SOFT, **change}
    _assert_rejected(lambda: scene.add_spheres(**kw), name)
    assert scene.num_spheres == 0, "a rejected add_spheres must not add spheres"


def test_add_spheres_rejects_without_touching_earlier_spheres(no_kernels):
    scene = _scene()
    _assert_rejected(lambda: scene.add_spheres([[0.1, 0.0, 0.02]], NAN, SOFT), "radii")
    assert scene.num_spheres == 2 and scene.positions.shape == (2, 3)


# --- 4. Scene.add_plane -------------------------------------------------------------------------------------------
PLANE_CASES = [  # (id, keyword changes to add_plane((0,0,0), (0,0,1)), name)
    ("point nan", {"point": (0.0, NAN, 0.0)}, "point"),
    ("point inf", {"point": (0.0, 0.0, -INF)}, "point"),
    ("point str", {"point": "origin"}, "point"),
    ("point None", {"point": None}, "point"),
    ("point 2 numbers", {"point": (0.0, 0.0)}, "point"),
    ("point complex", {"point": (0.0, 0.0, 1j)}, "point"),
    ("point bools", {"point": (True, True, False)}, "point"),
    ("normal zero", {"normal": (0.0, 0.0, 0.0)}, "normal"),
    ("normal nan", {"normal": (0.0, 0.0, NAN)}, "normal"),
    ("normal inf", {"normal": (0.0, 0.0, INF)}, "normal"),
    ("normal None", {"normal": None}, "normal"),
    ("normal 2 numbers", {"normal": (0.0, 1.0)}, "normal"),
    ("normal complex", {"normal": (0.0, 0.0, 1.0 + 1j)}, "normal"),
    ("normal bools", {"normal": (False, False, True)}, "normal"),
    ("normal str", {"normal": "up"}, "normal"),
    ("material str", {"material": "steel"}, "material"),
    ("material number", {"material": 1.0}, "material"),
]


@pytest.mark.parametrize("change,name", [c[1:] for c in PLANE_CASES], ids=[c[0] for c in PLANE_CASES])
def test_add_plane_rejects(no_kernels, change, name):
    scene = _scene()
    kw = {"point": (0.0, 0.0, 0.0), "normal": (0.0, 0.0, 1.0), "material": None, **change}
    _assert_rejected(lambda: scene.add_plane(**kw), name)
    assert len(scene.planes) == 0, "a rejected add_plane must not add a plane"


# --- 5. Simulation(...) options -----------------------------------------------------------------------------------
OPTION_CASES = [  # (id, keyword changes to Simulation(_scene()), name)
    ("dt True", {"dt": True}, "dt"),
    ("dt str", {"dt": "1e-6"}, "dt"),
    ("dt nan", {"dt": NAN}, "dt"),
    ("dt inf", {"dt": INF}, "dt"),
    ("dt < 0", {"dt": -1e-6}, "dt"),
    ("dt 0", {"dt": 0.0}, "dt"),
    ("dt complex", {"dt": 1e-6 + 0j}, "dt"),
    ("dt list", {"dt": [1e-6]}, "dt"),
    ("device tpu", {"device": "tpu"}, "device"),
    ("device gpu", {"device": "gpu"}, "device"),
    ("device cuda:99", {"device": "cuda:99"}, "device"),
    ("device cuda:0 (no CUDA here)", {"device": "cuda:0"}, "device",
     pytest.mark.skipif(HAS_CUDA, reason="this machine has a CUDA device")),
    ("device number", {"device": 3.5}, "device"),
    ("precision float16", {"precision": "float16"}, "precision"),
    ("precision int", {"precision": 32}, "precision"),
    ("precision None", {"precision": None}, "precision"),
    ("precision True", {"precision": True}, "precision"),
    ("damping foo", {"damping": "foo"}, "damping"),
    ("damping None", {"damping": None}, "damping"),
    ("damping int", {"damping": 1}, "damping"),
    ("skin nan", {"skin": NAN}, "skin"),
    ("skin inf", {"skin": INF}, "skin"),
    ("skin < 0", {"skin": -1e-3}, "skin"),
    ("skin str", {"skin": "0.004"}, "skin"),
    ("skin True", {"skin": True}, "skin"),
    ("skin complex", {"skin": 1e-3j}, "skin"),
    ("max_neighbors 1.5", {"max_neighbors": 1.5}, "max_neighbors"),
    ("max_neighbors 0", {"max_neighbors": 0}, "max_neighbors"),
    ("max_neighbors < 0", {"max_neighbors": -4}, "max_neighbors"),
    ("max_neighbors True", {"max_neighbors": True}, "max_neighbors"),
    ("max_neighbors str", {"max_neighbors": "16"}, "max_neighbors"),
    ("max_neighbors nan", {"max_neighbors": NAN}, "max_neighbors"),
    ("max_overlap 0", {"max_overlap": 0.0}, "max_overlap"),
    ("max_overlap < 0", {"max_overlap": -0.1}, "max_overlap"),
    ("max_overlap nan", {"max_overlap": NAN}, "max_overlap"),
    ("max_overlap inf", {"max_overlap": INF}, "max_overlap"),
    ("max_overlap str", {"max_overlap": "0.25"}, "max_overlap"),
    ("max_overlap True", {"max_overlap": True}, "max_overlap"),
    ("damping_reference_speed 0", {"damping": "viscous", "damping_reference_speed": 0.0}, "damping_reference_speed"),
    ("damping_reference_speed < 0", {"damping_reference_speed": -1.0}, "damping_reference_speed"),
    ("damping_reference_speed nan", {"damping_reference_speed": NAN}, "damping_reference_speed"),
    ("damping_reference_speed inf", {"damping_reference_speed": INF}, "damping_reference_speed"),
    ("damping_reference_speed str", {"damping_reference_speed": "1"}, "damping_reference_speed"),
    ("damping_reference_speed True", {"damping_reference_speed": True}, "damping_reference_speed"),
    ("check_every 1.5", {"check_every": 1.5}, "check_every"),
    ("check_every 0", {"check_every": 0}, "check_every"),
    ("check_every < 0", {"check_every": -10}, "check_every"),
    ("check_every True", {"check_every": True}, "check_every"),
    ("check_every str", {"check_every": "500"}, "check_every"),
    ("check_every nan", {"check_every": NAN}, "check_every"),
    ("use_graph 'no'", {"use_graph": "no"}, "use_graph"),
    ("use_graph 1", {"use_graph": 1}, "use_graph"),
    ("use_graph None", {"use_graph": None}, "use_graph"),
    ("use_graph 0.0", {"use_graph": 0.0}, "use_graph"),
    ("specialize 'no'", {"specialize": "no"}, "specialize"),
    ("specialize 1", {"specialize": 1}, "specialize"),
    ("specialize None", {"specialize": None}, "specialize"),
    ("rolling foo", {"rolling": "foo"}, "rolling"),
    ("rolling None", {"rolling": None}, "rolling"),
    ("rolling int", {"rolling": 1}, "rolling"),
    ("energy_tolerance 0", {"energy_tolerance": 0.0}, "energy_tolerance"),
    ("energy_tolerance < 0", {"energy_tolerance": -0.01}, "energy_tolerance"),
    ("energy_tolerance nan", {"energy_tolerance": NAN}, "energy_tolerance"),
    ("energy_tolerance inf", {"energy_tolerance": INF}, "energy_tolerance"),
    ("energy_tolerance str", {"energy_tolerance": "0.01"}, "energy_tolerance"),
    ("energy_tolerance True", {"energy_tolerance": True}, "energy_tolerance"),
    ("integrator rk4", {"integrator": "rk4"}, "integrator"),
    ("integrator int", {"integrator": 1}, "integrator"),
    ("integrator True", {"integrator": True}, "integrator"),
    ("accuracy 0", {"accuracy": 0.0}, "accuracy"),
    ("accuracy 2", {"accuracy": 2.0}, "accuracy"),
    ("accuracy < 0", {"accuracy": -1e-3}, "accuracy"),
    ("accuracy nan", {"accuracy": NAN}, "accuracy"),
    ("accuracy inf", {"accuracy": INF}, "accuracy"),
    ("accuracy str", {"accuracy": "1e-3"}, "accuracy"),
    ("accuracy True", {"accuracy": True}, "accuracy"),
    ("accuracy complex", {"accuracy": 1e-3 + 0j}, "accuracy"),
]


def _case_args(cases):
    """(id, change, name[, mark]) rows as pytest params."""
    return [pytest.param(c[1], c[2], marks=c[3:], id=c[0]) for c in cases]


@pytest.mark.parametrize("change,name", _case_args(OPTION_CASES))
def test_simulation_option_rejects(no_kernels, change, name):
    scene = _scene()
    _assert_rejected(lambda: wd.Simulation(scene, **change), name)


SCENE_ARG_CASES = [("str", "abc"), ("None", None), ("int", 42), ("list", [TWO])]


@pytest.mark.parametrize("value", [c[1] for c in SCENE_ARG_CASES], ids=[c[0] for c in SCENE_ARG_CASES])
def test_simulation_rejects_a_scene_that_is_not_a_scene(no_kernels, value):
    err = _assert_rejected(lambda: wd.Simulation(value), "scene")
    assert isinstance(err, TypeError), f"a wrong type is a TypeError, got {type(err).__name__}: {err}"


def test_simulation_rejects_an_empty_scene(no_kernels):
    _assert_rejected(lambda: wd.Simulation(wd.Scene()), "scene")


@pytest.mark.parametrize("n", [2, 3])
def test_huge_max_neighbors_names_the_memory_it_needs(no_huge_allocations, n):
    """10^9 slots per particle: N x 10^9 neighbour slots (x 4 bytes and more each) cannot be allocated;
    the error names max_neighbors and the memory that would be needed. (A capacity check needs N, so it
    may come after the spatial sort's kernel: only allocating the slots is forbidden here.) With 2
    spheres the 2e9 slots still fit int32 indices, so a rule of "fits in memory" alone accepts them on
    a machine with more than ~32 GB; the specification asks for the ValueError regardless."""
    scene = _scene(positions=[[0.05 * k, 0.0, 0.02] for k in range(n)])
    err = _assert_rejected(lambda: wd.Simulation(scene, max_neighbors=10**9), "max_neighbors")
    assert re.search(r"(?i)\d\s*(bytes|[kmgtpe]i?b)\b", str(err)), f"no memory size in: {err}"


# --- 6. values whose derived quantities are not finite ------------------------------------------------------------
def _one(material=SOFT, radius=R, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), spin=(0.0, 0.0, 0.0),
         gravity=(0.0, 0.0, -9.81)):
    scene = wd.Scene(gravity=gravity)
    scene.add_spheres([position], radius, material, velocities=[velocity], angular_velocities=[spin])
    return scene


DERIVED_CASES = [  # (id, build the scene, precision, names accepted[, Simulation options])
    ("dt 1e-50 float32", _scene, "float32", ("dt",), {"dt": 1e-50}),  # > 0 in float64, 0.0 in float32
    ("youngs_modulus 1e300 float32", lambda: _one(_material(youngs_modulus=1e300)), "float32", ("youngs_modulus",)),
    ("density 1e300 float32", lambda: _one(_material(density=1e300)), "float32", ("density",)),
    ("radii 1e30 float32", lambda: _one(radius=1e30), "float32", ("radii",)),
    ("positions 1e39 float32", lambda: _one(position=(1e39, 0.0, 0.0)), "float32", ("positions",)),
    ("velocities 1e39 float32", lambda: _one(velocity=(0.0, 0.0, -1e39)), "float32", ("velocities",)),
    ("angular_velocities 1e39 float32", lambda: _one(spin=(1e39, 0.0, 0.0)), "float32", ("angular_velocities",)),
    ("gravity 1e39 float32", lambda: _one(gravity=(0.0, 0.0, -1e39)), "float32", ("gravity",)),
    ("two spheres radii 1e30 float32", lambda: _scene(positions=[[0.0, 0.0, 0.0], [3e30, 0.0, 0.0]], radii=1e30),
     "float32", ("radii",)),
]


@pytest.mark.parametrize("build,precision,names,options", [(c + ({},))[1:5] for c in DERIVED_CASES],
                         ids=[c[0] for c in DERIVED_CASES])
def test_overflowing_derived_quantities_are_rejected(no_huge_allocations, build, precision, names, options):
    """Finite inputs that are infinite or zero (or make the masses, stiffnesses or dt so) in the chosen
    precision are a ValueError naming the input when the Simulation is built, not a run with inf in it."""
    def make():
        return wd.Simulation(build(), precision=precision, use_graph=False, **options)

    err = _assert_rejected(make, *names)
    assert isinstance(err, ValueError), f"{type(err).__name__}: {err}"


@pytest.mark.parametrize("density,youngs,what", [(1e-200, 1e300, "0"), (1e300, 1e-300, "inf")],
                         ids=["dt underflows to 0", "dt overflows to inf"])
def test_automatic_dt_that_is_not_finite_and_positive_is_rejected(no_huge_allocations, density, youngs, what):
    """min(0.2 t_R, t_H/20) with t_R ~ R sqrt(density/G): an extreme density/modulus ratio makes it
    0.0 or inf (spheres at rest, no gravity: t_H is inf). A ValueError names the inputs."""
    mat = _material(density=density, youngs_modulus=youngs)
    scene = _scene(material=mat, gravity=(0.0, 0.0, 0.0))
    err = _assert_rejected(lambda: wd.Simulation(scene, precision="float64", use_graph=False),
                           "density", "youngs_modulus")
    assert isinstance(err, ValueError), f"{type(err).__name__}: {err}"


# --- 7. coincident spheres ---------------------------------------------------------------------------------------------
def _coincident_one_call():
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.5, 0.5, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], R, SOFT)  # spheres 1 and 2
    return scene


def _concentric_small_in_big():
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.5, 0.5, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [R, R, 0.2 * R], SOFT)
    return scene


def _coincident_two_calls():
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres([[0.5, 0.5, 0.5], [0.1, 0.0, 0.0]], R, SOFT)  # 0, 1
    scene.add_spheres([[-0.5, 0.5, 0.5], [0.1, 0.0, 0.0]], 0.5 * R, SOFT)  # 2, 3: 3 is inside 1, same centre
    return scene


COINCIDENT = [("same centre", _coincident_one_call, ("1", "2")),
              ("small concentric in big", _concentric_small_in_big, ("1", "2")),
              ("across add_spheres calls", _coincident_two_calls, ("1", "3"))]


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("build,indices", [c[1:] for c in COINCIDENT], ids=[c[0] for c in COINCIDENT])
def test_coincident_spheres_are_rejected_naming_both(no_huge_allocations, build, indices, precision):
    """Two centres at the same point have no contact normal: rejected when the Simulation is built (or
    when the spheres are added), with a ValueError naming both spheres by their scene index."""
    with pytest.raises(ValueError) as info:
        wd.Simulation(build(), precision=precision, use_graph=False)
    msg = str(info.value)
    assert set(indices) <= _integers_in(msg), f"does not name spheres {' and '.join(indices)}: {msg!r}"


# --- 8. Simulation.step ---------------------------------------------------------------------------------------------------
@pytest.fixture
def sim():
    return wd.Simulation(_scene(), precision="float64")


STEP_CASES = [("True", True), ("False", False), ("2.5", 2.5), ("-1", -1), ("str", "3"), ("None", None), ("nan", NAN),
              ("inf", INF), ("complex", 3 + 0j), ("list", [5]), ("-0.5", -0.5), ("np.float64 2.5", np.float64(2.5)),
              ("bool array", np.array([True]))]


@pytest.mark.parametrize("steps", [c[1] for c in STEP_CASES], ids=[c[0] for c in STEP_CASES])
def test_step_rejects(sim, monkeypatch, steps):
    x0 = sim.get("positions")
    _forbid_kernels(monkeypatch)
    _assert_rejected(lambda: sim.step(steps), "steps")
    assert sim.steps == 0 and sim.time == 0.0
    np.testing.assert_array_equal(sim.get("positions"), x0)


# --- 9. record and read_usd ---------------------------------------------------------------------------------------------
RECORD_CASES = [  # (id, keyword changes to record(sim, path, duration=0.01, fps=100), name)
    ("duration nan", {"duration": NAN}, "duration"),
    ("duration inf", {"duration": INF}, "duration"),
    ("duration < 0", {"duration": -1.0}, "duration"),
    ("duration 0", {"duration": 0.0}, "duration"),
    ("duration str", {"duration": "1"}, "duration"),
    ("duration None", {"duration": None}, "duration"),
    ("duration True", {"duration": True}, "duration"),
    ("duration complex", {"duration": 0.01 + 0j}, "duration"),
    ("fps 0", {"fps": 0.0}, "fps"),
    ("fps < 0", {"fps": -30.0}, "fps"),
    ("fps nan", {"fps": NAN}, "fps"),
    ("fps inf", {"fps": INF}, "fps"),
    ("fps str", {"fps": "60"}, "fps"),
    ("fps None", {"fps": None}, "fps"),
    ("fps True", {"fps": True}, "fps"),
    ("progress 'no'", {"progress": "no"}, "progress"),
    ("progress 1", {"progress": 1}, "progress"),
    ("path None", {"path": None}, "path"),
    ("path int", {"path": 5}, "path"),
    ("path list", {"path": ["run.usdc"]}, "path"),
]


@pytest.mark.parametrize("change,name", [c[1:] for c in RECORD_CASES], ids=[c[0] for c in RECORD_CASES])
def test_record_rejects(sim, tmp_path, monkeypatch, change, name):
    path = tmp_path / "run.usdc"
    kw = {"path": path, "duration": 0.01, "fps": 100.0, "progress": False, **change}
    _forbid_kernels(monkeypatch)
    _assert_rejected(lambda: record(sim, **kw), name)
    assert sim.steps == 0, "the simulation advanced before the bad argument was rejected"
    assert not path.exists(), "a file was written before the bad argument was rejected"


@pytest.mark.parametrize("value", ["sim", None, 3.0], ids=["str", "None", "float"])
def test_record_rejects_a_sim_that_is_not_a_simulation(tmp_path, value):
    path = tmp_path / "run.usdc"
    _assert_rejected(lambda: record(value, path, 0.01, 100.0), "sim")
    assert not path.exists()


READ_CASES = [("None", None), ("int", 5), ("float", 1.5), ("list", ["run.usdc"]), ("bool", True)]


@pytest.mark.parametrize("value", [c[1] for c in READ_CASES], ids=[c[0] for c in READ_CASES])
def test_read_usd_rejects(value):
    _assert_rejected(lambda: read_usd(value), "path")


# --- 10. silent wrong answers that must stop with SimulationError -------------------------------------------------------
STEEL = wd.Material(density=7800.0, youngs_modulus=2.0e11, poisson_ratio=0.3, restitution=0.9, friction=0.3)
PAIR = (3, 8)  # the colliding pair, by scene index, in a scene of 10 spheres


def _head_on_among_bystanders(speed):
    """Spheres 3 and 8 (R = 1 cm, steel) approach head-on at ``speed`` each, 1 cm between their surfaces;
    the other eight rest 10 cm away from the line they travel on, and from each other."""
    pos = np.array([[0.0, 0.1 * (k + 1), 0.1] for k in range(10)])
    pos[PAIR[0]] = (-0.015, 0.0, 0.0)
    pos[PAIR[1]] = (0.015, 0.0, 0.0)
    vel = np.zeros((10, 3))
    vel[PAIR[0], 0], vel[PAIR[1], 0] = speed, -speed
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres(pos, R, STEEL, velocities=vel)
    return scene


@pytest.mark.parametrize("speed", [100.0, 300.0, 1000.0])
def test_spheres_that_would_pass_through_each_other_stop_the_run(speed):
    """dt = 1e-4 s (about 9 Rayleigh times): at 2 x 300 m/s the pair moves 6 cm closer in one step, from
    1 cm apart to fully past each other, so no overlap is ever seen; at 2 x 100 m/s the first step ends
    at an overlap of a whole radius. Either way the run must stop with SimulationError when it is built
    or within the first check (10 steps), naming both spheres and the time step as the cause."""
    built = []
    with pytest.raises(wd.SimulationError) as info:  # when the Simulation is built, or within 10 steps
        built.append(wd.Simulation(_head_on_among_bystanders(speed), dt=1e-4, check_every=10))
        built[0].step(1000)
    msg = str(info.value)
    assert not built or built[0].steps <= 20, f"stopped only after {built[0].steps} steps"
    assert {str(k) for k in PAIR} <= _integers_in(msg), f"does not name spheres {PAIR}: {msg!r}"
    assert re.search(r"(?i)\bdt\b|time.?step|step.?size", msg), f"does not blame the time step: {msg!r}"
    if speed >= 300.0:
        assert re.search(r"(?i)tunnel|through", msg), f"does not say they passed through each other: {msg!r}"


def _frictional_pile():
    """27 glass-like frictional spheres (R = 2 mm) on a 3 x 3 x 3 lattice 0.1 mm apart, resting on a floor
    in a box of four walls 0.1 mm away."""
    r, gap = 2e-3, 1e-4
    mat = wd.Material(density=2500.0, youngs_modulus=5.0e7, poisson_ratio=0.25, restitution=0.5, friction=0.5,
                      rolling_friction=0.05)
    idx = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos = (idx * (2 * r + gap) + r + gap).astype(float)
    scene = wd.Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(pos, r, mat)
    side = 3 * (2 * r + gap) + gap
    scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    for axis in (0, 1):
        n = np.eye(3)[axis]
        scene.add_plane(np.zeros(3), n)
        scene.add_plane(side * n, -n)
    return scene


def test_dt_fifty_times_the_automatic_one_stops_a_frictional_pile():
    auto = wd.Simulation(_frictional_pile(), use_graph=False).dt
    sim = wd.Simulation(_frictional_pile(), dt=50.0 * auto, check_every=50)
    with pytest.raises(wd.SimulationError) as info:
        sim.step(5000)  # 250 000 automatic steps' worth of time
    assert re.search(r"(?i)\bdt\b|time.?step|step.?size", str(info.value)), str(info.value)
