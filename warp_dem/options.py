"""Solver options: one keyword-only record, checked when it is made (before any kernel runs).

``Simulation(scene, dt=..., precision=...)`` builds one from its keywords; ``Simulation(scene, options)``
takes one made beforehand. ``sim.options`` is the record in effect, resolved: dt, integrator, skin,
max_neighbors and damping_reference_speed as chosen, ``accuracy`` turned into them.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field

from . import checks as ck

INTEGRATORS = ("verlet", "euler", "verlet_predicted")
#: what Options takes when none is given: the tangential spring's form (``tangential_default`` sets it) and
#: the device, from the environment variable WARP_DEM_DEVICE (``device_default`` sets it): one switch moves
#: every simulation, the tests' included, to another device
_DEFAULTS = {"tangential": "incremental", "device": os.environ.get("WARP_DEM_DEVICE", "").strip() or "cpu"}


def threads_default() -> int | None:
    """The CPU threads of a simulation that names none: $WARP_DEM_THREADS (checked), else None (automatic)."""
    value = os.environ.get("WARP_DEM_THREADS", "").strip()
    if not value:
        return None
    if not value.isdigit() or not 1 <= int(value) <= MAX_THREADS:
        raise ValueError(f"WARP_DEM_THREADS={value!r} is not a thread count; allowed: an integer 1 to {MAX_THREADS}")
    return int(value)


MAX_THREADS = 256


def default_device() -> str:
    """The device of a simulation that names none: ``device_default``'s, else $WARP_DEM_DEVICE, else "cpu"."""
    return _DEFAULTS["device"]


@contextlib.contextmanager
def device_default(device: str):
    """Within the block, simulations (and validation cases) that name no device run on ``device``."""
    ck.device("device", device)
    old, _DEFAULTS["device"] = _DEFAULTS["device"], str(device)
    try:
        yield
    finally:
        _DEFAULTS["device"] = old


@contextlib.contextmanager
def tangential_default(form: str):
    """Within the block, simulations that do not choose a tangential form get ``form`` (the
    validation suite runs whole in either form: ``warp-dem validate --tangential total``)."""
    ck.choice("tangential", form, ("incremental", "total"))
    old, _DEFAULTS["tangential"] = _DEFAULTS["tangential"], form
    try:
        yield
    finally:
        _DEFAULTS["tangential"] = old


