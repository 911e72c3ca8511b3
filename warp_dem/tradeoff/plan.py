"""What the trade-off sweep runs: the method choices, the dt grid, the benchmarks and their tolerances.

A *method* is one combination of the numerical choices a user makes (integrator, precision, damping
form, neighbour policy, tangential spring form); a *run* is one benchmark with one method at one dt/t_R. Every run is
independent, so a sweep is a flat list of ``RunSpec`` that the executor farms out to processes.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

INTEGRATORS = ("verlet", "verlet_predicted", "euler")
PRECISIONS = ("float64", "float32")
DAMPINGS = ("restitution", "viscous")
NEIGHBOURS = ("skin", "every-step")  # skin lists (the default skin) or a rebuild every step (skin = 0)
TANGENTIALS = ("incremental", "total")  # the tangential spring's form (physics/hertz_mindlin.py)
#: the benchmarks whose result the tangential form can change (the others have no tangential spring:
#: normal impacts, a frictionless gas), so "total" runs only on these
TANGENTIAL_BENCHMARKS = ("rebound", "packing")

#: dt / t_R from 0.02 to 2, log-spaced, 8 points per decade (every other point: 4 per decade)
DT_FINE = tuple(float(f"{0.02 * 10 ** (k / 8):.3g}") for k in range(17))
DT_COARSE = DT_FINE[::2]
#: below 0.02 t_R, for the restitution benchmark only (the one that needs it to reach 1e-4 .. 1e-3)
DT_LOW = tuple(float(f"{0.02 * 10 ** (k / 8):.3g}") for k in (-8, -6, -4, -2))

#: benchmark -> (tolerance on its error, what the error is). Packing: see ``PACKING_NOTE``.
TOLERANCES = {
    "restitution": (2e-3, "max over contact phases of |e_out - e_in|, Chung & Ooi test 3 "
                          "(Al oxide, e_in = 0.5, 3.9 m/s)"),
    "duration": (5e-3, "max over contact phases of |t_c / t_c,Hertz - 1|, test 1 (glass spheres, e = 1, 20 m/s)"),
    "rebound": (0.2, "max over contact phases of |phi' - phi'_rigid| [deg], test 4 at 45 deg "
                     "(sliding, e = 0.98, mu = 0.092)"),
    "packing": (2e-2, "|phi / phi_ref - 1|, settled pour (packing fraction in a bulk slab) vs the mean of "
                      "reference runs at the smallest dt"),
    "energy": (1e-3, "max over samples of |E / E_0 - 1|, E = kinetic + Hertz elastic energy, elastic "
                     "frictionless gas in a closed box"),
}
#: an elastic (or any) single contact whose rebound kinetic energy exceeds the incoming one by more than
#: (1 + ENERGY_GAIN_E)^2 - 1 is "failed: energy gained" (for a normal impact: e_out > 1 + ENERGY_GAIN_E)
ENERGY_GAIN_E = 2e-3
#: the elastic gas is "failed: energy gained" when E_end / E_0 - 1 exceeds this (10 x its tolerance)
ENERGY_GAIN_GAS = 1e-2
PACKING_NOTE = ("The packing fraction of a 1000-sphere pour is chaotic: pours that differ only by 1e-7 m in the "
                "initial positions, or by the order of floating-point sums, settle to packing fractions that differ "
                "by up to about 1 %. The tolerance is therefore 2 %; the scatter measured in this sweep is below.")
BENCHMARKS = tuple(TOLERANCES)
SINGLE_CONTACT = ("restitution", "duration", "rebound")


@dataclass(frozen=True, order=True)
class Method:
    integrator: str = "verlet"
    precision: str = "float64"
    damping: str = "restitution"
    neighbours: str = "skin"
    tangential: str = "incremental"

    def sim_options(self) -> dict:
        """Simulation keyword arguments (precision is passed separately)."""
        opts = {"integrator": self.integrator, "damping": self.damping, "tangential": self.tangential}
        if self.neighbours == "every-step":
            opts["skin"] = 0.0
        return opts

    @property
    def label(self) -> str:
        short = {"float64": "f64", "float32": "f32", "restitution": "rest", "viscous": "visc", "skin": "skin",
                 "every-step": "rebuild", "incremental": "incr", "total": "total"}
        return (f"{self.integrator}/{short[self.precision]}/{short[self.damping]}/{short[self.neighbours]}/"
                f"{short[self.tangential]}")


ALL_METHODS = tuple(Method(*c) for c in itertools.product(INTEGRATORS, PRECISIONS, DAMPINGS, NEIGHBOURS,
                                                          TANGENTIALS))
BASELINE = Method("verlet", "float32", "restitution", "skin")  # the package defaults
REFERENCE = Method("verlet", "float64", "restitution", "skin")  # the packing reference (per damping form)


@dataclass(frozen=True)
class Settings:
    """Sizes of the benchmarks (full or quick)."""

    phases: tuple = tuple((k + 0.5) / 12 for k in range(12))  # contact start within a step (gap_steps)
    pour_lattice: tuple = (10, 10, 10)
    pour_duration: float = 0.15  # s; the 1000-sphere bed has settled by about 0.12 s
    reference_realizations: int = 5  # reference pours at the smallest dt, perturbed by 1e-7 m
    gas_lattice: tuple = (10, 10, 10)
    gas_duration: float = 0.05  # s, about 50 collisions per sphere
    gas_speed: float = 0.3  # m/s, standard deviation of each initial velocity component
    energy_samples: int = 20


FULL = Settings()
QUICK = Settings(phases=tuple((k + 0.5) / 6 for k in range(6)), pour_lattice=(6, 6, 6), pour_duration=0.1,
                 reference_realizations=2, gas_lattice=(5, 5, 5), gas_duration=0.02)


@dataclass(frozen=True)
class RunSpec:
    benchmark: str
    method: Method
    dt_ratio: float  # dt / t_R of the benchmark's material
    settings: Settings = field(default=FULL, compare=False)
    realization: int = 0  # > 0: a perturbed reference pour

    @property
    def key(self) -> tuple:
        return (self.benchmark, self.method, self.dt_ratio, self.realization)

    def estimated_cost(self) -> float:
        """Rough particle-steps, to start the longest runs first."""
        s = self.settings
        if self.benchmark in ("packing", "energy"):
            lattice, duration = ((s.pour_lattice, s.pour_duration) if self.benchmark == "packing"
                                 else (s.gas_lattice, s.gas_duration))
            rebuild = 5.0 if self.method.neighbours == "every-step" else 1.0  # a rebuild costs about 4 steps
            return _count(lattice) * duration / (self.dt_ratio * 1.224e-4) * rebuild
        return 2000.0 * len(s.phases) * 5.0 / self.dt_ratio  # host-bound: a step costs about 2000 particle-steps


def _count(lattice) -> int:
    return lattice[0] * lattice[1] * lattice[2]


def full_sweep() -> list[RunSpec]:
    """Every method on every benchmark. Single contacts and the gas on the fine dt grid (restitution also
    below it, down to 0.002 t_R), the pour on the coarse one; with a rebuild every step (which costs
    3-4x) the many-particle scenes start at 0.112 t_R; plus the perturbed reference pours at the
    smallest dt for each damping form."""
    runs = []
    for m in ALL_METHODS:
        for b in SINGLE_CONTACT:
            if m.tangential != "incremental" and b not in TANGENTIAL_BENCHMARKS:
                continue
            runs += [RunSpec(b, m, f) for f in ((DT_LOW + DT_FINE) if b == "restitution" else DT_FINE)]
        every = m.neighbours == "every-step"
        if m.tangential == "incremental":
            runs += [RunSpec("energy", m, f) for f in (DT_FINE[6:] if every else DT_FINE)]
        runs += [RunSpec("packing", m, f) for f in (DT_COARSE[3:] if every else DT_COARSE)]
    for d in DAMPINGS:
        runs += [RunSpec("packing", replace(REFERENCE, damping=d), DT_FINE[0], realization=k)
                 for k in range(1, FULL.reference_realizations)]
    return runs


def quick_sweep() -> list[RunSpec]:
    """A handful of runs that exercise every benchmark and every classification: verlet/float64 is ok at
    0.1 t_R; test 1 at 0.632 t_R gains energy without tripping a run-time detector; 2 t_R trips them; a
    float32, viscous, rebuild-every-step method runs once."""
    m, q = REFERENCE, QUICK
    other = Method("euler", "float32", "viscous", "every-step")
    runs = [RunSpec("restitution", m, 0.1, q), RunSpec("restitution", m, 2.0, q), RunSpec("restitution", other, 0.1, q),
            RunSpec("duration", m, 0.1, q), RunSpec("duration", m, 0.632, q), RunSpec("duration", m, 2.0, q),
            RunSpec("rebound", m, 0.1, q), RunSpec("rebound", replace(m, tangential="total"), 0.1, q),
            RunSpec("energy", m, 0.1, q), RunSpec("energy", m, 2.0, q),
            RunSpec("packing", m, 0.05, q), RunSpec("packing", m, 0.05, q, realization=1),
            RunSpec("packing", m, 0.1, q), RunSpec("packing", replace(m, tangential="total"), 0.1, q),
            RunSpec("packing", m, 2.0, q)]
    return runs
