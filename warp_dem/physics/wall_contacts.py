"""The wall stage: producers that turn walls into sparse contact records, and one consumer over them.

Each step, after the pair forces, one kernel (``wall_pass``, a thread per sphere) runs:

1. the producers (``plane_records``, ``mesh_records``): every wall feature the sphere touches
   becomes a record in its ``K_W`` slots: (wall, key, normal, overlap). The normal is unit, from the
   wall into the sphere, at the closest point c = x - (R - overlap) normal; the wall is taken as
   locally flat there (its tangent plane), as LIGGGHTS's mesh walls do. The key names the smooth
   surface the contact is on (a plane: its wall index; a mesh: num_planes + its smooth group), so
   that the history can follow a sphere across coplanar triangles. Producers:
   - planes: each plane the sphere reaches (a switched-off plane is moved out of reach by the pose
     kernel);
   - meshes (compiled in only when the scene has them): the closest point of each candidate triangle
     from the last list build, one contact per smooth surface (``meshes.py`` states the rule).
   More touching surfaces than ``K_W`` is an overflow, reported, never dropped in silence.
2. the consumer (``wall_forces``): each record's history slot (``K_W`` per sphere, keyed by 1 + key,
   0 empty), the wall's velocity at c, the one ``walls.wall_contact`` law, the reaction into the wall
   loads; slots whose surface has no record this step end (their springs are cleared).

A new kind of wall is one more producer here; the consumer and the law stay as they are. The two
stages share a launch (the records pass from one to the other through the record arrays, which stay
readable for tests and diagnostics), and the slot loops run over the constant K_W (so they unroll),
with a per-sphere word of the slots in use (a sphere off the walls reads one word, not K_W keys):
in the 10,000-sphere pour the stage took 221 us a step as two kernels, 213 us as one, 165 us so.
"""

import functools

import warp as wp

from ..precision import types

from .. import diagnostics as dg
from .forces import make_particle_motion
from .meshes import make_closest_point
from ..cohesion import HELD
from .cohesion_law import make_release
from .wall_law import make_wall_contact, make_wall_load
from ..span import bind, make_guard, make_span


