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
* ``JKR(work_of_adhesion)``: Johnson, Kendall and Roberts (1971), with its hysteresis. w [J/m^2] is the
  work of adhesion of the two surfaces (w = 2 gamma for like surfaces of surface energy gamma; LAMMPS'
  granular ``jkr`` takes gamma and writes its pull-off 3 pi gamma R*, the same 1.5 pi w R*). With K = 4/3 E*
  and a the contact radius: delta = a^2/R* - sqrt(2 pi w a / E*), F = 4 E* a^3 / (3 R*) - sqrt(8 pi w E* a^3).
  A contact forms when the surfaces touch (delta = 0) and holds in tension until the rupture overlap
  delta_c = -3/4 (pi^2 w^2 R* / E*^2)^(1/3) (the curve's turning point in delta, where F = -5/9 F_c);
  the pull-off force of a load-controlled test is F_c = 1.5 pi w R*. The tangential spring takes k_t = 8 G* a
  with JKR's a, and the Coulomb limit mu |F + 2 F_c| (Thornton and Yin 1991: friction rides on the load the
  adhesion adds). The damping is the Hertz form's with JKR's a.
* ``LiquidBridge(volume, surface_tension, contact_angle=0, viscosity=0)``: a pendular liquid bridge (Willett
  et al. 2000, Langmuir 16, 9396: their closed form, eq. 12-13): F = 2 pi R gamma cos(theta) / (1 + 2.1 S+ +
  10 S+^2), S+ = (S/2) sqrt(R/V), S the gap between the surfaces, R = 2 R* (the radius of equal spheres, the
  harmonic mean 2 R_i R_j / (R_i + R_j) of unequal ones; a sphere on a wall: R), V the liquid volume of the
  bridge [m^3], gamma the surface tension [N/m], theta the contact angle [rad]. A bridge forms when the
  surfaces touch and lasts until the rupture distance S_c = (1 + theta/2)(V*^(1/3) + 0.1 V*^(2/3)) R, V* =
  V / R^3 (Lian et al. 1993, as Willett quotes it); while the spheres overlap it pulls with its S = 0 value,
  2 pi R gamma cos(theta), less than Hertz's push. ``viscosity`` mu [Pa s] adds the lubrication force of
  the liquid, 6 pi mu R*^2 v_n / max(S, S_min), S_min = 1e-3 R* (Pitois et al. 2000's form with R*; v_n > 0
  closing), which resists the spheres' approach and separation.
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


@dataclass(frozen=True)
class JKR:
    """JKR adhesion with hysteresis (module docstring): ``work_of_adhesion`` w [J/m^2] >= 0 (w = 2 gamma
    for two like surfaces)."""

    work_of_adhesion: float
    kind: ClassVar[str] = "jkr"

    def __post_init__(self):
        object.__setattr__(self, "work_of_adhesion",
                           ck.real("JKR: work_of_adhesion", self.work_of_adhesion, 0.0, allowed=">= 0 J/m^2"))

    @property
    def strength(self) -> float:
        return self.work_of_adhesion


@dataclass(frozen=True)
class LiquidBridge:
    """A pendular liquid bridge (module docstring, Willett et al. 2000): ``volume`` V [m^3] > 0 of liquid in
    each bridge, ``surface_tension`` gamma [N/m] >= 0, ``contact_angle`` theta [rad] in [0, pi/2),
    ``viscosity`` mu [Pa s] >= 0 (0: no lubrication force)."""

    volume: float
    surface_tension: float
    contact_angle: float = 0.0
    viscosity: float = 0.0
    kind: ClassVar[str] = "bridge"

    def __post_init__(self):
        for name, lo, allowed in (("volume", None, "> 0 m^3"), ("surface_tension", 0.0, ">= 0 N/m"),
                                  ("contact_angle", 0.0, "0 <= theta < pi/2 rad"), ("viscosity", 0.0, ">= 0 Pa s")):
            object.__setattr__(self, name, ck.real(f"LiquidBridge: {name}", getattr(self, name), lo, allowed=allowed))
        if not self.volume > 0.0:
            raise ValueError(f"LiquidBridge: volume={self.volume!r} is out of range; allowed: > 0 m^3")
        if not self.contact_angle < 0.5 * math.pi:
            raise ValueError(f"LiquidBridge: contact_angle={self.contact_angle!r} is out of range; allowed: "
                             "0 <= theta < pi/2 rad (a wetting liquid)")

    @property
    def strength(self) -> float:
        return self.surface_tension


