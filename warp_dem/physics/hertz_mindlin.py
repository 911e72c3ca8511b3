"""The Hertz-Mindlin pair law as a pure ``@wp.func``.

Conventions (physics-reference §1.1): ``normal`` is the unit vector from particle i to its partner j,
``overlap`` delta = R_i + R_j - |x_j - x_i| > 0, and ``v_contact`` the velocity of i's contact point
relative to j's, v_c = (v_i - v_j) + (a_i w_i + a_j w_j) x n, with lever arms a = R - delta/2 to the
mid-overlap contact point between spheres (physics/forces.py) and a = R for a sphere on a wall
(physics/wall_law.py, the LIGGGHTS-PFM Chung & Ooi convention). The law returns the normal force magnitude
F_n >= 0 (pushing i along -n), the tangential force on i, and the updated tangential spring.

Normal (Hertz 1882; Lee & Gardner eq. for F_par):  F_n = max(k_n delta^(3/2) + c_n ddelta/dt, 0),
    k_n = 4/3 E* sqrt(R*). Never attractive: the force is clipped at zero.
Damping, form "restitution" (Tsuji 1992 / LIGGGHTS): c_n = 2 sqrt(5/6) |beta| sqrt(S_n m*),
    S_n = 2 E* sqrt(R* delta); beta is corrected for the clipping (see restitution.py) so the
    restitution measured equals the one requested, independent of impact speed.
Damping, form "viscous" (the seed paper's constant coefficient): c_n = gamma m* with gamma [1/s]
    = zeta (k_n/m*)^(2/5) v_ref^(1/5), which delivers e only at the reference impact speed v_ref.
Tangential (Mindlin 1949, no-slip): k_t = 8 G* sqrt(R* delta); the spring xi integrates v_t dt over the
    contact's life, is first rotated into the current tangent plane keeping its length (Luding 2008),
    F_t = -k_t xi - c_t v_t with c_t = 2 sqrt(5/6)|beta| sqrt(k_t m*) (restitution form) or gamma m*.
Tangential form "total" (LIGGGHTS ``history``, LAMMPS ``mindlin``): F_t = -k_t(delta) xi with xi the
    whole displacement, so at fixed xi the force follows k_t up and down with the overlap, and a loop
    that shears at low overlap and unshears at high overlap returns more work than it took
    (physics-reference §3.5). Form "incremental" (Thornton et al. 2013; LIGGGHTS
    ``incremental_history`` with its unloading rescale): the force is integrated, F_t <- F_t - k_t v_t dt
    with the current k_t; while the overlap grows the stored force is kept, while it shrinks it is scaled
    by k_t(delta)/k_t(delta_old). Kept here in displacement units, xi = -F_t/k_t: on loading the stored
    xi is scaled by k_t(delta_old)/k_t(delta) = sqrt(delta_old/delta) (the force stays; 0 for a contact
    that was open at the last step, delta_old <= 0), on unloading it is kept (the force falls with k_t). The stored energy |F_t|^2/(2 k_t) then never rises without
    work: kept force, larger k_t; scaled force, k_t and energy fall together; a cap only lowers it. The
    previous overlap is delta - (v_c . n) dt, from the contact's normal rate at the half step
    (second-order; any estimate keeps the law energy-safe, as the factor is <= 1 either way).
Twist: the stored spring also turns about n by the pair's mean spin about n over the step,
    theta = (w_i + w_j)/2 . n dt (Luding 2008's objective frame), so a pair twisted rigidly about its
    normal keeps its spring fixed in the pair's frame; a wall's spin takes the partner's place.
Coulomb: stick while |F_t| <= mu_s F_n; otherwise slide with |F_t| = mu_k F_n along the trial force,
    and the spring is rescaled to carry the capped force alone, xi = -F_t/k_t (as LIGGGHTS ``history``).
    Folding the dashpot into the spring instead (LAMMPS ``mindlin``, xi = -(F_t + c_t v_t)/k_t) stores a
    spring opposite to the sliding force when c_t v_t > mu F_n; as the contact loads and k_t grows it
    then flips the friction force (Chung & Ooi test 6 lost ~12 % of its friction impulse that way).
"""


