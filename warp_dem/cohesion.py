"""Cohesion: what a sticky material adds to the Hertz-Mindlin contact law (physics/hertz_mindlin.py).

A ``Material(cohesion=...)`` takes one of these models; a pair of materials is cohesive when both are,
with the same model (their strengths mixed as ``pair_cohesion`` says), and a sphere on a perfectly rigid
wall (``material=None``) takes the sphere's own. Only the models a scene uses are compiled in.

* ``SJKR(energy_density)``: LIGGGHTS' ``cohesion sjkr`` (src/cohesion_model_sjkr.h): while the spheres
  overlap, an attractive normal force k A, A the area of the circle where the two spheres intersect
  (pi a^2, a^2 = delta (2S - delta)(2R_i - delta)(2R_j - delta) / (4 d^2), S = R_i + R_j, d the distance of
  the centres; a sphere on a wall: A = pi delta (2R - delta)), k [J/m^3] the cohesion energy density. As
  in LIGGGHTS, the Coulomb limit sees the net normal force, mu |F_n - k A|, so a LIGGGHTS calibration
  carries over unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from . import validate as ck


@dataclass(frozen=True)
class SJKR:
    """Simplified JKR cohesion (LIGGGHTS ``cohesion sjkr``): an attractive normal force k A while two
    surfaces overlap, A the area of their intersection circle; ``energy_density`` k [J/m^3] >= 0."""

    energy_density: float
    kind: ClassVar[str] = "sjkr"

    def __post_init__(self):
        object.__setattr__(self, "energy_density",
                           ck.real("SJKR: energy_density", self.energy_density, 0.0, allowed=">= 0 J/m^3"))

    @property
    def strength(self) -> float:
        return self.energy_density


#: the cohesion models by their ``kind``
MODELS = {SJKR.kind: SJKR}
#: the strength field of each model (a scene file's key)
FIELDS = {SJKR.kind: "energy_density"}


def check(name: str, value):
    """``value`` as a cohesion model (None: none), or a TypeError naming ``name``."""
    if value is None or isinstance(value, tuple(MODELS.values())):
        return value
    raise TypeError(f"{name}={value!r} must be None or a cohesion model ({', '.join(m.__name__ for m in MODELS.values())})")


def pair_cohesion(a, b, rigid_wall: bool = False) -> tuple[str, float]:
    """(kind, strength) of the pair of materials' cohesion models ``a`` and ``b`` ("" and 0 for none):
    both of one kind, strengths mixed by their geometric mean (Berthelot's rule for surface energies,
    the value itself for like materials); ``rigid_wall``: ``b`` is a wall without a material, the pair
    takes ``a``'s. Two different models raise ValueError naming both."""
    if rigid_wall:
        b = a
    if a is None or b is None:
        return "", 0.0
    if a.kind != b.kind:
        raise ValueError(f"cohesion: a pair of materials with cohesion={a!r} and cohesion={b!r}; allowed: one model "
                         "for both (or None on one side: that pair is not cohesive)")
    sa, sb = a.strength, b.strength
    return a.kind, sa if sa == sb else math.sqrt(sa * sb)


def well_depth(kind: str, strength, youngs, r_eff):
    """The most energy [J] one contact's cohesion can give the motion: the depth of the well of Hertz's
    energy less the pull's, taking A = 2 pi R* delta (the small-overlap area, pair or wall): U = 8/15 E*
    sqrt(R*) delta^(5/2) - pi k R* delta^2 is least at delta_e = 9 pi^2 k^2 R* / (4 E*^2), W = pi k R* delta_e^2
    / 5. NumPy arrays welcome. The energy budget (energy.py) adds it per possible contact."""
    if kind != "sjkr":
        raise ValueError(f"cohesion: kind={kind!r}; allowed: 'sjkr'")
    delta_e = 9.0 * math.pi**2 * strength**2 * r_eff / (4.0 * youngs**2)
    return math.pi * strength * r_eff * delta_e**2 / 5.0


def to_table(model) -> dict:
    """A model as a scene file's inline table: ``{model = "sjkr", energy_density = ...}``."""
    return {"model": model.kind, FIELDS[model.kind]: model.strength}


def from_table(where: str, table) -> object:
    """The model a scene file's ``cohesion`` table names; a ValueError naming ``where``, the key and what
    is allowed otherwise."""
    if not isinstance(table, dict) or table.get("model") not in MODELS:
        raise ValueError(f"{where}: cohesion={table!r}; allowed: a table with model = one of "
                         f"{', '.join(map(repr, MODELS))} and its fields")
    kind = table["model"]
    keys = set(table) - {"model"}
    if keys != {FIELDS[kind]}:
        raise ValueError(f"{where}: cohesion of model {kind!r} has keys {sorted(keys)}; allowed: {FIELDS[kind]!r}")
    return MODELS[kind](table[FIELDS[kind]])
