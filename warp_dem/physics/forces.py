"""The contact-force pass: the pair law over each particle's half list, then the plane law.

One thread per particle i: each pair (i, j > i) is computed once, its reaction added to j with
``wp.atomic_add`` (a plain add on the CPU, correct on a GPU), and i's sum added at the end.
"""


import functools

import warp as wp

from .. import diagnostics as dg
from ..model import Features
from .constants import contact_geometry_struct
from .hertz_mindlin import make_contact_law
from .rolling import make_rolling_law
from .walls import make_wall_contact, make_wall_load


@functools.cache
def make_particle_motion(vec3, predicted: bool = False):
    """Return ``particle_motion(i, velocities, angular_velocities, velocities_predicted,
    angular_velocities_predicted) -> (v, w, v_damp, w_damp)``: sphere i's velocities, and those its
    dashpots see (the predicted full-step ones with "verlet_predicted", else the same)."""

    @wp.func
    def particle_motion(i: int, velocities: wp.array(dtype=vec3), angular_velocities: wp.array(dtype=vec3),
                        velocities_predicted: wp.array(dtype=vec3), angular_velocities_predicted: wp.array(dtype=vec3)):
        v = velocities[i]
        w = angular_velocities[i]
        v_d = v
        w_d = w
        if wp.static(predicted):
            v_d = velocities_predicted[i]
            w_d = angular_velocities_predicted[i]
        return v, w, v_d, w_d

    return particle_motion


