"""Materials and the per-pair constants derived from them once, when a simulation is built.

Effective moduli (Lee & Gardner, after Hertz and Mindlin; LIGGGHTS ``createGeff``):
    E* = [(1 - nu_i^2)/E_i + (1 - nu_j^2)/E_j]^-1
    G* = [2(2 - nu_i)(1 + nu_i)/E_i + 2(2 - nu_j)(1 + nu_j)/E_j]^-1
A perfectly rigid wall (``material=None``) drops its term: E* = E/(1 - nu^2), G* = G/(2 - nu).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from . import cohesion as coh
from . import validate as ck
from .restitution import beta_no_tension, zeta_viscous


def _check(name: str, value, ok, allowed: str) -> None:
    if not ok:
        raise ValueError(f"Material: {name}={value!r} is out of range; allowed: {allowed}")


@dataclass(frozen=True)
class Material:
    """Physical values of one material, SI units.

    density [kg/m^3] > 0, youngs_modulus [Pa] > 0, 0 <= poisson_ratio < 0.5,
    0 < restitution <= 1 (normal coefficient of restitution), friction >= 0 (kinetic, mu_k),
    static_friction >= friction (mu_s; None means equal to friction), rolling_friction >= 0 (mu_r),
    cohesion: None or a cohesion model (``wd.SJKR``; cohesion.py), for its pairs and its rigid walls.
    """

    density: float
    youngs_modulus: float
    poisson_ratio: float
    restitution: float
    friction: float
    static_friction: float | None = None
    rolling_friction: float = 0.0
    cohesion: object = None

    def __post_init__(self):
        coh.check("Material: cohesion", self.cohesion)
        for name in ("density", "youngs_modulus", "poisson_ratio", "restitution", "friction", "static_friction",
                     "rolling_friction"):  # numpy scalars are welcome; store plain floats
            value = getattr(self, name)
            if isinstance(value, numbers.Real) and not isinstance(value, bool):
                object.__setattr__(self, name, float(value))
        for name in ("density", "youngs_modulus", "poisson_ratio", "restitution", "friction", "rolling_friction"):
            ck.real(f"Material: {name}", getattr(self, name))  # finite and real before comparing (TypeError)
        if self.static_friction is not None:
            ck.real("Material: static_friction", self.static_friction)
        _check("density", self.density, self.density > 0, "> 0 kg/m^3")
        _check("youngs_modulus", self.youngs_modulus, self.youngs_modulus > 0, "> 0 Pa")
        _check("poisson_ratio", self.poisson_ratio, 0.0 <= self.poisson_ratio < 0.5, "0 <= poisson_ratio < 0.5")
        _check("restitution", self.restitution, 0.0 < self.restitution <= 1.0, "0 < restitution <= 1")
        _check("friction", self.friction, self.friction >= 0.0, ">= 0")
        if self.static_friction is not None:  # None stays None, so dataclasses.replace(friction=) follows
            _check("static_friction", self.static_friction, self.static_friction >= self.friction,
                   f">= friction ({self.friction}), or None for equal to friction")
        _check("rolling_friction", self.rolling_friction, self.rolling_friction >= 0.0, ">= 0")

    @property
    def mu_s(self) -> float:
        """The static friction coefficient in effect: ``static_friction``, or ``friction`` if None."""
        return self.friction if self.static_friction is None else self.static_friction

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


@dataclass(frozen=True)
class PairParameters:
    """Constants of one material pair (a particle material against a particle material or a wall).

    ``damping`` is dimensionless: 2 sqrt(5/6) |beta| for the restitution-based (Tsuji/LIGGGHTS) form,
    with beta corrected for the clipped (never attractive) normal force; or zeta, the dimensionless
    constant viscous coefficient, for the seed paper's constant-coefficient form.
    """

    youngs: float  # E* [Pa]
    shear: float  # G* [Pa]
    restitution: float
    damping: float
    static_friction: float
    friction: float
    rolling_friction: float
    cohesion: str = ""  # the pair's cohesion model ("" none, "sjkr", "jkr", "bridge"; cohesion.py)
    adhesion: float = 0.0  # its strength: k [J/m^3] of "sjkr", w [J/m^2] of "jkr", gamma [N/m] of "bridge"
    bridge_volume: float = 0.0  # a liquid bridge's V [m^3]
    bridge_contact_angle: float = 0.0  # theta [rad]
    bridge_viscosity: float = 0.0  # mu [Pa s]


def _inv_term(m: Material | None, shear: bool) -> float:
    if m is None:  # rigid wall: E -> infinity
        return 0.0
    nu = m.poisson_ratio
    if shear:
        return 2.0 * (2.0 - nu) * (1.0 + nu) / m.youngs_modulus
    return (1.0 - nu * nu) / m.youngs_modulus


def pair_parameters(a: Material, b: Material | None, damping: str = "restitution") -> PairParameters:
    """Derive the pair constants of materials ``a`` and ``b`` (``None``: rigid wall of ``a``'s surface).

    Mixed pairs take the smaller restitution and the smaller friction coefficients (the weaker surface
    governs, as YADE does for friction); a rigid wall uses the particle's own surface values.
    """
    if not isinstance(a, Material) or not (b is None or isinstance(b, Material)):
        bad, name = (a, "a") if not isinstance(a, Material) else (b, "b")
        raise TypeError(f"pair_constants: {name}={bad!r} must be a warp_dem.Material{' or None' if name == 'b' else ''}")
    e_star = 1.0 / (_inv_term(a, False) + _inv_term(b, False))
    g_star = 1.0 / (_inv_term(a, True) + _inv_term(b, True))
    other = a if b is None else b
    e = min(a.restitution, other.restitution)
    if damping == "restitution":
        coefficient = 2.0 * math.sqrt(5.0 / 6.0) * abs(beta_no_tension(e))
    elif damping == "viscous":
        coefficient = zeta_viscous(e)
    else:
        raise ValueError(f"damping={damping!r} is not a damping form; allowed: 'restitution', 'viscous'")
    return PairParameters(
        youngs=e_star,
        shear=g_star,
        restitution=e,
        damping=coefficient,
        static_friction=min(a.mu_s, other.mu_s),
        friction=min(a.friction, other.friction),
        rolling_friction=min(a.rolling_friction, other.rolling_friction),
        **coh.pair_cohesion(a.cohesion, other.cohesion),
    )
