"""The wall law: a sphere against a wall's tangent plane, through the same Hertz-Mindlin contact law.

``make_wall_contact`` is what the wall stage (physics/wall_contacts.py) calls for every contact record,
a plane's or a mesh triangle's: the producers give the unit normal from the wall into the sphere and the
overlap; the geometry (``make_wall_geometry``) then takes the contact normal from the sphere's centre
into the wall, n = -normal, R* = R, m* = m (physics-reference §1.1), v_c = (v - v_wall) + R w x n
(LIGGGHTS-PFM convention: v_tc = v_y + R w_x for n_wall = +z), and ``hertz_mindlin.make_contact_law``
the forces. ``make_wall_load`` adds the reaction to the wall's load.
"""


import functools

import warp as wp

from ..precision import types


@functools.cache
def make_wall_load(scalar=wp.float32, moving: bool = False, loads: bool = True):
    """Return ``add_wall_load(wall_force, wall_torque, wall_work, k, num_walls, f, arm, couple, v_wall,
    w_wall, dt)``: the reaction of a contact force ``f`` [N] on a sphere, at lever ``arm`` [m] from wall
    k's origin, with a rolling ``couple`` [N m], added to wall k's load of this pass ([k]; the next drift
    moves it into the block's sum at [num_walls + k]), in float64; and, for moving walls, the work (f . v_wall + couple . w_wall) dt
    [J] the wall does on the sphere (v_wall: the wall's velocity at the contact point, w_wall its spin).
    ``loads=False`` (a scene whose wall loads nobody asked for) compiles the load part out."""
    vec3 = types(scalar).vec3

    @wp.func
    def add_wall_load(wall_force: wp.array(dtype=wp.vec3d), wall_torque: wp.array(dtype=wp.vec3d),
                      wall_work: wp.array(dtype=wp.float64), k: int, num_walls: int, f: vec3, arm: vec3,
                      couple: vec3, v_wall: vec3, w_wall: vec3, dt: scalar):
        fd = wp.vec3d(wp.float64(f[0]), wp.float64(f[1]), wp.float64(f[2]))
        if wp.static(loads):
            td = (wp.cross(wp.vec3d(wp.float64(arm[0]), wp.float64(arm[1]), wp.float64(arm[2])), fd)
                  + wp.vec3d(wp.float64(couple[0]), wp.float64(couple[1]), wp.float64(couple[2])))
            wp.atomic_sub(wall_force, k, fd)
            wp.atomic_sub(wall_torque, k, td)
        if wp.static(moving):
            vw = wp.vec3d(wp.float64(v_wall[0]), wp.float64(v_wall[1]), wp.float64(v_wall[2]))
            ww = wp.vec3d(wp.float64(w_wall[0]), wp.float64(w_wall[1]), wp.float64(w_wall[2]))
            cd = wp.vec3d(wp.float64(couple[0]), wp.float64(couple[1]), wp.float64(couple[2]))
            wp.atomic_add(wall_work, 0, (wp.dot(fd, vw) + wp.dot(cd, ww)) * wp.float64(dt))

    return add_wall_load


@functools.cache
def make_wall_geometry(scalar=wp.float32, cohesion: str = ""):
    """Return ``wall_geometry(x, radius, mass, v, w, v_damp, w_damp, point, normal) -> ContactGeometry``:
    a sphere against the tangent plane through ``point`` with unit ``normal`` towards the sphere (an
    infinite plane, or a triangle at its closest point): n = -normal, delta = R - (x - point) . normal,
    v_c = v + R w x n with ``v`` the sphere's velocity relative to the wall's surface there; ``cohesion``:
    the struct has the ``area`` field, which ``wall_contact`` fills."""
    from .constants import contact_geometry_struct

    vec3 = types(scalar).vec3
    geometry = contact_geometry_struct(scalar, cohesion)

    @wp.func
    def wall_geometry(x: vec3, radius: scalar, mass: scalar, v: vec3, w: vec3, v_damp: vec3, w_damp: vec3,
                      point: vec3, normal: vec3):
        g = geometry()
        g.normal = -normal
        g.overlap = radius - wp.dot(x - point, normal)
        g.v_contact = v + radius * wp.cross(w, g.normal)
        g.v_damp = v_damp + radius * wp.cross(w_damp, g.normal)
        g.r_eff = radius
        g.m_eff = mass
        g.twist = scalar(0.0)  # set by the caller, who knows dt and the wall's spin
        return g

    return wall_geometry