@functools.cache
def make_force_kernel(features: Features, predicted: bool = False):
    """``predicted``: the dashpots see the predicted full-step velocities ("verlet_predicted")."""
    scalar, vec3, pvec = features.scalar, features.vec3, features.pair_constants
    friction, walls, moving = features.friction, features.walls, features.moving_walls
    single = features.single_material
    contact_law = make_contact_law(scalar, friction, features.damping)
    geometry = contact_geometry_struct(scalar)
    wall_contact = make_wall_contact(scalar, friction, features.damping, features.rolling)
    rolling = bool(features.rolling)
    spring = features.rolling_history  # the rolling model keeps a spring per contact (epsd2)
    rolling_law = make_rolling_law(scalar, features.rolling or "cdt")
    add_wall_load = make_wall_load(scalar, moving, features.wall_loads)
    particle_motion = make_particle_motion(vec3, predicted)
    contact_point = moving or features.wall_loads

    @wp.kernel(module="unique")
    def contact_forces(
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_material: wp.array(dtype=wp.int32),  # (N,)
        pair_constants: wp.array(dtype=pvec),  # (M*M,) PairConstants of each pair of materials
        num_materials: int,
        plane_point: wp.array(dtype=vec3),  # (P,) m
        plane_normal: wp.array(dtype=vec3),  # (P,) unit
        wall_constants: wp.array(dtype=pvec),  # (M*W,) per material and wall (planes first)
        num_planes: int,
        num_walls: int,
        wall_velocity: wp.array(dtype=vec3),  # (W,) m/s of each wall's origin now (moving walls)
        wall_spin: wp.array(dtype=vec3),  # (W,) rad/s
        wall_origin: wp.array(dtype=vec3),  # (W,) m
        wall_surface_velocity: wp.array(dtype=vec3),  # (W,) m/s, a belt's
        wall_force: wp.array(dtype=wp.vec3d),  # (2W,) N on each wall: this pass [0, W), block sum [W, 2W)
        wall_torque: wp.array(dtype=wp.vec3d),  # (2W,) N m about the wall's origin
        wall_work: wp.array(dtype=wp.float64),  # (1,) J done on the spheres by moving walls
        v_ref: scalar,  # m/s, reference speed of the viscous damping form
        dt: scalar,  # s
        max_overlap: scalar,  # allowed overlap / smaller radius before the run is stopped
        positions: wp.array(dtype=vec3),  # (N,) m
        velocities: wp.array(dtype=vec3),  # (N,) m/s
        angular_velocities: wp.array(dtype=vec3),  # (N,) rad/s
        velocities_predicted: wp.array(dtype=vec3),  # (N,) m/s, seen by the dashpots ("verlet_predicted")
        angular_velocities_predicted: wp.array(dtype=vec3),  # (N,) rad/s
        neighbor_count: wp.array(dtype=wp.int32),  # (N,)
        neighbor_partner: wp.array(dtype=wp.int32),  # (N*K,)
        capacity: int,  # K
        contact_history: wp.array(dtype=vec3),  # (N*K,) m, updated in place
        wall_history: wp.array(dtype=vec3),  # (N*P,) m, updated in place
        contact_rolling: wp.array(dtype=vec3),  # (N*K,) N m, rolling springs (length 1 when unused)
        wall_rolling: wp.array(dtype=vec3),  # (N*P,) N m
        wall_touching: wp.array(dtype=wp.int32),  # (N,) bit p: touching plane p at the last pass (p < 32)
        forces: wp.array(dtype=vec3),  # (N,) N, accumulated
        torques: wp.array(dtype=vec3),  # (N,) N m, accumulated
        status: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        if i >= status[dg.ACTIVE]:  # an inactive slot (capacity not in use): no particle, no pairs
            return
        zero = scalar(0.0)
        xi_zero = vec3(zero, zero, zero)
        x = positions[i]
        v, w, v_d, w_d = particle_motion(i, velocities, angular_velocities, velocities_predicted,
                                         angular_velocities_predicted)
        ri = particle_radius[i]
        mi = particle_mass[i]
        row = particle_material[i] * num_materials
        c = pair_constants[0]  # the only row of a one-material scene
        f_i = vec3(zero, zero, zero)
        t_i = vec3(zero, zero, zero)
        base = i * capacity
        for k in range(wp.min(neighbor_count[i], capacity)):
            j = neighbor_partner[base + k]
            d = positions[j] - x
            rj = particle_radius[j]
            reach = ri + rj
            dist_sq = wp.length_sq(d)
            if dist_sq >= reach * reach or dist_sq <= zero:
                # not touching: the contact's history ends (written only if there is one, to save stores).
                # Coincident centres (no normal to push along) are rejected when the simulation is built;
                # later, a pair can only get there through a deep overlap or a tunnelling step, both stops
                if wp.static(friction):
                    if wp.length_sq(contact_history[base + k]) > zero:
                        contact_history[base + k] = xi_zero
                if wp.static(spring):
                    if wp.length_sq(contact_rolling[base + k]) > zero:
                        contact_rolling[base + k] = xi_zero
                continue
            dist = wp.sqrt(dist_sq)
            overlap = reach - dist
            n = d / dist
            if overlap > max_overlap * wp.min(ri, rj):
                wp.atomic_max(status, dg.OVERLAP_PARTICLE, i + 1)
                wp.atomic_min(status, dg.ERROR_STEP, status[dg.STEP])
            mj = particle_mass[j]
            if wp.static(not single):
                c = pair_constants[row + particle_material[j]]
            v_c = v - velocities[j]
            # lever arms to the contact point, mid-way through the overlap (as LAMMPS and YADE): the
            # contact velocity of two spheres turning rigidly together is then exactly zero, and the
            # contact torques conserve angular momentum exactly
            arm_i = ri - scalar(0.5) * overlap
            arm_j = rj - scalar(0.5) * overlap
            if wp.static(friction):
                v_c = v_c + wp.cross(arm_i * w + arm_j * angular_velocities[j], n)
            v_cd = v_c
            if wp.static(predicted):
                v_cd = v_d - velocities_predicted[j]
                if wp.static(friction):
                    v_cd = v_cd + wp.cross(arm_i * w_d + arm_j * angular_velocities_predicted[j], n)
            xi_old = xi_zero
            if wp.static(friction):
                xi_old = contact_history[base + k]
            g = geometry()
            g.normal = n
            g.overlap = overlap
            g.v_contact = v_c
            g.v_damp = v_cd
            g.r_eff = ri * rj / (ri + rj)
            g.m_eff = mi * mj / (mi + mj)
            f_n, f_t, xi = contact_law(g, c, xi_old, v_ref, dt)
            if wp.static(friction):
                contact_history[base + k] = xi
            f = f_t - f_n * n
            f_i = f_i + f
            wp.atomic_sub(forces, j, f)
            if wp.static(friction):
                tn = wp.cross(n, f_t)
                t_i = t_i + arm_i * tn
                wp.atomic_add(torques, j, arm_j * tn)
            if wp.static(rolling):
                m_old = xi_zero
                if wp.static(spring):
                    m_old = contact_rolling[base + k]
                m_r, m_hist = rolling_law(n, overlap, w - angular_velocities[j], m_old, ri * rj / (ri + rj), c.shear,
                                          f_n, c.rolling_friction, dt)
                if wp.static(spring):
                    contact_rolling[base + k] = m_hist
                t_i = t_i + m_r
                wp.atomic_sub(torques, j, m_r)
        if wp.static(walls):
            # a plane's history is read only where it may need clearing (the sphere touched it at the
            # last pass), not for every plane of every sphere on every step
            was = int(0)
            now = int(0)
            if wp.static(friction or spring):
                was = wall_touching[i]
            for p in range(num_planes):
                h = i * num_planes + p
                if ri <= wp.dot(x - plane_point[p], plane_normal[p]):  # not touching plane p
                    if wp.static(friction or spring):
                        if p >= 32 or ((was >> wp.min(p, 31)) & 1) != 0:
                            if wp.static(friction):
                                if wp.length_sq(wall_history[h]) > zero:
                                    wall_history[h] = xi_zero
                            if wp.static(spring):
                                if wp.length_sq(wall_rolling[h]) > zero:
                                    wall_rolling[h] = xi_zero
                    continue
                if p < 32:
                    now = now | (1 << p)
                cw = wall_constants[particle_material[i] * num_walls + p]
                xw_old = xi_zero
                if wp.static(friction):
                    xw_old = wall_history[h]
                # the wall's velocity at the contact point: v + omega x (c - origin), and a belt's along it
                c_p = xi_zero
                if wp.static(contact_point):  # the contact point on the plane
                    c_p = x - (wp.dot(x - plane_point[p], plane_normal[p])) * plane_normal[p]
                v_wall = xi_zero
                w_wall = xi_zero
                if wp.static(moving):
                    sv = wall_surface_velocity[p]
                    w_wall = wall_spin[p]
                    v_wall = (wall_velocity[p] + wp.cross(w_wall, c_p - wall_origin[p]) + sv
                              - wp.dot(sv, plane_normal[p]) * plane_normal[p])
                mw_old = xi_zero
                if wp.static(spring):
                    mw_old = wall_rolling[h]
                # (touching: the same expression as the test above, so the overlap is > 0)
                overlap = ri - wp.dot(x - plane_point[p], plane_normal[p])
                fw, tw, m_w, xi, m_hist = wall_contact(i, x, ri, mi, v, w, v_d, w_d, v_wall, w_wall, plane_point[p],
                                                       plane_normal[p], overlap, cw, xw_old, mw_old, v_ref, dt,
                                                       max_overlap, status)
                if wp.static(friction):
                    wall_history[h] = xi
                if wp.static(spring):
                    wall_rolling[h] = m_hist
                f_i = f_i + fw
                t_i = t_i + tw
                # the reaction on the plane: -fw at c, and the rolling couple; torque about its origin
                if wp.static(contact_point):
                    add_wall_load(wall_force, wall_torque, wall_work, p, num_walls, fw, c_p - wall_origin[p], m_w,
                                  v_wall, w_wall, dt)
        if wp.static(walls and (friction or spring)):
            if now != was:
                wall_touching[i] = now
        wp.atomic_add(forces, i, f_i)
        if wp.static(friction or rolling):
            wp.atomic_add(torques, i, t_i)

    return contact_forces