import functools

import warp as wp

from ..precision import types

from .cohesion_law import EIGHT_PI, HALF_PI, THREE_PI, make_bridge_pull, make_jkr_radius

#: the forms of the tangential spring (see the module docstring)
TANGENTIAL = ("incremental", "total")


@functools.cache
def _make_pair_law(scalar=wp.float32, friction: bool = True, damping: str = "restitution",
                   tangential: str = "incremental", cohesion: str = ""):
    """Return ``pair_law(normal, overlap, v_contact, v_damp, twist, xi, r_eff, m_eff, youngs, shear, damping,
    mu_s, mu_k, v_ref, dt, adhesion, pull) -> (f_n, f_t, xi_new)`` for ``scalar`` (wp.float32 or
    wp.float64), the body of ``make_contact_law`` (which every force pass calls; tests and validation call
    that one too).

    ``friction=False`` compiles the frictionless law (f_t = 0, no history); ``damping`` selects the form;
    ``tangential`` the spring's form, "incremental" or "total" (see the module docstring). ``v_damp`` is
    the contact velocity the dashpots see (e.g. a predicted full-step velocity), while the spring
    integrates ``v_contact`` (the half-step velocity, the exact mid-step displacement rate); ``twist``
    [rad] is the pair's rotation about n over this step. ``cohesion`` "sjkr" and "bridge": the normal
    force less ``pull`` [N] (SJKR's k A; a bridge's capillary force less its lubrication force), the Coulomb
    limit on the net force's size; a bridge's ``overlap`` may be negative (apart, down to -S_c: the pull
    alone, no tangential force, the spring cleared); "jkr": JKR's normal force of work of adhesion w =
    ``adhesion`` (cohesion.py; ``overlap`` may then be negative, down to delta_c), the Coulomb limit mu |F +
    2 F_c|; "": ``adhesion`` and ``pull`` are not read.
    """
    vec3 = types(scalar).vec3
    viscous = damping == "viscous"
    if damping not in ("restitution", "viscous"):
        raise ValueError(f"damping={damping!r}; allowed: 'restitution', 'viscous'")
    if tangential not in TANGENTIAL:
        raise ValueError(f"tangential={tangential!r}; allowed: {', '.join(map(repr, TANGENTIAL))}")
    incremental = tangential == "incremental"
    pulled, jkr, apart = cohesion in ("sjkr", "bridge"), cohesion == "jkr", cohesion == "bridge"
    jkr_radius = make_jkr_radius(scalar)

    @wp.func
    def pair_law_split(
        normal: vec3,  # unit, from i to j
        overlap: scalar,  # delta > 0 [m] (JKR: > delta_c)
        v_contact: vec3,  # contact-point velocity of i relative to j [m/s]
        v_damp: vec3,  # the same, as seen by the dashpots [m/s]
        twist: scalar,  # the pair's rotation about n over the step [rad]
        xi: vec3,  # tangential spring at the previous step [m]
        r_eff: scalar,  # R* [m]
        m_eff: scalar,  # m* [kg]
        youngs: scalar,  # E* [Pa]
        shear: scalar,  # G* [Pa]
        damping: scalar,  # dimensionless damping constant of the pair
        mu_s: scalar,
        mu_k: scalar,
        v_ref: scalar,  # reference impact speed of the viscous form [m/s]
        dt: scalar,  # [s]
        adhesion: scalar,  # JKR's w [J/m^2] (the JKR law only)
        pull: scalar,  # an attractive normal force [N] (SJKR, bridge)
    ):
        zero = scalar(0.0)
        v_n = wp.dot(v_damp, normal)  # d(delta)/dt, > 0 while approaching
        rate = wp.dot(v_contact, normal)  # d(delta)/dt over the step, from the drift's velocities
        a = zero
        f_elastic = zero
        if wp.static(jkr):
            a = jkr_radius(overlap, r_eff, youngs, adhesion)
            f_elastic = (scalar(4.0) / scalar(3.0) * youngs * a * a * a / r_eff
                         - wp.sqrt(scalar(EIGHT_PI) * adhesion * youngs * a * a * a))
        elif wp.static(apart):  # a bridge's spheres may be apart: no solid contact there
            a = wp.sqrt(r_eff * wp.max(overlap, zero))
            f_elastic = scalar(4.0) / scalar(3.0) * youngs * a * wp.max(overlap, zero)
        else:
            a = wp.sqrt(r_eff * overlap)  # contact radius
            f_elastic = scalar(4.0) / scalar(3.0) * youngs * a * overlap
        c_n = zero
        c_t = zero
        if wp.static(viscous):
            k_n = scalar(4.0) / scalar(3.0) * youngs * wp.sqrt(r_eff)
            c_n = damping * wp.pow(k_n / m_eff, scalar(0.4)) * wp.pow(v_ref, scalar(0.2)) * m_eff
            c_t = c_n
        else:
            c_n = damping * wp.sqrt(scalar(2.0) * youngs * a * m_eff)
        f_n = zero
        limit = zero
        if wp.static(jkr):  # in tension too, down to the rupture; friction rides on F + 2 F_c (Thornton & Yin)
            f_n = f_elastic + c_n * v_n
            limit = wp.abs(f_elastic + scalar(THREE_PI) * adhesion * r_eff)
        else:
            f_n = wp.max(f_elastic + c_n * v_n, zero)
            limit = f_n
            if wp.static(pulled):
                f_n = f_n - pull
                limit = wp.abs(f_n)

        f_t = vec3(zero, zero, zero)
        xi_new = vec3(zero, zero, zero)
        if wp.static(friction):
            v_t = v_contact - rate * normal
            v_t_damp = v_damp - v_n * normal
            # rotate the stored spring into the current tangent plane and by the twist, keeping its length:
            # xi + tan(theta) n x xi, rescaled, is xi turned by theta; tan(theta) = theta (1 + theta^2/3)
            # to theta^5 (an error of 2e-10 rad for a step of one degree)
            xi_len = wp.length(xi)
            turn = twist * (scalar(1.0) + twist * twist / scalar(3.0))
            xi_p = xi - wp.dot(xi, normal) * normal + turn * wp.cross(normal, xi)
            xi_p_len = wp.length(xi_p)
            scale = zero  # (the spring lay along the new normal: its projection is round-off, drop it)
            if xi_p_len > scalar(1.0e-6) * xi_len:
                scale = xi_len / xi_p_len
            if wp.static(incremental):
                # loading (delta_old = delta - rate dt < delta): the stored force is kept, xi scaled by
                # k_t(delta_old)/k_t(delta), sqrt(delta_old/delta) for Hertz; unloading: xi kept (the clamp
                # gives 1), branch-free
                if wp.static(jkr):
                    # a(delta_old) to first order, a - rate dt / (d delta / da), d delta / da = 2 a / R* -
                    # sqrt(pi w / (2 E* a)) (> 0 on the stable branch); any estimate keeps the factor <= 1
                    slope = scalar(2.0) * a / r_eff - wp.sqrt(scalar(HALF_PI) * adhesion / (youngs * a))
                    a_old = a - rate * dt / wp.max(slope, scalar(1.0e-30))
                    scale = scale * wp.clamp(a_old / a, zero, scalar(1.0))
                else:
                    scale = scale * wp.sqrt(wp.clamp(scalar(1.0) - rate * dt / overlap, zero, scalar(1.0)))
            xi_p = xi_p * scale
            xi_new = xi_p + v_t * dt
            k_t = scalar(8.0) * shear * a
            if wp.static(not viscous):
                c_t = damping * wp.sqrt(k_t * m_eff)
            f_t = -k_t * xi_new - c_t * v_t_damp
            if wp.static(apart):
                if overlap <= zero:  # a bridge between spheres apart carries no tangential force
                    f_t = vec3(zero, zero, zero)
                    xi_new = vec3(zero, zero, zero)
            f_t_len = wp.length(f_t)
            if f_t_len > mu_s * limit:
                if f_t_len > zero:
                    f_t = f_t * (mu_k * limit / f_t_len)
                xi_new = -f_t / k_t
        return f_n, f_t, xi_new

    return pair_law_split