@functools.cache
def make_wall_contact(scalar=wp.float32, friction: bool = True, damping: str = "restitution", rolling: str = "",
                      tangential: str = "incremental", cohesion: str = ""):
    """Return ``wall_contact(i, x, radius, mass, v, w, v_damp, w_damp, v_wall, w_wall, point, normal,
    overlap, c, xi, m_old, v_ref, dt, max_overlap, status) -> (f, torque, couple, xi_new, m_new)``: one
    sphere-wall contact, the same for planes and mesh triangles. The tangent plane through ``point`` with
    unit ``normal`` (towards the sphere) at ``overlap`` (> 0); the wall moves at ``v_wall`` there and
    spins at ``w_wall``; ``c``: the pair's PairConstants; ``xi``, ``m_old``: the contact's tangential and
    rolling springs. Returns the force and torque on the sphere, the rolling couple alone (for the wall's
    load) and the new springs; raises the wall and overlap flags of ``status``. ``cohesion``: the scene's
    cohesion model (the pull of SJKR on the plane's cut of the sphere, pi delta (2R - delta))."""
    from .. import diagnostics as dg
    from .constants import pair_constants_struct
    from .hertz_mindlin import make_contact_law
    from .rolling import make_rolling_law

    vec3 = types(scalar).vec3
    constants = pair_constants_struct(scalar, cohesion)
    contact_law = make_contact_law(scalar, friction, damping, tangential, cohesion)
    wall_geometry = make_wall_geometry(scalar, cohesion)
    cohesive, sjkr = bool(cohesion), cohesion == "sjkr"
    rolling_law = make_rolling_law(scalar, rolling or "cdt")
    rolls = bool(rolling)

    @wp.func
    def wall_contact(i: int, x: vec3, radius: scalar, mass: scalar, v: vec3, w: vec3, v_damp: vec3, w_damp: vec3,
                     v_wall: vec3, w_wall: vec3, point: vec3, normal: vec3, overlap: scalar, c: constants, xi: vec3,
                     m_old: vec3, v_ref: scalar, dt: scalar, max_overlap: scalar, status: wp.array(dtype=wp.int32)):
        zero = scalar(0.0)
        g = wall_geometry(x, radius, mass, v - v_wall, w, v_damp - v_wall, w_damp, point, normal)
        g.overlap = overlap
        g.twist = scalar(0.5) * wp.dot(w + w_wall, g.normal) * dt  # the mean spin of sphere and wall about n
        if wp.static(sjkr):
            g.area = scalar(wp.pi) * overlap * (scalar(2.0) * radius - overlap)
        f_n, f_t, xi_new = contact_law(g, c, xi, v_ref, dt)
        if overlap > radius:
            wp.atomic_max(status, dg.WALL_PARTICLE, i + 1)
            wp.atomic_min(status, dg.ERROR_STEP, status[dg.STEP])
        elif overlap > max_overlap * radius:
            wp.atomic_max(status, dg.OVERLAP_PARTICLE, i + 1)
            wp.atomic_min(status, dg.ERROR_STEP, status[dg.STEP])
        f = f_t - f_n * g.normal
        torque = vec3(zero, zero, zero)
        couple = vec3(zero, zero, zero)
        m_new = vec3(zero, zero, zero)
        if wp.static(friction):
            torque = radius * wp.cross(g.normal, f_t)
        if wp.static(rolls):
            f_roll = f_n
            if wp.static(cohesive):
                f_roll = wp.abs(f_n)
            couple, m_new = rolling_law(g.normal, overlap, w - w_wall, m_old, radius, c.shear, f_roll,
                                        c.rolling_friction, dt)
            torque = torque + couple
        return f, torque, couple, xi_new, m_new

    return wall_contact