@dataclass(frozen=True, kw_only=True)
class Options:
    """dt: time step [s]; None picks min(0.2 t_R, t_H/20) (``timestep.automatic_dt``).
    device: a Warp device on this machine ("cpu", "cuda:0"); None: ``default_device()`` ($WARP_DEM_DEVICE,
        else "cpu"). precision: "float32" or "float64" for the
    state and the contact history.
    integrator: "verlet" (velocity Verlet; dashpots see the half-step velocity, as LAMMPS/LIGGGHTS),
        "verlet_predicted" (dashpots see v_(n+1/2) + dt/2 a_n, closer to the full-step velocity) or
        "euler" (symplectic Euler: kick with the old forces, then drift); None: "verlet".
    accuracy: instead of dt and integrator, a target error (restitution of damped impacts, energy per
        impact of elastic ones); the cheapest dt and integrator that meet it are picked from the measured
        error laws (``timestep.accuracy_choice``) and stated in ``sim.choice``.
    damping: "restitution" (Tsuji form, e independent of impact speed) or "viscous" (the seed paper's
        constant coefficient, tuned to give e at ``damping_reference_speed``, default the fastest
        expected impact speed).
    rolling: rolling-resistance model where some material has rolling_friction > 0: "epsd2" (elastic-
        plastic spring, holds a sphere at rest) or "cdt" (constant directional torque).
    tangential: the tangential spring's form: "incremental" (the force integrated with the current
        stiffness, scaled down with it on unloading: no energy created in any load path) or "total"
        (F_t = -k_t(delta) xi, as LIGGGHTS ``history``); both turn with the pair's twist about n
        (physics/hertz_mindlin.py).
    specialize: compile only the physics the scene uses; False compiles the general kernels (same results).
    skin: neighbour-list skin [m] (None: 0.4 x the largest radius); max_neighbors: slots per particle
        (None: 16 for equal spheres, more for polydisperse); max_overlap: stop when an overlap exceeds this
        fraction of the smaller radius; check_every: steps between host-side checks; energy_tolerance:
        the energy detector's allowance, a fraction of the scene's energy scale; use_graph: replay the
        steps from captured graphs; resort_every: re-sort the particles into cell order at the first
        check after this many list builds (None: sort once, when built); capacity: particle slots,
        allocated once (None: the scene's spheres plus everything its inlets insert, rounded up to 64);
        max_wall_triangles: mesh triangles within reach + skin of one sphere (slots per sphere);
        wall_loads: add up the force and torque on every wall (``sim.wall_loads()``); None: where the scene
        has a mesh or a moving wall (planes at rest cost nothing for it unless asked).
    threads: CPU threads that step the simulation (threads.py). None: $WARP_DEM_THREADS where set, else
        every core the process may use, one per ``threads.SLOTS_PER_THREAD`` particle slots at least (a
        smaller scene gains nothing); one where the run cannot use more (a CUDA device, Warp's debug
        mode). An int: that many (an error where the run cannot use them). Results agree with one thread
        to round-off, and repeat bitwise for the same count. Several threads always replay captured
        graphs, one per thread (use_graph applies to one thread).
    """

    dt: float | None = None
    device: object = None
    precision: str = "float32"
    integrator: str | None = None
    accuracy: float | None = None
    damping: str = "restitution"
    damping_reference_speed: float | None = None
    rolling: str = "epsd2"
    tangential: str = field(default_factory=lambda: _DEFAULTS["tangential"])
    specialize: bool = True
    skin: float | None = None
    max_neighbors: int | None = None
    max_overlap: float = 0.25
    check_every: int = 500
    energy_tolerance: float = 0.01
    use_graph: bool = True
    resort_every: int | None = None
    capacity: int | None = None
    max_wall_triangles: int = 32
    wall_loads: bool | None = None
    threads: int | None = None

    def __post_init__(self):
        name = "Simulation: {}".format  # the options are given to Simulation; messages say so
        ck.choice(name("integrator"), self.integrator, (None,) + INTEGRATORS)
        ck.choice(name("rolling"), self.rolling, ("cdt", "epsd2"))
        ck.choice(name("tangential"), self.tangential, ("incremental", "total"))
        ck.choice(name("precision"), self.precision, ("float32", "float64"))
        ck.choice(name("damping"), self.damping, ("restitution", "viscous"))
        ck.flag(name("use_graph"), self.use_graph)
        ck.flag(name("specialize"), self.specialize)
        if self.wall_loads is not None:
            ck.flag(name("wall_loads"), self.wall_loads)
        for field, lo, hi, lo_open, allowed in [
                ("dt", 0.0, None, True, "> 0 s, or None for automatic"),
                ("skin", 0.0, None, False, ">= 0 m, or None"),
                ("damping_reference_speed", 0.0, None, True, "> 0 m/s, or None"),
                ("accuracy", 0.0, 1.0, True, "0 < accuracy < 1, or None")]:
            value = getattr(self, field)
            if value is not None:
                ck.real(name(field), value, lo, hi, lo_open=lo_open, hi_open=field == "accuracy", allowed=allowed)
        if self.threads is not None:
            ck.integer(name("threads"), self.threads, 1, MAX_THREADS)
        for field in ("max_neighbors", "resort_every", "capacity"):
            if getattr(self, field) is not None:
                ck.integer(name(field), getattr(self, field), 1, allowed=">= 1, or None")
        ck.real(name("max_overlap"), self.max_overlap, 0.0, 1.0, lo_open=True, allowed="0 < max_overlap <= 1")
        ck.integer(name("check_every"), self.check_every, 1)
        ck.integer(name("max_wall_triangles"), self.max_wall_triangles, 1)
        ck.real(name("energy_tolerance"), self.energy_tolerance, 0.0, lo_open=True, allowed="> 0")
        if self.accuracy is not None and (self.dt is not None or self.integrator is not None):
            raise ValueError("Simulation: accuracy= picks dt and integrator; give either accuracy or dt/integrator")
        if self.device is None:  # resolved now, so sim.options says where it runs
            from_env = "WARP_DEM_DEVICE" in os.environ and _DEFAULTS["device"] == os.environ["WARP_DEM_DEVICE"].strip()
            object.__setattr__(self, "device", _DEFAULTS["device"])
            ck.device("WARP_DEM_DEVICE" if from_env else name("device"), self.device)
        else:
            ck.device(name("device"), self.device)
