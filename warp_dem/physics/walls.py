"""Sphere-plane contact: the plane's geometry, then the same Hertz-Mindlin pair law.

A plane is an infinite rigid wall at rest through ``point`` with unit ``normal`` into the domain.
For the sphere the contact normal points from its centre into the wall, n = -normal; R* = R, m* = m
(physics-reference §1.1); v_c = v + R w x n (LIGGGHTS-PFM convention: v_tc = v_y + R w_x for n_wall = +z).
"""


import functools

import warp as wp

from .hertz_mindlin import make_pair_law


@functools.cache
def make_plane_law(scalar=wp.float32, friction: bool = True, damping: str = "restitution",
                   damper_velocity: bool = False):
    """Return ``plane_law(x, radius, mass, v, w, plane_point, plane_normal, xi, youngs, shear,
    damping, mu_s, mu_k, v_ref, dt) -> (overlap, n, f_n, f_t, xi_new)``.

    ``overlap <= 0`` means no contact (then the forces are zero and ``xi_new`` is zero: history dropped).
    ``damper_velocity=True``: two more arguments after ``w``, ``v_damp`` and ``w_damp``, the velocities
    the dashpots see (see ``make_pair_law``).
    """
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3
    pair_law = make_pair_law(scalar, friction, damping, damper_velocity=True)

    @wp.func
    def plane_law_split(
        x: vec3,  # sphere centre [m]
        radius: scalar,  # [m]
        mass: scalar,  # [kg]
        v: vec3,  # [m/s]
        w: vec3,  # [rad/s]
        v_damp: vec3,  # velocities seen by the dashpots
        w_damp: vec3,
        plane_point: vec3,
        plane_normal: vec3,  # unit, into the domain
        xi: vec3,  # tangential spring [m]
        youngs: scalar,
        shear: scalar,
        damping: scalar,
        mu_s: scalar,
        mu_k: scalar,
        v_ref: scalar,
        dt: scalar,
    ):
        zero = scalar(0.0)
        overlap = radius - wp.dot(x - plane_point, plane_normal)
        n = -plane_normal
        f_n = zero
        f_t = vec3(zero, zero, zero)
        xi_new = vec3(zero, zero, zero)
        if overlap > zero:
            v_c = v + radius * wp.cross(w, n)
            v_d = v_damp + radius * wp.cross(w_damp, n)
            f_n, f_t, xi_new = pair_law(n, overlap, v_c, v_d, xi, radius, mass, youngs, shear, damping,
                                        mu_s, mu_k, v_ref, dt)
        return overlap, n, f_n, f_t, xi_new

    if damper_velocity:
        return plane_law_split

    @wp.func
    def plane_law(
        x: vec3,
        radius: scalar,
        mass: scalar,
        v: vec3,
        w: vec3,
        plane_point: vec3,
        plane_normal: vec3,
        xi: vec3,
        youngs: scalar,
        shear: scalar,
        damping: scalar,
        mu_s: scalar,
        mu_k: scalar,
        v_ref: scalar,
        dt: scalar,
    ):
        return plane_law_split(x, radius, mass, v, w, v, w, plane_point, plane_normal, xi, youngs, shear, damping,
                               mu_s, mu_k, v_ref, dt)

    return plane_law
