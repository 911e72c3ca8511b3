"""Sphere-triangle contacts: candidates from the mesh BVH, closest points, one contact per smooth
surface, and the same Hertz-Mindlin law as against a plane.

Broad phase (at each neighbour-list build): every triangle whose bounding box meets the sphere's box
grown by the skin, queried with ``wp.mesh_query_aabb`` in the mesh's own frame (a moving rigid mesh is
never refitted), kept if the triangle itself is within reach, into ``K_T`` fixed slots per sphere.

Narrow phase (every step): the closest point c of each candidate triangle (Ericson, *Real-Time
Collision Detection*, §5.1.5: face, edge or vertex), the overlap R - |x - c| and the normal
(c - x)/|x - c|: the wall is taken as locally flat at c, the tangent plane there, as LIGGGHTS's mesh
walls do. One contact per smooth surface (the rule of ``walls.smooth_groups`` plus the shared-feature
rule): of the touching candidates, a triangle is dropped when a deeper one (ties: the lower index)
belongs to the same smooth group, or has the same normal to 1e-6 (the same edge or vertex seen from
two triangles of different groups, at a convex edge). A sphere on two coplanar triangles, or on their
shared edge, therefore has one contact, and one on a box's inside corner has one per face.

The tangential (and rolling) history lives in ``K_H`` slots per sphere keyed by the smooth group: a
sphere that rolls from one triangle onto a coplanar neighbour keeps its spring (the key is the same).
"""

import functools

import warp as wp

from .. import diagnostics as dg


@functools.cache
def make_closest_point(scalar):
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3

    @wp.func
    def closest_point_triangle(p: vec3, a: vec3, b: vec3, c: vec3):
        """The point of triangle abc nearest to p (Ericson §5.1.5, Voronoi regions of the features)."""
        zero = scalar(0.0)
        ab = b - a
        ac = c - a
        ap = p - a
        d1 = wp.dot(ab, ap)
        d2 = wp.dot(ac, ap)
        out = a
        done = bool(False)
        if d1 <= zero and d2 <= zero:
            done = True  # vertex a
        bp = p - b
        d3 = wp.dot(ab, bp)
        d4 = wp.dot(ac, bp)
        if not done and d3 >= zero and d4 <= d3:
            out = b
            done = True
        vc = d1 * d4 - d3 * d2
        if not done and vc <= zero and d1 >= zero and d3 <= zero:
            out = a + (d1 / (d1 - d3)) * ab  # edge ab
            done = True
        cp = p - c
        d5 = wp.dot(ab, cp)
        d6 = wp.dot(ac, cp)
        if not done and d6 >= zero and d5 <= d6:
            out = c
            done = True
        vb = d5 * d2 - d1 * d6
        if not done and vb <= zero and d2 >= zero and d6 <= zero:
            out = a + (d2 / (d2 - d6)) * ac  # edge ac
            done = True
        va = d3 * d6 - d5 * d4
        if not done and va <= zero and (d4 - d3) >= zero and (d5 - d6) >= zero:
            out = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)  # edge bc
            done = True
        if not done:
            denom = scalar(1.0) / (va + vb + vc)
            out = a + ab * (vb * denom) + ac * (vc * denom)  # inside the face
        return out

    return closest_point_triangle


