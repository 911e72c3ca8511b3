"""Inlets and outlets: where spheres enter a run and where they leave it.

An ``Inlet`` is a description (the scene's, immutable); ``InletFeed`` is its state in one run (how many
it has inserted, its random generator), saved in checkpoints. Spheres enter in batches at the
simulation's checks (every ``check_every`` steps): a batch brings the inlet's count up to
floor(rate (t - start)), capped at its total, placed at random in the inlet's box with no overlap
(random sequential addition, ``scene.random_placement``). What cannot be placed stays due and is
tried again at the next check; the first shortfall is reported with a warning.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from . import checks as ck
from .distributions import Radii
from .scene import random_placement

#: random draws per sphere before a batch gives up on it (the rest of the batch waits for the next check)
TRIES = 64


@dataclass(frozen=True)
class Inlet:
    """Spheres entering the box [lower, upper] [m] (centres drawn so that each lies wholly inside) at
    ``rate`` [spheres/s] from ``start`` to ``stop`` [s], at most ``count`` in all; radii a ``Radii``;
    ``materials`` indices into the scene's materials, drawn with ``fractions``; initial velocity
    ``velocity`` [m/s] plus a uniform random ``velocity_spread`` [m/s] on each component; ``seed``."""

    lower: tuple
    upper: tuple
    radii: Radii
    materials: tuple
    fractions: tuple
    rate: float
    count: int | None
    start: float
    stop: float
    velocity: tuple
    velocity_spread: float
    seed: int

    @property
    def total(self) -> float:
        """How many it inserts over the whole run (inf if it never stops)."""
        window = self.rate * (self.stop - self.start)
        return float(min(self.count if self.count is not None else math.inf, window))

    def due(self, t: float) -> int:
        """How many it has inserted by time ``t`` [s] when on schedule."""
        if t < self.start:
            return 0
        n = math.floor(self.rate * (min(t, self.stop) - self.start) * (1.0 + 1e-12))  # t is steps x dt
        return int(min(n, self.total))

    def to_dict(self) -> dict:
        d = dict(vars(self))
        d["radii"] = dict(vars(self.radii))
        return d

    @staticmethod
    def from_dict(d: dict) -> "Inlet":
        d = dict(d)
        r = d["radii"]
        d["radii"] = Radii(r["kind"], tuple(r["values"]), tuple(r["weights"]), r["lo"], r["hi"], r["center"],
                           r["spread"])
        return Inlet(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def make_inlet(lower, upper, radii, material_ids, fractions, rate, count, start, stop, velocity, velocity_spread,
               seed, domain) -> Inlet:
    """An ``Inlet`` from ``Scene.add_inlet``'s arguments, every one checked (the message names it)."""
    who = "add_inlet"
    lo, hi = ck.vec3(f"{who}: lower", lower), ck.vec3(f"{who}: upper", upper)
    if radii is None:
        raise ValueError(f"{who}: radii is required: a radius [m] or a warp_dem.Radii")
    spec = Radii.of(radii)
    if (hi - lo < 2.0 * spec.hi).any():
        raise ValueError(f"{who}: radii up to {spec.hi:g} m do not fit in the box lower={lo.tolist()}, "
                         f"upper={hi.tolist()}; allowed: every side at least the largest diameter {2 * spec.hi:g} m")
    if domain is not None and ((lo < domain[0]).any() or (hi > domain[1]).any()):
        raise ValueError(f"{who}: the box lower={lo.tolist()}, upper={hi.tolist()} is not inside the domain "
                         f"{np.asarray(domain[0]).tolist()} - {np.asarray(domain[1]).tolist()}; allowed: inside it")
    t0 = ck.real(f"{who}: start", start, 0.0, allowed=">= 0 s")
    t1 = math.inf if stop is None else ck.real(f"{who}: stop", stop, t0, lo_open=True, allowed=f"> start ({t0:g} s)")
    n = None if count is None else ck.integer(f"{who}: count", count, 1)
    if rate is None:
        if n is None or stop is None:
            raise ValueError(f"{who}: give rate [spheres/s], or count with stop (count spheres spread evenly over "
                             "[start, stop])")
        r = n / (t1 - t0)
    else:
        r = ck.real(f"{who}: rate", rate, 0.0, lo_open=True, allowed="> 0 spheres/s")
    f = ck.real_array(f"{who}: fractions", fractions, (len(material_ids),))
    if (f < 0).any() or not f.sum() > 0:
        raise ValueError(f"{who}: fractions={f.tolist()} must be >= 0 with a positive sum")
    v = ck.vec3(f"{who}: velocity", velocity)
    spread = ck.real(f"{who}: velocity_spread", velocity_spread, 0.0, allowed=">= 0 m/s")
    return Inlet(tuple(lo.tolist()), tuple(hi.tolist()), spec, tuple(int(m) for m in material_ids),
                 tuple((f / f.sum()).tolist()), float(r), n, t0, t1, tuple(v.tolist()), spread,
                 ck.integer(f"{who}: seed", seed, 0))