@functools.cache
def make_contact_law(scalar=wp.float32, friction: bool = True, damping: str = "restitution",
                     tangential: str = "incremental", cohesion: str = ""):
    """Return ``contact_law(g: ContactGeometry, c: PairConstants, xi, v_ref, dt) -> (f_n, f_t, xi_new)``:
    the Hertz-Mindlin law (module docstring) applied to a contact's geometry and its pair's constants, the
    one law that sphere pairs, planes and mesh triangles share. ``friction``, ``damping`` and
    ``tangential`` as the model's features; ``cohesion`` the scene's cohesion model ("" or "sjkr": the
    geometry's ``area`` and the constants' ``adhesion`` then give the pull); an unknown form raises
    ValueError."""
    from .constants import contact_geometry_struct, pair_constants_struct

    if cohesion not in ("", "sjkr", "jkr", "bridge"):
        raise ValueError(f"cohesion={cohesion!r}; allowed: '', 'sjkr', 'jkr', 'bridge'")
    vec3 = types(scalar).vec3
    geometry, constants = contact_geometry_struct(scalar, cohesion), pair_constants_struct(scalar, cohesion)
    law = _make_pair_law(scalar, friction, damping, tangential, cohesion)

    if cohesion == "sjkr":
        @wp.func
        def sjkr_law(g: geometry, c: constants, xi: vec3, v_ref: scalar, dt: scalar):
            return law(g.normal, g.overlap, g.v_contact, g.v_damp, g.twist, xi, g.r_eff, g.m_eff, c.youngs, c.shear,
                       c.damping, c.static_friction, c.friction, v_ref, dt, scalar(0.0), c.adhesion * g.area)

        return sjkr_law

    if cohesion == "bridge":
        bridge_pull = make_bridge_pull(scalar)

        @wp.func
        def bridge_law(g: geometry, c: constants, xi: vec3, v_ref: scalar, dt: scalar):
            pull = bridge_pull(g.overlap, g.r_eff, wp.dot(g.v_damp, g.normal), c.adhesion, c.bridge_volume,
                               c.bridge_contact_angle, c.bridge_viscosity)
            return law(g.normal, g.overlap, g.v_contact, g.v_damp, g.twist, xi, g.r_eff, g.m_eff, c.youngs, c.shear,
                       c.damping, c.static_friction, c.friction, v_ref, dt, scalar(0.0), pull)

        return bridge_law

    if cohesion == "jkr":
        @wp.func
        def jkr_law(g: geometry, c: constants, xi: vec3, v_ref: scalar, dt: scalar):
            return law(g.normal, g.overlap, g.v_contact, g.v_damp, g.twist, xi, g.r_eff, g.m_eff, c.youngs, c.shear,
                       c.damping, c.static_friction, c.friction, v_ref, dt, c.adhesion, scalar(0.0))

        return jkr_law

    @wp.func
    def contact_law(g: geometry, c: constants, xi: vec3, v_ref: scalar, dt: scalar):
        return law(g.normal, g.overlap, g.v_contact, g.v_damp, g.twist, xi, g.r_eff, g.m_eff, c.youngs, c.shear,
                   c.damping, c.static_friction, c.friction, v_ref, dt, scalar(0.0), scalar(0.0))

    return contact_law
