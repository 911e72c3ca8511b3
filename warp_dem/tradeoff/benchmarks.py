"""One run of the trade-off sweep, executed in a worker process: ``run_one(spec) -> dict``.

Single contacts reuse the Chung & Ooi cases of ``validation/chung_ooi.py``. Those build their own
``Simulation`` with default options, so while a case runs ``warp_dem.Simulation`` is swapped for a
factory that adds the method's options and times ``step`` (``_method``). A run that a run-time
detector stops (``SimulationError``) is recorded with the detector's message; nothing else is caught
here except the case runner's "contact did not end" and setup ``ValueError``s.
"""

from __future__ import annotations

import contextlib
import math
import time

import numpy as np

import warp_dem as wd
from warp_dem import diagnostics as dg
from warp_dem.bench import bed_statistics
from warp_dem.scenes.pour import POUR_MATERIAL, POUR_RADIUS, POUR_SPACING, pour_scene
from warp_dem.timestep import rayleigh_time
from warp_dem.validation import chung_ooi as co

from .plan import RunSpec

_Simulation = wd.Simulation


class TimedSimulation(_Simulation):
    """A Simulation that adds up the wall and CPU time spent in ``step`` (the cost of the run)."""

    step_seconds = 0.0  # wall
    cpu_seconds = 0.0  # CPU time of this process (Warp runs CPU kernels on the calling thread)

    def step(self, steps: int = 1) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            super().step(steps)
        finally:
            self.step_seconds += time.perf_counter() - t0
            self.cpu_seconds += time.process_time() - c0


@contextlib.contextmanager
def _method(options: dict, sims: list):
    """Make ``warp_dem.Simulation(...)`` build a TimedSimulation with ``options`` added, collecting them."""

    def factory(scene, **kw):
        kw.update(options)
        sim = TimedSimulation(scene, **kw)
        sims.append(sim)
        return sim

    wd.Simulation = factory
    try:
        yield
    finally:
        wd.Simulation = _Simulation


# --- failure reasons -------------------------------------------------------------------------------

FLAGS = {dg.NONFINITE_PARTICLE: "non-finite", dg.OVERLAP_PARTICLE: "overlap", dg.WALL_PARTICLE: "wall",
         dg.TUNNEL_PARTICLE: "tunnelling", dg.STRIDE_PARTICLE: "tunnelling"}


def failure_kind(exc: BaseException) -> str:
    """The detector that stopped a run, from its message (the same detectors the Simulation uses)."""
    msg = str(exc)
    if isinstance(exc, wd.SimulationError):
        for key, kind in (("neighbour capacity exceeded", "neighbour overflow"), ("in one step", "tunnelling"),
                          ("non-finite", "non-finite"), ("overlaps a neighbour", "overlap"),
                          ("passed through a wall", "wall"), ("energy runaway", "energy runaway"),
                          ("neighbour capacity exceeded", "neighbour overflow")):
            if key in msg:
                return kind
        return "simulation error"
    if "contact did not" in msg:
        return "contact did not end"
    return f"error ({type(exc).__name__})"


def _failure(exc: BaseException, sims) -> dict:
    flags = []
    if sims:
        status = sims[-1].status.numpy()
        flags = [name for k, name in FLAGS.items() if status[k]]
    return {"kind": failure_kind(exc), "message": str(exc).split("; likely cause")[0], "flags": flags}


# --- single contacts --------------------------------------------------------------------------------

T3 = ("al_oxide", 0.0025, 3.9)  # test 3: material, radius [m], speed [m/s]
T1 = ("glass", 0.010, 10.0)  # test 1: +-10 m/s
T4_THETA = 45.0


def case_rayleigh_time(benchmark: str) -> float:
    material, radius = (T1 if benchmark == "duration" else T3)[:2]
    return co.rayleigh_time(co.SOLIDS[material], radius)


def contact_time(benchmark: str) -> float:
    """Elastic Hertz t_c at the benchmark's (normal) impact speed [s]."""
    s = co.SOLIDS[T3[0]]
    if benchmark == "restitution":
        return co.wall_reference(s, T3[1], T3[2]).contact_time
    if benchmark == "rebound":
        return co.wall_reference(s, T3[1], T3[2] * math.cos(math.radians(T4_THETA))).contact_time
    return co.pair_reference(co.SOLIDS[T1[0]], T1[1], 2.0 * T1[2]).contact_time