#: the cohesion models by their ``kind``
MODELS = {SJKR.kind: SJKR, JKR.kind: JKR, LiquidBridge.kind: LiquidBridge}
#: the fields of each model (a scene file's keys), the strength first
FIELDS = {SJKR.kind: ("energy_density",), JKR.kind: ("work_of_adhesion",),
          LiquidBridge.kind: ("surface_tension", "volume", "contact_angle", "viscosity")}
#: the models whose contacts hold while the surfaces are apart (the list keeps such pairs, a flag each)
HELD = ("jkr", "bridge")


def bridge_rupture(volume, contact_angle, radius):
    """The rupture distance S_c [m] of a liquid bridge: (1 + theta/2)(V*^(1/3) + 0.1 V*^(2/3)) R, V* = V/R^3."""
    v = volume / radius**3
    return (1.0 + 0.5 * contact_angle) * (v ** (1.0 / 3.0) + 0.1 * v ** (2.0 / 3.0)) * radius


def bridge_force(gap, volume, surface_tension, contact_angle, radius):
    """Willett's capillary force [N] (> 0, attractive) at ``gap`` S >= 0 (0 while overlapping): 2 pi R gamma
    cos(theta) / (1 + 2.1 S+ + 10 S+^2), S+ = (S/2) sqrt(R/V); NumPy arrays welcome."""
    s_plus = 0.5 * gap * (radius / volume) ** 0.5
    return 2.0 * math.pi * radius * surface_tension * math.cos(contact_angle) / (1.0 + 2.1 * s_plus + 10.0 * s_plus**2)


def jkr_rupture(w, youngs, r_eff):
    """The JKR rupture overlap delta_c [m] (< 0): -3/4 (pi^2 w^2 R* / E*^2)^(1/3); NumPy arrays welcome."""
    return -0.75 * (math.pi**2 * w**2 * r_eff / youngs**2) ** (1.0 / 3.0)


def jkr_pull_off(w, r_eff):
    """The JKR pull-off force F_c [N] of a load-controlled test: 1.5 pi w R*."""
    return 1.5 * math.pi * w * r_eff


def jkr_curve(w, youngs, r_eff, a):
    """(delta [m], F [N]) of contact radii ``a`` [m] on the JKR curve (module docstring)."""
    delta = a**2 / r_eff - (2.0 * math.pi * w * a / youngs) ** 0.5
    force = 4.0 * youngs * a**3 / (3.0 * r_eff) - (8.0 * math.pi * w * youngs * a**3) ** 0.5
    return delta, force


def reach(pair, r_eff) -> float:
    """How far apart [m] a held contact's surfaces can be (``pair``: a ``materials.PairParameters``, R* its
    largest): |delta_c| of JKR, a bridge's S_c (of R = 2 R*), 0 for the others."""
    if pair.cohesion == "jkr":
        return -jkr_rupture(pair.adhesion, pair.youngs, r_eff)
    if pair.cohesion == "bridge":
        return bridge_rupture(pair.bridge_volume, pair.bridge_contact_angle, 2.0 * r_eff)
    return 0.0


def check(name: str, value):
    """``value`` as a cohesion model (None: none), or a TypeError naming ``name``."""
    if value is None or isinstance(value, tuple(MODELS.values())):
        return value
    raise TypeError(f"{name}={value!r} must be None or a cohesion model ({', '.join(m.__name__ for m in MODELS.values())})")