@functools.cache
def make_candidates_kernel(scalar, moving: bool = False):
    """``moving``: a mesh moves, so each sphere's centre in each mesh's frame is kept for the rebuild
    trigger."""
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3
    quat = wp.quatd if scalar == wp.float64 else wp.quat
    closest = make_closest_point(scalar)

    @wp.kernel(module="unique")
    def mesh_candidates(
        # Model:
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        mesh_id: wp.array(dtype=wp.uint64),  # (M,) BVH of each mesh wall (float32, its own frame)
        mesh_first_triangle: wp.array(dtype=wp.int32),  # (M+1,) global index of each mesh's first triangle
        mesh_vertices: wp.array(dtype=vec3),  # (V,) m, every mesh's vertices in its own frame
        mesh_triangles: wp.array(dtype=wp.vec3i),  # (T,) global vertex indices
        skin: scalar,  # m
        # State in:
        positions: wp.array(dtype=vec3),  # (N,) m
        wall_rotation: wp.array(dtype=quat),  # (W,) pose of each wall now: body -> world rotation
        wall_translation: wp.array(dtype=vec3),  # (W,) m
        num_planes: int,  # walls [0, P) are planes, [P, P + M) meshes
        capacity: int,  # K_T candidate slots per sphere
        # Out:
        candidate_count: wp.array(dtype=wp.int32),  # (N,)
        candidate_triangle: wp.array(dtype=wp.int32),  # (N*K_T,) global triangle index
        position_in_mesh: wp.array(dtype=vec3),  # (N*M,) m, the centre in each mesh's frame at this build
        status: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        if i >= status[dg.ACTIVE]:
            return
        r = particle_radius[i] + skin
        n = int(0)
        for m in range(mesh_id.shape[0]):
            w = num_planes + m
            q = wall_rotation[w]
            p = wp.quat_rotate_inv(q, positions[i] - wall_translation[w])  # into the mesh's frame
            if wp.static(moving):
                position_in_mesh[i * mesh_id.shape[0] + m] = p
            pad = r * scalar(1.0001) + scalar(1e-7)  # the BVH is float32: a margin for its rounding
            lo = wp.vec3(float(p[0] - pad), float(p[1] - pad), float(p[2] - pad))
            hi = wp.vec3(float(p[0] + pad), float(p[1] + pad), float(p[2] + pad))
            query = wp.mesh_query_aabb(mesh_id[m], lo, hi)
            face = int(0)
            first = mesh_first_triangle[m]
            while wp.mesh_query_next(query, face):
                t = first + face
                tri = mesh_triangles[t]
                c = closest(p, mesh_vertices[tri[0]], mesh_vertices[tri[1]], mesh_vertices[tri[2]])
                if wp.length_sq(c - p) < r * r:
                    if n < capacity:
                        candidate_triangle[i * capacity + n] = t
                    n += 1
        candidate_count[i] = n
        if n > capacity:
            wp.atomic_max(status, dg.WALL_OVERFLOW_COUNT, n)
            wp.atomic_max(status, dg.WALL_OVERFLOW_PARTICLE, i + 1)

    return mesh_candidates


@functools.cache
def make_mesh_force_kernel(features, predicted: bool = False):
    """The sphere-mesh contact pass: for each sphere, its contacts (one per smooth surface, see the module
    docstring), each through the plane law at its closest point, with the wall's velocity there."""
    from .walls import make_wall_contact, make_wall_load

    scalar, vec3, pvec = features.scalar, features.vec3, features.pair_constants
    quat = features.quat
    friction, spring, rolling = features.friction, features.rolling_history, bool(features.rolling)
    moving = features.moving_walls
    closest = make_closest_point(scalar)
    wall_contact = make_wall_contact(scalar, friction, features.damping, features.rolling)
    add_wall_load = make_wall_load(scalar, moving, features.wall_loads)
    from .forces import make_particle_motion

    particle_motion = make_particle_motion(vec3, predicted)

    @wp.kernel(module="unique")
    def mesh_forces(
        # Model:
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_material: wp.array(dtype=wp.int32),  # (N,)
        mesh_vertices: wp.array(dtype=vec3),  # (V,) m, own frames
        mesh_triangles: wp.array(dtype=wp.vec3i),  # (T,)
        triangle_group: wp.array(dtype=wp.int32),  # (T,) global smooth-surface id
        triangle_wall: wp.array(dtype=wp.int32),  # (T,) wall index (P + mesh)
        wall_constants: wp.array(dtype=pvec),  # (M_materials * W,) PairConstants of each material and wall
        num_walls: int,  # W
        v_ref: scalar,  # m/s
        dt: scalar,  # s
        max_overlap: scalar,
        history_capacity: int,  # K_H
        candidate_capacity: int,  # K_T
        # Walls now (walls.WallState):
        wall_rotation: wp.array(dtype=quat),  # (W,)
        wall_translation: wp.array(dtype=vec3),  # (W,) m
        wall_velocity: wp.array(dtype=vec3),  # (W,) m/s of the wall's origin
        wall_angular_velocity: wp.array(dtype=vec3),  # (W,) rad/s
        wall_origin: wp.array(dtype=vec3),  # (W,) m, the rotation's origin now
        wall_surface_velocity: wp.array(dtype=vec3),  # (W,) m/s, a belt's tangential surface speed
        wall_enabled: wp.array(dtype=wp.int32),  # (W,)
        # State in:
        positions: wp.array(dtype=vec3),
        velocities: wp.array(dtype=vec3),
        angular_velocities: wp.array(dtype=vec3),
        velocities_predicted: wp.array(dtype=vec3),
        angular_velocities_predicted: wp.array(dtype=vec3),
        candidate_count: wp.array(dtype=wp.int32),  # (N,)
        candidate_triangle: wp.array(dtype=wp.int32),  # (N*K_T,)
        # History in/out (K_H slots per sphere, keyed by 1 + smooth group; 0: empty):
        mesh_key: wp.array(dtype=wp.int32),  # (N*K_H,)
        mesh_history: wp.array(dtype=vec3),  # (N*K_H,) m, tangential springs
        mesh_rolling: wp.array(dtype=vec3),  # (N*K_H,) N m
        # Out:
        forces: wp.array(dtype=vec3),  # (N,) N, accumulated
        torques: wp.array(dtype=vec3),  # (N,) N m
        wall_force: wp.array(dtype=wp.vec3d),  # (2W,) N on each wall: this pass [0, W), the block's sum [W, 2W)
        wall_torque: wp.array(dtype=wp.vec3d),  # (2W,) N m about the wall's origin
        wall_work: wp.array(dtype=wp.float64),  # (1,) J done on the spheres by moving walls
        status: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        if i >= status[dg.ACTIVE]:
            return
        zero = scalar(0.0)
        vzero = vec3(zero, zero, zero)
        x = positions[i]
        v, w, v_d, w_d = particle_motion(i, velocities, angular_velocities, velocities_predicted,
                                         angular_velocities_predicted)
        ri = particle_radius[i]
        mi = particle_mass[i]
        nc = wp.min(candidate_count[i], candidate_capacity)
        base = i * candidate_capacity
        hbase = i * history_capacity
        used = int(0)  # bit s: history slot s holds a contact of this step
        f_i = vzero
        t_i = vzero
        contacts = int(0)
        for k in range(nc):
            t = candidate_triangle[base + k]
            wall = triangle_wall[t]
            if wall_enabled[wall] == 0:
                continue
            q = wall_rotation[wall]
            tr = wall_translation[wall]
            tri = mesh_triangles[t]
            c = wp.quat_rotate(q, closest(wp.quat_rotate_inv(q, x - tr), mesh_vertices[tri[0]],
                                          mesh_vertices[tri[1]], mesh_vertices[tri[2]])) + tr
            d = x - c
            dist = wp.length(d)
            overlap = ri - dist
            if overlap <= zero or dist <= zero:
                continue
            nrm = d / dist  # from the wall into the sphere
            group = triangle_group[t]
            # one contact per smooth surface: drop this one if a deeper candidate (ties: lower index) is
            # of the same smooth group or has the same normal (a shared edge or vertex)
            dropped = bool(False)
            for k2 in range(nc):
                if k2 != k and not dropped:
                    t2 = candidate_triangle[base + k2]
                    wall2 = triangle_wall[t2]
                    if wall_enabled[wall2] != 0:
                        q2 = wall_rotation[wall2]
                        tr2 = wall_translation[wall2]
                        tri2 = mesh_triangles[t2]
                        c2 = wp.quat_rotate(q2, closest(wp.quat_rotate_inv(q2, x - tr2), mesh_vertices[tri2[0]],
                                                        mesh_vertices[tri2[1]], mesh_vertices[tri2[2]])) + tr2
                        dist2 = wp.length(x - c2)
                        if dist2 < ri and (dist2 < dist or (dist2 == dist and k2 < k)):
                            if triangle_group[t2] == group:
                                dropped = True
                            elif dist2 > zero:
                                if wp.dot((x - c2) / dist2, nrm) > scalar(1.0 - 1e-6):
                                    dropped = True
            if dropped:
                continue
            contacts += 1
            # the history slot of this smooth surface, or a free one
            key = group + 1
            slot = int(-1)
            for s in range(history_capacity):
                if slot < 0 and mesh_key[hbase + s] == key:
                    slot = s
            if slot < 0:
                for s in range(history_capacity):
                    if slot < 0 and ((used >> s) & 1) == 0 and mesh_key[hbase + s] <= 0:
                        slot = s
            if slot < 0:  # full: take a slot no contact of this step holds (its surface has been left)
                for s in range(history_capacity):
                    if slot < 0 and ((used >> s) & 1) == 0:
                        slot = s
                        mesh_key[hbase + slot] = 0
            if slot < 0:
                wp.atomic_max(status, dg.WALL_OVERFLOW_COUNT, history_capacity + 1)
                wp.atomic_max(status, dg.WALL_OVERFLOW_PARTICLE, i + 1)
                continue
            h = hbase + slot
            if mesh_key[h] != key:  # a surface new to this sphere: its springs start at zero
                mesh_key[h] = key
                if wp.static(friction):
                    mesh_history[h] = vzero
                if wp.static(spring):
                    mesh_rolling[h] = vzero
            used = used | (1 << slot)
            # the wall's velocity at the contact point: v_wall + omega x (c - origin), plus a belt's
            v_wall = wall_surface_velocity[wall]
            w_wall = vzero
            if wp.static(moving):
                w_wall = wall_angular_velocity[wall]
                v_wall = v_wall + wall_velocity[wall] + wp.cross(w_wall, c - wall_origin[wall])
            v_wall = v_wall - wp.dot(wall_surface_velocity[wall], nrm) * nrm  # a belt moves along its surface
            cw = wall_constants[particle_material[i] * num_walls + wall]
            xi_old = vzero
            if wp.static(friction):
                xi_old = mesh_history[h]
            m_old = vzero
            if wp.static(spring):
                m_old = mesh_rolling[h]
            # the overlap R - |d| > 0 as tested (R - d . d/|d| may round below it)
            f, tq, m_r, xi, m_hist = wall_contact(i, x, ri, mi, v, w, v_d, w_d, v_wall, w_wall, c, nrm, overlap, cw,
                                                  xi_old, m_old, v_ref, dt, max_overlap, status)
            if wp.static(friction):
                mesh_history[h] = xi
            if wp.static(spring):
                mesh_rolling[h] = m_hist
            f_i = f_i + f
            t_i = t_i + tq
            # the reaction on the wall (-f at c, and the rolling couple), its torque about the wall's origin
            add_wall_load(wall_force, wall_torque, wall_work, wall, num_walls, f, c - wall_origin[wall], m_r, v_wall,
                          w_wall, dt)
        # surfaces left this step: their springs end
        for s in range(history_capacity):
            if ((used >> s) & 1) == 0 and mesh_key[hbase + s] != 0:
                mesh_key[hbase + s] = 0
                if wp.static(friction):
                    mesh_history[hbase + s] = vzero
                if wp.static(spring):
                    mesh_rolling[hbase + s] = vzero
        wp.atomic_add(forces, i, f_i)
        if wp.static(friction or rolling):
            wp.atomic_add(torques, i, t_i)

    return mesh_forces