def _single(spec: RunSpec) -> dict:
    b, m, prec = spec.benchmark, spec.method, spec.method.precision
    dt = spec.dt_ratio * case_rayleigh_time(b)
    errors, gains, sims = [], [], []
    out = {"dt": dt, "particles": 2 if b == "duration" else 1}
    with _method(m.sim_options(), sims):
        for phase in spec.settings.phases:
            try:
                if b == "restitution":
                    r = co.case3(T3[0], 0.5, T3[2], dt=dt, gap_steps=phase, precision=prec)
                    errors.append(r.restitution - 0.5)
                    gains.append(r.restitution)
                elif b == "duration":
                    r = co.case1(T1[0], dt=dt, gap_steps=phase, precision=prec)
                    errors.append(r.rel("contact_time"))
                    gains.append(r.restitution)
                else:
                    r = co.case4(T4_THETA, dt_fraction=dt / contact_time(b), gap_steps=phase, precision=prec)
                    errors.append(r.rebound_angle - r.rigid_rebound_angle)
                    th = math.radians(T4_THETA)  # kinetic energy after / before, as an energy restitution
                    ke = ((r.e_n * math.cos(th)) ** 2 + (r.e_t * math.sin(th)) ** 2
                          + 0.4 * (T3[1] * r.omega / T3[2]) ** 2)
                    gains.append(math.sqrt(ke))
            except (wd.SimulationError, RuntimeError, ValueError) as exc:
                out["failure"] = _failure(exc, sims)
                break
    err = np.array(errors)
    out.update(steps=sum(s.steps for s in sims), step_seconds=sum(s.step_seconds for s in sims),
               cpu_seconds=sum(s.cpu_seconds for s in sims),
               sim_seconds=sum(s.time for s in sims),
               error=float(np.abs(err).max()) if len(err) and "failure" not in out else float("nan"),
               mean_signed_error=float(err.mean()) if len(err) else float("nan"),
               mean_abs_error=float(np.abs(err).mean()) if len(err) else float("nan"),
               phases=len(err), energy_gain=float(max(gains) - 1.0) if gains else float("nan"),
               dt_over_tc=dt / contact_time(b))
    out["detail"] = (f"mean signed error {out['mean_signed_error']:.3g} over {len(err)} phases; "
                     f"largest energy restitution {max(gains) if gains else float('nan'):.6f}")
    return out


# --- many-particle scenes ---------------------------------------------------------------------------

POUR_RAYLEIGH_TIME = float(rayleigh_time(POUR_RADIUS, POUR_MATERIAL.density, POUR_MATERIAL.shear_modulus,
                                         POUR_MATERIAL.poisson_ratio))
GAS_MATERIAL = wd.Material(POUR_MATERIAL.density, POUR_MATERIAL.youngs_modulus, POUR_MATERIAL.poisson_ratio,
                           restitution=1.0, friction=0.0)  # static friction defaults to friction: 0


def packing_slab(lattice) -> tuple[float, float]:
    """The bulk slab [m] where the packing fraction is measured: 2 mm above the floor up to 3 mm below
    the bed height a packing fraction of 0.6 would give (fixed by the scene, not by the result)."""
    nx, ny, nz = lattice
    height = nx * ny * nz * 4.0 / 3.0 * math.pi * POUR_RADIUS**3 / (0.6 * nx * ny * POUR_SPACING**2)
    return 2e-3, max(height - 3e-3, 3e-3)