def pair_cohesion(a, b, rigid_wall: bool = False) -> dict:
    """The ``materials.PairParameters`` fields of the pair of materials' cohesion models ``a`` and ``b``
    (empty for none): both of one kind; the strength (k, w, gamma) mixed by the geometric mean (Berthelot's
    rule for surface energies, the value itself for like materials), a bridge's volume, contact angle and
    viscosity by the mean; ``rigid_wall``: ``b`` is a wall without a material, the pair takes ``a``'s. Two
    different models raise ValueError naming both."""
    if rigid_wall:
        b = a
    if a is None or b is None:
        return {}
    if a.kind != b.kind:
        raise ValueError(f"cohesion: a pair of materials with cohesion={a!r} and cohesion={b!r}; allowed: one model "
                         "for both (or None on one side: that pair is not cohesive)")
    sa, sb = a.strength, b.strength
    out = {"cohesion": a.kind, "adhesion": sa if sa == sb else math.sqrt(sa * sb)}
    if a.kind == "bridge":
        out.update({f"bridge_{name}": 0.5 * (getattr(a, name) + getattr(b, name))
                    for name in ("volume", "contact_angle", "viscosity")})
    return out


def well_depth(kind: str, strength, youngs, r_eff, pair=None):
    """The most energy [J] one contact's cohesion can give the motion. SJKR: the depth of the well of
    Hertz's energy less the pull's, taking A = 2 pi R* delta (the small-overlap area, pair or wall): U = 8/15
    E* sqrt(R*) delta^(5/2) - pi k R* delta^2 is least at delta_e = 9 pi^2 k^2 R* / (4 E*^2), W = pi k R*
    delta_e^2 / 5. JKR: F_c (delta_0 - delta_c), the pull-off force over the span of overlaps between the
    rupture and the unloaded contact (more than the curve's area there). NumPy arrays welcome. The energy
    budget (energy.py) adds it per possible contact."""
    if kind == "bridge":  # at most the force at contact over the rupture distance (and Hertz's well below it)
        radius = 2.0 * r_eff
        f0 = 2.0 * math.pi * radius * strength
        delta_e = (f0 / (4.0 / 3.0 * youngs * r_eff**0.5)) ** (2.0 / 3.0)
        return f0 * (bridge_rupture(pair.bridge_volume, pair.bridge_contact_angle, radius) + delta_e)
    if kind == "jkr":  # at most F_c over the overlaps a contact can snap through, delta_c to delta_0 = a_0^2/(3 R*)
        a0 = (9.0 * math.pi * strength * r_eff**2 / (2.0 * youngs)) ** (1.0 / 3.0)
        return jkr_pull_off(strength, r_eff) * (a0**2 / (3.0 * r_eff) - jkr_rupture(strength, youngs, r_eff))
    if kind != "sjkr":
        raise ValueError(f"cohesion: kind={kind!r}; allowed: {', '.join(map(repr, MODELS))}")
    delta_e = 9.0 * math.pi**2 * strength**2 * r_eff / (4.0 * youngs**2)
    return math.pi * strength * r_eff * delta_e**2 / 5.0


def to_table(model) -> dict:
    """A model as a scene file's inline table: ``{model = "sjkr", energy_density = ...}``."""
    return {"model": model.kind, **{name: getattr(model, name) for name in FIELDS[model.kind]}}


def from_table(where: str, table) -> object:
    """The model a scene file's ``cohesion`` table names; a ValueError naming ``where``, the key and what
    is allowed otherwise."""
    if not isinstance(table, dict) or table.get("model") not in MODELS:
        raise ValueError(f"{where}: cohesion={table!r}; allowed: a table with model = one of "
                         f"{', '.join(map(repr, MODELS))} and its fields")
    kind = table["model"]
    keys = set(table) - {"model"}
    if not keys <= set(FIELDS[kind]):
        raise ValueError(f"{where}: cohesion of model {kind!r} has keys {sorted(keys)}; allowed: "
                         f"{', '.join(map(repr, FIELDS[kind]))}")
    return MODELS[kind](**{k: table[k] for k in keys})
