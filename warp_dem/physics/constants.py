"""The contact law's constants of a pair of materials, and the geometry of one contact, as named structs
(per precision and cohesion model).

``Model`` holds an array of ``PairConstants`` for every pair of sphere materials and every (material, wall);
the force passes read ``c.youngs`` and so on. Values from ``materials.PairParameters``, field by field:

    youngs            E* [Pa], effective Young's modulus of the pair
    shear             G* [Pa], effective shear modulus
    damping           dimensionless damping constant of the pair (materials.pair_parameters)
    static_friction   mu_s
    friction          mu_k, kinetic
    rolling_friction  mu_r
  with a cohesion model (cohesion.py), also:
    adhesion          its strength: k [J/m^3] of SJKR, w [J/m^2] of JKR, gamma [N/m] of a bridge (0: a dry pair)
  and with liquid bridges:
    bridge_volume, bridge_contact_angle, bridge_viscosity     V [m^3], theta [rad], mu [Pa s]

``ContactGeometry`` is what a sphere-sphere, sphere-plane or sphere-triangle contact hands the one contact law
(``hertz_mindlin.make_contact_law``):

    normal     unit, from sphere i into its partner or the wall
    overlap    delta [m] (> 0; JKR and bridges: down to where a held contact lets go)
    v_contact  contact-point velocity of i relative to the partner or wall [m/s] (the spring's)
    v_damp     the same, as the dashpots see it [m/s]
    twist      the pair's rotation about the normal over this step [rad], (w_i + w_j)/2 . n dt
    r_eff      R* [m] (R for a wall)
    m_eff      m* [kg] (m for a wall)
  with SJKR, also:
    area       [m^2] of the circle where the two surfaces intersect

A scene without cohesion gets the structs it had before cohesion existed: the same fields, in the same order.
"""

import functools

import warp as wp

from ..precision import types

PAIR_FIELDS = ("youngs", "shear", "damping", "static_friction", "friction", "rolling_friction")
#: the fields each cohesion model adds to the pair constants
COHESION_FIELDS = {"": (), "sjkr": ("adhesion",), "jkr": ("adhesion",),
                   "bridge": ("adhesion", "bridge_volume", "bridge_contact_angle", "bridge_viscosity")}
GEOMETRY_FIELDS = ("normal", "overlap", "v_contact", "v_damp", "twist", "r_eff", "m_eff")


def _struct(name: str, fields: dict):
    """A ``wp.struct`` named ``name`` with ``fields`` {name: type}, in that order."""
    return wp.struct(type(name, (), {"__annotations__": dict(fields), "__module__": __name__}))


def pair_constants_struct(scalar, cohesion: str = ""):
    """The ``PairConstants`` struct in precision ``scalar`` (wp.float32 or wp.float64) for the scene's
    ``cohesion`` model (module docstring). One struct per (scalar, fields), however it is asked for."""
    if cohesion not in COHESION_FIELDS:
        raise ValueError(f"cohesion={cohesion!r}; allowed: {', '.join(map(repr, COHESION_FIELDS))}")
    return _pair_constants_struct(scalar, PAIR_FIELDS + COHESION_FIELDS[cohesion])


@functools.cache
def _pair_constants_struct(scalar, fields: tuple):
    # (distinct names for distinct layouts, so that generated code never meets two structs of one name)
    name = {len(PAIR_FIELDS): "PairConstants", len(PAIR_FIELDS) + 1: "CohesivePairConstants"}.get(len(fields),
                                                                                                 "BridgePairConstants")
    return _struct(name, {field: scalar for field in fields})


def pair_constants_array(rows, scalar, device, cohesion: str = "") -> wp.array:
    """A wp.array of PairConstants from ``materials.PairParameters`` records (at least one row)."""
    struct = pair_constants_struct(scalar, cohesion)
    items = []
    for c in rows:
        s = struct()
        for name in PAIR_FIELDS + COHESION_FIELDS[cohesion]:
            value = getattr(c, name)
            if name == "bridge_volume" and not c.cohesion:
                value = 1.0  # a dry pair in a wet scene: never read, but a volume of 0 would divide by zero
            setattr(s, name, scalar(value))
        items.append(s)
    return wp.array(items, dtype=struct, device=device)


def contact_geometry_struct(scalar, cohesion: str = ""):
    """The ``ContactGeometry`` struct in precision ``scalar`` (module docstring); ``cohesion`` "sjkr": with the
    area of the surfaces' intersection circle too (the other models need nothing more)."""
    return _contact_geometry_struct(scalar, cohesion == "sjkr")


@functools.cache
def _contact_geometry_struct(scalar, area: bool):
    vec3 = types(scalar).vec3
    fields = {name: vec3 if name in ("normal", "v_contact", "v_damp") else scalar for name in GEOMETRY_FIELDS}
    if area:
        fields["area"] = scalar
    return _struct("SJKRContactGeometry" if area else "ContactGeometry", fields)
