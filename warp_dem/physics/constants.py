"""The contact law's constants of a pair of materials, as one named struct (per precision).

``Model`` holds an array of them for every pair of sphere materials and every (material, wall); the
force passes read ``c.youngs`` and so on. Values from ``materials.pair_constants``.
"""

import functools

import warp as wp

from ..precision import types


def pair_constants_struct(scalar, cohesion: str = ""):
    """The ``PairConstants`` struct in precision ``scalar`` (wp.float32 or wp.float64); ``cohesion``: the
    scene's cohesion model (cohesion.py), whose strength then rides along (a dry scene's struct is the
    same as before there was cohesion). One struct per (scalar, cohesion), however it is asked for."""
    return _pair_constants_struct(scalar, cohesion)


@functools.cache
def _pair_constants_struct(scalar, cohesion):

    if not cohesion:
        @wp.struct
        class PairConstants:
            youngs: scalar  # E* [Pa], effective Young's modulus of the pair
            shear: scalar  # G* [Pa], effective shear modulus
            damping: scalar  # dimensionless damping constant of the pair (see materials.pair_constants)
            static_friction: scalar  # mu_s
            friction: scalar  # mu_k, kinetic
            rolling_friction: scalar  # mu_r

        return PairConstants

    if cohesion == "bridge":
        @wp.struct
        class BridgePairConstants:
            youngs: scalar
            shear: scalar
            damping: scalar
            static_friction: scalar
            friction: scalar
            rolling_friction: scalar
            adhesion: scalar  # the liquid's surface tension gamma [N/m]; 0 for a dry pair
            bridge_volume: scalar  # V [m^3]
            bridge_contact_angle: scalar  # theta [rad]
            bridge_viscosity: scalar  # mu [Pa s]

        return BridgePairConstants

    @wp.struct
    class CohesivePairConstants:
        youngs: scalar
        shear: scalar
        damping: scalar
        static_friction: scalar
        friction: scalar
        rolling_friction: scalar
        adhesion: scalar  # the cohesion's strength: k [J/m^3] of SJKR, w [J/m^2] of JKR; 0 for a dry pair

    return CohesivePairConstants


def pair_constants_array(rows, scalar, device, cohesion: str = "") -> wp.array:
    """A wp.array of PairConstants from ``materials.PairParameters`` records (at least one row)."""
    struct = pair_constants_struct(scalar, cohesion)
    items = []
    for c in rows:
        s = struct()
        s.youngs, s.shear, s.damping = scalar(c.youngs), scalar(c.shear), scalar(c.damping)
        s.static_friction, s.friction = scalar(c.static_friction), scalar(c.friction)
        s.rolling_friction = scalar(c.rolling_friction)
        if cohesion:
            s.adhesion = scalar(c.adhesion)
        if cohesion == "bridge":
            s.bridge_volume = scalar(c.bridge_volume if c.cohesion else 1.0)  # (a dry pair: any volume > 0)
            s.bridge_contact_angle = scalar(c.bridge_contact_angle)
            s.bridge_viscosity = scalar(c.bridge_viscosity)
        items.append(s)
    return wp.array(items, dtype=struct, device=device)


def contact_geometry_struct(scalar, cohesion: str = ""):
    """The ``ContactGeometry`` struct in precision ``scalar``: what a sphere-sphere, sphere-plane or
    sphere-triangle contact hands the one contact law (``hertz_mindlin.make_contact_law``); ``cohesion``
    "sjkr": with the area of the surfaces' intersection circle too."""
    return _contact_geometry_struct(scalar, cohesion)


@functools.cache
def _contact_geometry_struct(scalar, cohesion):
    vec3 = types(scalar).vec3
    if cohesion:
        @wp.struct
        class CohesiveContactGeometry:
            normal: vec3
            overlap: scalar
            v_contact: vec3
            v_damp: vec3
            twist: scalar
            r_eff: scalar
            m_eff: scalar
            area: scalar  # [m^2] of the circle where the two surfaces intersect (cohesion.py)

        return CohesiveContactGeometry

    @wp.struct
    class ContactGeometry:
        normal: vec3  # unit, from sphere i into its partner or the wall
        overlap: scalar  # delta > 0 [m]
        v_contact: vec3  # contact-point velocity of i relative to the partner or wall [m/s] (the spring's)
        v_damp: vec3  # the same, as the dashpots see it [m/s]
        twist: scalar  # the pair's rotation about the normal over this step [rad], (w_i + w_j)/2 . n dt
        r_eff: scalar  # R* [m] (R for a wall)
        m_eff: scalar  # m* [kg] (m for a wall)

    return ContactGeometry