class InletFeed:
    """One inlet's progress in a run: spheres inserted, the random generator, the shortfall reported."""

    def __init__(self, inlet: Inlet, index: int):
        self.inlet, self.index = inlet, index
        self.inserted = 0
        self.rng = np.random.default_rng(inlet.seed)
        self.reported = False

    def batch(self, t: float, others_x: np.ndarray, others_r: np.ndarray, planes, triangles=None) -> tuple:
        """The spheres to insert at time ``t`` [s]: (positions (n,3) [m], radii (n,), material indices (n,),
        velocities (n,3) [m/s]); n may be 0. ``others_x``, ``others_r``: the active spheres; ``planes``
        and mesh ``triangles``: the walls that are on, where they are now."""
        inlet = self.inlet
        want = inlet.due(t) - self.inserted
        if want <= 0:
            return None
        r = np.sort(inlet.radii.sample(want, self.rng))[::-1]
        lo, hi = np.asarray(inlet.lower), np.asarray(inlet.upper)
        x = random_placement(lo, hi, r, others_x, others_r, planes, self.rng, TRIES, triangles)
        n = len(x)
        if n < want and not self.reported:
            self.reported = True
            warnings.warn(f"inlet {self.index}: at t = {t:.6g} s, {want - n} of the {want} spheres due could not be "
                          "placed without overlap (the box is full); they stay due and are tried at every check. "
                          "Enlarge the inlet's box, lower its rate, or check that the spheres leave it "
                          "(this warning is given once per inlet; sim.stats() counts the shortfall)",
                          RuntimeWarning, stacklevel=4)
        mats = self.rng.choice(np.asarray(inlet.materials), size=n, p=np.asarray(inlet.fractions))
        v = np.tile(np.asarray(inlet.velocity), (n, 1))
        if inlet.velocity_spread > 0:
            v = v + self.rng.uniform(-inlet.velocity_spread, inlet.velocity_spread, (n, 3))
        self.inserted += n
        return x, r[:n], mats.astype(np.int32), v

    def shortfall(self, t: float) -> int:
        return max(self.inlet.due(t) - self.inserted, 0)

    def save(self) -> dict:
        return {"inserted": self.inserted, "rng": self.rng.bit_generator.state, "reported": self.reported}

    def restore(self, d: dict) -> None:
        self.inserted, self.reported = int(d["inserted"]), bool(d["reported"])
        self.rng.bit_generator.state = d["rng"]


def with_inlet_spheres(scene):
    """A copy of ``scene`` with, for each inlet and material, its smallest and largest sphere at the top
    of its box moving at its fastest: what the time step, the expected impact speed and the deepest
    overlap must allow for before the inlets have inserted anything (the copy is never simulated)."""
    if not scene.inlets:
        return scene
    out = scene.reordered(np.arange(scene.num_spheres))
    for inlet in scene.inlets:
        lo, hi = np.asarray(inlet.lower), np.asarray(inlet.upper)
        v = np.asarray(inlet.velocity) + np.sign(inlet.velocity) * inlet.velocity_spread
        v = np.where(v == 0.0, inlet.velocity_spread, v)
        for m in inlet.materials:
            for r in (inlet.radii.lo, inlet.radii.hi):
                top = np.where(np.asarray(scene.gravity) < 0, hi - r, np.where(np.asarray(scene.gravity) > 0,
                                                                               lo + r, 0.5 * (lo + hi)))
                out.add_spheres(top, r, scene.materials[m], velocities=v)
    return out