@functools.cache
def make_wall_producers(scalar, held: bool = False):
    """Return ``(plane_records, mesh_records)``, each ``(i, x, ri, hold, n, ...) -> n``: sphere i's records
    from the planes, or from its candidate triangles, appended after the first ``n``; the count may
    pass ``record_capacity`` (the caller reports the overflow; records beyond it are not written).
    ``held``: surfaces up to ``hold`` [m] away give records too (overlap > -hold: contacts that hold apart,
    JKR or a liquid bridge, which the consumer keeps only while they hold); otherwise ``hold`` is not read."""
    vec3 = types(scalar).vec3
    quat = types(scalar).quat
    closest = make_closest_point(scalar)

    @wp.func
    def plane_records(x: vec3, ri: scalar, hold: scalar, n_in: int, base: int, record_capacity: int, num_planes: int,
                      plane_point: wp.array(dtype=vec3), plane_normal: wp.array(dtype=vec3),
                      record_wall: wp.array(dtype=wp.int32), record_key: wp.array(dtype=wp.int32),
                      record_normal: wp.array(dtype=vec3), record_overlap: wp.array(dtype=scalar)):
        n = n_in
        reach = ri
        if wp.static(held):
            reach = ri + hold
        for p in range(num_planes):
            gap = wp.dot(x - plane_point[p], plane_normal[p])
            if gap < reach:
                if n < record_capacity:
                    record_wall[base + n] = p
                    record_key[base + n] = p
                    record_normal[base + n] = plane_normal[p]
                    record_overlap[base + n] = ri - gap
                n += 1
        return n

    @wp.func
    def mesh_point(t: int, x: vec3, mesh_vertices: wp.array(dtype=vec3), mesh_triangles: wp.array(dtype=wp.vec3i),
                   triangle_wall: wp.array(dtype=wp.int32), wall_rotation: wp.array(dtype=quat),
                   wall_translation: wp.array(dtype=vec3)):
        """The point of triangle t nearest to x, in world coordinates (the triangle at its pose now)."""
        wall = triangle_wall[t]
        q = wall_rotation[wall]
        tr = wall_translation[wall]
        tri = mesh_triangles[t]
        return wp.quat_rotate(q, closest(wp.quat_rotate_inv(q, x - tr), mesh_vertices[tri[0]],
                                         mesh_vertices[tri[1]], mesh_vertices[tri[2]])) + tr

    @wp.func
    def mesh_records(i: int, x: vec3, ri: scalar, hold: scalar, n_in: int, base: int, record_capacity: int,
                     num_planes: int,
                     mesh_vertices: wp.array(dtype=vec3), mesh_triangles: wp.array(dtype=wp.vec3i),
                     triangle_group: wp.array(dtype=wp.int32), triangle_wall: wp.array(dtype=wp.int32),
                     triangle_slots: int, wall_rotation: wp.array(dtype=quat),
                     wall_translation: wp.array(dtype=vec3), wall_enabled: wp.array(dtype=wp.int32),
                     candidate_count: wp.array(dtype=wp.int32), candidate_triangle: wp.array(dtype=wp.int32),
                     record_wall: wp.array(dtype=wp.int32), record_key: wp.array(dtype=wp.int32),
                     record_normal: wp.array(dtype=vec3), record_overlap: wp.array(dtype=scalar)):
        zero = scalar(0.0)
        n = n_in
        reach = ri
        if wp.static(held):
            reach = ri + hold
        nc = wp.min(candidate_count[i], triangle_slots)
        cbase = i * triangle_slots
        for k in range(nc):
            t = candidate_triangle[cbase + k]
            if wall_enabled[triangle_wall[t]] == 0:
                continue
            d = x - mesh_point(t, x, mesh_vertices, mesh_triangles, triangle_wall, wall_rotation, wall_translation)
            dist = wp.length(d)
            if dist >= reach or dist <= zero:
                continue
            nrm = d / dist  # from the wall into the sphere
            group = triangle_group[t]
            # one contact per smooth surface: drop this one if a deeper candidate (ties: the lower
            # index) is of the same smooth group or has the same normal (a shared edge or vertex)
            dropped = bool(False)
            for k2 in range(nc):
                if k2 != k and not dropped:
                    t2 = candidate_triangle[cbase + k2]
                    if wall_enabled[triangle_wall[t2]] != 0:
                        d2 = x - mesh_point(t2, x, mesh_vertices, mesh_triangles, triangle_wall, wall_rotation,
                                            wall_translation)
                        dist2 = wp.length(d2)
                        if dist2 < reach and (dist2 < dist or (dist2 == dist and k2 < k)):
                            if triangle_group[t2] == group:
                                dropped = True
                            elif dist2 > zero:
                                if wp.dot(d2 / dist2, nrm) > scalar(1.0 - 1e-6):
                                    dropped = True
            if dropped:
                continue
            if n < record_capacity:
                record_wall[base + n] = triangle_wall[t]
                record_key[base + n] = num_planes + group
                record_normal[base + n] = nrm
                record_overlap[base + n] = ri - dist  # R - |d| > 0 as tested (> -hold where contacts hold)
            n += 1
        return n

    return plane_records, mesh_records