def _pour(spec: RunSpec) -> dict:
    s, m = spec.settings, spec.method
    scene = pour_scene(*s.pour_lattice)
    if spec.realization:  # an independent realization: the same pour, nudged by 1e-7 m
        scene.positions = scene.positions + np.random.default_rng(spec.realization).uniform(
            -1e-7, 1e-7, scene.positions.shape)
    dt = spec.dt_ratio * POUR_RAYLEIGH_TIME
    out = {"dt": dt, "particles": scene.num_spheres}
    sims = []
    try:
        sim = TimedSimulation(scene, dt=dt, precision=m.precision, **m.sim_options())
        sims.append(sim)
        total = int(round(s.pour_duration / dt))
        for k in range(10):
            sim.step((k + 1) * total // 10 - k * total // 10)
        stats = bed_statistics(sim, z_range=packing_slab(s.pour_lattice))
        out.update(packing_fraction=stats["packing_fraction"], coordination=stats["coordination"],
                   region_particles=stats["region_particles"], kinetic_energy=sim.kinetic_energy())
        out["detail"] = (f"phi {stats['packing_fraction']:.4f}, coordination {stats['coordination']:.3f} "
                         f"({stats['region_particles']} spheres in the slab), final KE {out['kinetic_energy']:.2g} J, "
                         f"{sim.rebuilds} rebuilds")
    except (wd.SimulationError, ValueError) as exc:
        out["failure"] = _failure(exc, sims)
    out.update(steps=sum(x.steps for x in sims), step_seconds=sum(x.step_seconds for x in sims),
               cpu_seconds=sum(x.cpu_seconds for x in sims),
               sim_seconds=sum(x.time for x in sims))
    return out


def gas_scene(lattice, speed: float, seed: int = 2024) -> wd.Scene:
    """Elastic frictionless spheres on the pour's jittered lattice, random velocities, no gravity, in a
    closed box of six rigid walls."""
    idx = np.indices(lattice).reshape(3, -1).T
    rng = np.random.default_rng(seed)
    pos = (idx + 0.5) * POUR_SPACING + rng.uniform(-1e-4, 1e-4, idx.shape)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres(pos, POUR_RADIUS, GAS_MATERIAL, velocities=rng.normal(0.0, speed, idx.shape))
    size = np.asarray(lattice) * POUR_SPACING
    for axis in range(3):
        n = np.eye(3)[axis]
        scene.add_plane(np.zeros(3), n, None)
        scene.add_plane(size * n, -n, None)
    return scene


def total_energy(sim) -> float:
    """Kinetic plus Hertz elastic energy W_n = 8/15 E* sqrt(R*) delta^(5/2) of every touching pair and
    sphere-wall contact [J], on the host, in float64."""
    return sim.kinetic_energy() + sim.elastic_energy()


def _gas(spec: RunSpec) -> dict:
    s, m = spec.settings, spec.method
    scene = gas_scene(s.gas_lattice, s.gas_speed)
    dt = spec.dt_ratio * POUR_RAYLEIGH_TIME
    out = {"dt": dt, "particles": scene.num_spheres}
    sims, drift, e0 = [], 0.0, float("nan")
    try:
        sim = TimedSimulation(scene, dt=dt, precision=m.precision, **m.sim_options())
        sims.append(sim)
        e0 = total_energy(sim)
        total, n = int(round(s.gas_duration / dt)), s.energy_samples
        for k in range(n):
            sim.step((k + 1) * total // n - k * total // n)
            e = total_energy(sim)
            drift = max(drift, abs(e / e0 - 1.0))
        out.update(energy_drift=drift, energy_gain=e / e0 - 1.0)
        out["detail"] = f"E_0 {e0:.4g} J, E_end/E_0 - 1 = {e / e0 - 1.0:.3g}, {sim.rebuilds} rebuilds"
    except (wd.SimulationError, ValueError) as exc:
        out["failure"] = _failure(exc, sims)
    out.update(steps=sum(x.steps for x in sims), step_seconds=sum(x.step_seconds for x in sims),
               cpu_seconds=sum(x.cpu_seconds for x in sims),
               sim_seconds=sum(x.time for x in sims), error=drift if "failure" not in out else float("nan"))
    return out


def run_one(spec: RunSpec) -> dict:
    """Run one benchmark with one method at one dt; returns the raw measurements (no classification)."""
    t0 = time.perf_counter()
    if spec.benchmark == "packing":
        out = _pour(spec)
    elif spec.benchmark == "energy":
        out = _gas(spec)
    else:
        out = _single(spec)
    out["wall_s"] = time.perf_counter() - t0
    return out