@functools.cache
def make_wall_consumer(features, predicted: bool = False):
    """Return ``wall_forces(i, nrec, ...) -> (f, t)``: the law over sphere i's first ``nrec`` records,
    with the history keyed by surface (slots of surfaces left this step are cleared; ``wall_slot_mask[i]``
    has bit s set while slot s holds a key, so a sphere off the walls reads one word), the loads added
    to the walls; the force [N] and torque [N m] on the sphere."""
    scalar, vec3, pvec = features.scalar, features.vec3, features.pair_constants
    friction, spring = features.friction, features.rolling_history
    moving = features.moving_walls
    contact_point = moving or features.wall_loads  # the contact point is needed for these only
    wall_contact = make_wall_contact(scalar, friction, features.damping, features.rolling, features.tangential,
                                     features.cohesion)
    add_wall_load = make_wall_load(scalar, moving, features.wall_loads)
    holds = features.cohesion in HELD
    # where a held contact lets go (JKR, bridges; no function for the others, whose kernels never ask)
    release = make_release(scalar, features.cohesion) if features.cohesion in HELD else None
    history = friction or spring or holds  # (held: the key of a surface in contact is the contact's bond)
    K = dg.WALL_CONTACTS  # a constant, so that the loops over the slots unroll

    @wp.func
    def wall_forces(i: int, nrec: int, base: int, x: vec3, ri: scalar, mi: scalar, v: vec3,
                    w: vec3, v_d: vec3, w_d: vec3, row: int, wall_constants: wp.array(dtype=pvec), num_walls: int,
                    damping_reference_speed: scalar, dt: scalar, max_overlap: scalar, wall_velocity: wp.array(dtype=vec3),
                    wall_angular_velocity: wp.array(dtype=vec3), wall_origin: wp.array(dtype=vec3),
                    wall_surface_velocity: wp.array(dtype=vec3), record_wall: wp.array(dtype=wp.int32),
                    record_key: wp.array(dtype=wp.int32), record_normal: wp.array(dtype=vec3),
                    record_overlap: wp.array(dtype=scalar), wall_slot_mask: wp.array(dtype=wp.int32),
                    wall_key: wp.array(dtype=wp.int32), wall_history: wp.array(dtype=vec3),
                    wall_rolling: wp.array(dtype=vec3), wall_force: wp.array(dtype=wp.vec3d),
                    wall_torque: wp.array(dtype=wp.vec3d), wall_work: wp.array(dtype=wp.float64),
                    status: wp.array(dtype=wp.int32)):
        zero = scalar(0.0)
        vzero = vec3(zero, zero, zero)
        f_i = vzero
        t_i = vzero
        used = int(0)  # bit s: history slot s holds a contact of this step
        for r in range(nrec):
            wall = record_wall[base + r]
            nrm = record_normal[base + r]
            overlap = record_overlap[base + r]
            h = base
            if wp.static(history):
                # the history slot of this surface, or a free one, or one whose surface was left
                key = record_key[base + r] + 1
                slot = int(-1)
                for s in range(K):
                    if slot < 0 and wall_key[base + s] == key:
                        slot = s
                if wp.static(holds):
                    # apart: only a contact made before holds, until it lets go (its slot then ends below)
                    if overlap <= zero:
                        if slot < 0:
                            continue
                        if overlap <= release(ri, wall_constants[row + wall]):
                            continue
                if slot < 0:
                    for s in range(K):
                        if slot < 0 and ((used >> s) & 1) == 0 and wall_key[base + s] == 0:
                            slot = s
                if slot < 0:
                    for s in range(K):
                        if slot < 0 and ((used >> s) & 1) == 0:
                            slot = s
                h = base + slot  # (there is one: at most K_W records, each holding one slot)
                if wall_key[h] != key:  # a surface new to this sphere: its springs start at zero
                    wall_key[h] = key
                    if wp.static(friction):
                        wall_history[h] = vzero
                    if wp.static(spring):
                        wall_rolling[h] = vzero
                used = used | (1 << slot)
            c = vzero
            if wp.static(contact_point):
                c = x - (ri - overlap) * nrm  # the closest point on the wall
            # the wall's velocity at the contact point: v + omega x (c - origin), and a belt's along it
            v_wall = vzero
            w_wall = vzero
            if wp.static(moving):
                sv = wall_surface_velocity[wall]
                w_wall = wall_angular_velocity[wall]
                v_wall = wall_velocity[wall] + wp.cross(w_wall, c - wall_origin[wall]) + sv - wp.dot(sv, nrm) * nrm
            xi_old = vzero
            if wp.static(friction):
                xi_old = wall_history[h]
            m_old = vzero
            if wp.static(spring):
                m_old = wall_rolling[h]
            f, tq, m_r, xi, m_hist = wall_contact(i, x, ri, mi, v, w, v_d, w_d, v_wall, w_wall, c, nrm, overlap,
                                                  wall_constants[row + wall], xi_old, m_old, damping_reference_speed, dt, max_overlap,
                                                  status)
            if wp.static(friction):
                wall_history[h] = xi
            if wp.static(spring):
                wall_rolling[h] = m_hist
            f_i = f_i + f
            t_i = t_i + tq
            # the reaction on the wall (-f at c, and the rolling couple), its torque about the origin
            if wp.static(contact_point):
                add_wall_load(wall_force, wall_torque, wall_work, wall, num_walls, f, c - wall_origin[wall], m_r,
                              v_wall, w_wall, dt)
        if wp.static(history):
            # surfaces left this step: their springs end
            held = wall_slot_mask[i]
            if held != used:
                for s in range(K):
                    if ((used >> s) & 1) == 0 and ((held >> s) & 1) != 0:
                        wall_key[base + s] = 0
                        if wp.static(friction):
                            wall_history[base + s] = vzero
                        if wp.static(spring):
                            wall_rolling[base + s] = vzero
                wall_slot_mask[i] = used
        return f_i, t_i

    return wall_forces


@functools.cache
def make_wall_pass_kernel(features, predicted: bool = False, threaded: bool = False):
    """The wall stage over every sphere (the producers the scene's walls need, then the consumer;
    slot i writes only its own rows and the walls' loads); ``threaded``: over the span's range of
    slots, on one of several CPU threads (threads.py)."""
    scalar, vec3, quat, pvec = features.scalar, features.vec3, features.quat, features.pair_constants
    Span = make_span(vec3)
    quat, pvec = features.quat, features.pair_constants
    scalar, vec3 = features.scalar, features.vec3
    planes, meshes = features.walls, features.meshes
    turns = features.friction or bool(features.rolling)
    plane_records, mesh_records = make_wall_producers(scalar, features.cohesion in HELD)
    wall_forces = make_wall_consumer(features, predicted)
    particle_motion = make_particle_motion(vec3, predicted)
    skip = make_guard(threaded)
    K = dg.WALL_CONTACTS  # record slots per sphere, compiled in (the consumer's slot loops unroll over it)

    @wp.kernel(module="unique")
    def wall_pass(
        # Model:
        particle_radius: wp.array(dtype=scalar),  # (N,) m
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_material: wp.array(dtype=wp.int32),  # (N,)
        wall_constants: wp.array(dtype=pvec),  # (M*W,) PairConstants of each sphere material and wall
        num_planes: int,  # P: walls [0, P) are planes, [P, W) meshes
        num_walls: int,  # W
        mesh_vertices: wp.array(dtype=vec3),  # (V,) m, every mesh's vertices in its own frame
        mesh_triangles: wp.array(dtype=wp.vec3i),  # (T,) global vertex indices
        triangle_group: wp.array(dtype=wp.int32),  # (T,) global smooth-surface id
        triangle_wall: wp.array(dtype=wp.int32),  # (T,) wall index
        wall_hold: scalar,  # m: how far apart a held wall contact can be (JKR, bridges; read only with them)
        # Plan:
        damping_reference_speed: scalar,  # m/s, reference speed of the viscous damping form
        dt: scalar,  # s
        max_overlap: scalar,  # allowed overlap / radius before the run is stopped
        # Contacts:
        triangle_slots: int,  # K_T
        # Walls now (wall_poses.WallState):
        plane_point: wp.array(dtype=vec3),  # (P,) m, world
        plane_normal: wp.array(dtype=vec3),  # (P,) unit, into the domain
        wall_rotation: wp.array(dtype=quat),  # (W,) body -> world
        wall_translation: wp.array(dtype=vec3),  # (W,) m
        wall_enabled: wp.array(dtype=wp.int32),  # (W,) 1 on, 0 off
        wall_velocity: wp.array(dtype=vec3),  # (W,) m/s of the wall's origin
        wall_angular_velocity: wp.array(dtype=vec3),  # (W,) rad/s
        wall_origin: wp.array(dtype=vec3),  # (W,) m, the rotation's origin now
        wall_surface_velocity: wp.array(dtype=vec3),  # (W,) m/s, a belt's tangential surface speed
        # State in:
        positions: wp.array(dtype=vec3),  # (N,) m
        velocities: wp.array(dtype=vec3),  # (N,) m/s
        angular_velocities: wp.array(dtype=vec3),  # (N,) rad/s
        velocities_predicted: wp.array(dtype=vec3),  # (N,) m/s, seen by the dashpots ("verlet_predicted")
        angular_velocities_predicted: wp.array(dtype=vec3),  # (N,) rad/s
        # Contacts in:
        candidate_count: wp.array(dtype=wp.int32),  # (N,) candidate triangles of the last build
        candidate_triangle: wp.array(dtype=wp.int32),  # (N*K_T,) global triangle index
        # Records (K_W slots per sphere), written here by the producers, read by the consumer:
        record_count: wp.array(dtype=wp.int32),  # (N,) touching wall surfaces (may exceed K_W: overflow)
        record_wall: wp.array(dtype=wp.int32),  # (N*K_W,) wall index
        record_key: wp.array(dtype=wp.int32),  # (N*K_W,) smooth surface: a plane's index, or P + group
        record_normal: wp.array(dtype=vec3),  # (N*K_W,) unit, from the wall into the sphere
        record_overlap: wp.array(dtype=scalar),  # (N*K_W,) m, > 0
        # History in/out (K_W slots per sphere, keyed by 1 + surface key; 0: empty):
        wall_slot_mask: wp.array(dtype=wp.int32),  # (N,) bit s: slot s holds a key
        wall_key: wp.array(dtype=wp.int32),  # (N*K_W,)
        wall_history: wp.array(dtype=vec3),  # (N*K_W,) m, tangential springs
        wall_rolling: wp.array(dtype=vec3),  # (N*K_W,) N m, rolling springs
        # Out:
        forces: wp.array(dtype=vec3),  # (N,) N, accumulated
        torques: wp.array(dtype=vec3),  # (N,) N m, accumulated
        wall_force: wp.array(dtype=wp.vec3d),  # (2W,) N on each wall: this pass [0, W), the block's sum [W, 2W)
        wall_torque: wp.array(dtype=wp.vec3d),  # (2W,) N m about the wall's origin
        wall_work: wp.array(dtype=wp.float64),  # (1,) J done on the spheres by moving walls
        status: wp.array(dtype=wp.int32),  # (SIZE,) in/out: [ACTIVE] read, overlaps and overflow raised
        span: Span,
    ):
        i = wp.tid()
        if skip(span.ranges, span.thread, i, status):  # an inactive slot, or another thread's
            return
        x = positions[i]
        ri = particle_radius[i]
        base = i * K
        n = int(0)
        if wp.static(planes):
            n = plane_records(x, ri, wall_hold, n, base, K, num_planes, plane_point, plane_normal, record_wall,
                              record_key, record_normal, record_overlap)
        if wp.static(meshes):
            n = mesh_records(i, x, ri, wall_hold, n, base, K, num_planes, mesh_vertices, mesh_triangles,
                             triangle_group, triangle_wall, triangle_slots, wall_rotation,
                             wall_translation, wall_enabled, candidate_count, candidate_triangle,
                             record_wall, record_key, record_normal, record_overlap)
        record_count[i] = n
        if n > K:
            wp.atomic_max(status, dg.WALL_CONTACT_COUNT, n)
            wp.atomic_max(status, dg.WALL_OVERFLOW_PARTICLE, i + 1)
        zero = scalar(0.0)
        v = vec3(zero, zero, zero)
        w = v
        v_d = v
        w_d = v
        if n > 0:  # (most spheres of a pile touch no wall: their velocities are not read)
            v, w, v_d, w_d = particle_motion(i, velocities, angular_velocities, velocities_predicted,
                                             angular_velocities_predicted)
        f_i, t_i = wall_forces(i, wp.min(n, K), base, x, ri, particle_mass[i], v, w, v_d, w_d,
                               particle_material[i] * num_walls, wall_constants, num_walls, damping_reference_speed,
                               dt, max_overlap, wall_velocity, wall_angular_velocity, wall_origin,
                               wall_surface_velocity, record_wall, record_key, record_normal,
                               record_overlap, wall_slot_mask, wall_key, wall_history, wall_rolling,
                               wall_force, wall_torque, wall_work, status)
        if n > 0:
            wp.atomic_add(forces, i, f_i)
            if wp.static(turns):
                wp.atomic_add(torques, i, t_i)

    return wall_pass


def launch_wall_forces(kernel, model, plan, contacts, walls, state, status, span, loads=None) -> wp.Launch:
    """The wall stage's launch over every slot (``make_wall_pass_kernel``). ``loads``: the (force,
    torque, work) arrays it adds into (default the walls' own; a thread after the first adds into its
    own, summed on the host after each block)."""
    c, w, s = contacts, walls, model.features.scalar
    force, torque, work = loads or (w.force, w.torque, w.work)
    return bind(kernel, model.particle_slots, model.device, dict(
        particle_radius=model.particle_radius, particle_mass=model.particle_mass,
        particle_material=model.particle_material, wall_constants=model.wall_constants,
        num_planes=model.num_planes, num_walls=model.num_walls, mesh_vertices=model.mesh_vertices,
        mesh_triangles=model.mesh_triangles, triangle_group=model.triangle_group, triangle_wall=model.triangle_wall,
        wall_hold=s(model.wall_hold), damping_reference_speed=s(plan.damping_reference_speed), dt=s(plan.dt), max_overlap=s(plan.max_overlap),
        triangle_slots=c.triangle_slots,
        plane_point=w.plane_point, plane_normal=w.plane_normal, wall_rotation=w.rotation,
        wall_translation=w.translation, wall_enabled=w.enabled, wall_velocity=w.velocity,
        wall_angular_velocity=w.angular_velocity, wall_origin=w.origin, wall_surface_velocity=w.surface_velocity,
        positions=state.positions, velocities=state.velocities, angular_velocities=state.angular_velocities,
        velocities_predicted=state.velocities_predicted,
        angular_velocities_predicted=state.angular_velocities_predicted,
        candidate_count=c.candidate_count, candidate_triangle=c.candidate_triangle,
        record_count=c.record_count, record_wall=c.record_wall, record_key=c.record_key,
        record_normal=c.record_normal, record_overlap=c.record_overlap,
        wall_slot_mask=c.wall_slot_mask, wall_key=c.wall_key, wall_history=c.wall_history,
        wall_rolling=c.wall_rolling,
        forces=state.forces, torques=state.torques, wall_force=force, wall_torque=torque, wall_work=work,
        status=status, span=span))
