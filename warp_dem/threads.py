"""Stepping on several CPU threads: one persistent kernel per thread over its own range of slots.

Warp runs a CPU launch on one thread, but releases the interpreter lock for the whole launch, so T
Python threads each launching a kernel get T cores (docs/performance.md, "Several CPU cores"). A
Python-level meeting between stages costs 50-130 us (the lock's hand-off), too much for a 1.5 ms step,
so each thread launches one kernel (dim 1) that runs a block of steps over its own contiguous range of
slots, and the threads meet between stages at a spin barrier in native code. The interpreter is entered
only when the list must be rebuilt (the hash grid is built on the host) and at the end of the block.

What each stage may touch, so that no two threads write one word:
- integrate, build, the mesh broad phase, the wall pass: slot i writes only slot i's rows; the walls'
  poses are set by thread 0 alone, between two meetings; threads after the first sum the walls' loads
  and work into their own arrays, added to the simulation's on the host after each loop;
- the pair pass: thread t computes the pairs (i, j > i) of its own i; the reaction on a j in its own
  range goes to ``forces[j]``, on a j beyond it to thread t's own reaction buffer (``Span``), which the
  owner of j folds into ``forces[j]`` at its next kick (ranges are in ascending order, so only threads
  after t receive thread t's reactions);
- the status word: each thread writes its own copy, merged (max; min for the error step) on the host.
The sums over a particle's pairs are then added in another order than on one thread, so results agree
with one thread to round-off, not bitwise; for a given thread count they are bitwise reproducible.
"""

import functools

import numpy as np
import warp as wp

from . import diagnostics as dg

#: particle slots per thread at least, where the thread count is automatic: the full pour of 1,000
#: particles ran 1.34x as fast on two threads as on one (docs/performance.md, "Several CPU cores");
#: fewer than 1,000 were not measured, so a scene below that stays on one thread
SLOTS_PER_THREAD = 500


@functools.cache
def make_span(vec3):
    """The ``Span`` of one thread, given to the kick-drift and the pair pass: which slots it owns and where
    its reactions go. The plain kernels (one thread over every slot) pass an empty one: their bodies,
    compiled without ``threaded``, read none of it."""

    @wp.struct
    class Span:
        thread: int  # t, this thread's index
        first: int  # the first slot of its range
        end: int  # one past the last slot of its range: reactions on slots >= end go to the buffer
        slots: int  # N, the stride of the per-thread reaction buffers
        reaction_force: wp.array(dtype=vec3)  # (T*N,) N: [t*N, (t+1)*N) thread t's reactions on others' slots
        reaction_torque: wp.array(dtype=vec3)  # (T*N,) N m

    return Span


def stage_inputs(body, name: str):
    """A struct of a stage body's parameters after the slot index (and the span or first slot it is
    also given), in their order: what ``pack`` fills from the stage's argument list, one per thread."""
    fields = {k: v for k, v in body.func.__annotations__.items() if k not in ("i", "k", "span", "first", "return")}
    return wp.struct(type(name, (), {"__annotations__": fields, "__module__": body.func.__module__,
                                     "__qualname__": name}))


def pack(struct_type, values):
    """An instance of a stage's inputs struct (``make_*_inputs``) from its field values, in field order."""
    names = list(struct_type.vars)
    if len(values) != len(names):
        raise TypeError(f"{struct_type.key}: {len(values)} values for {len(names)} fields ({', '.join(names)})")
    out = struct_type()
    for name, value in zip(names, values):
        setattr(out, name, value)
    return out


# A spin barrier between the threads of one loop, in native code (GCC atomics: a full fence, so every
# write before it is seen after it). ``rounds[me]`` counts this thread's arrivals; the r-th meeting is
# passed once all ``threads`` have arrived r times. Both arrays are zeroed before each set of launches.
_BARRIER = """
    int r = __atomic_add_fetch(&rounds.data[me], 1, __ATOMIC_SEQ_CST);
    __atomic_add_fetch(&arrivals.data[0], 1, __ATOMIC_SEQ_CST);
    while (__atomic_load_n(&arrivals.data[0], __ATOMIC_SEQ_CST) < threads * r) { }
    """


@wp.func_native(_BARRIER)
def meet(arrivals: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int):
    ...


@functools.cache
def make_step_loop(features, predicted: bool, rotation: bool, leaving: bool):
    """The loop one thread runs (a kernel of dim 1): ``steps`` steps over its slots [lo, hi), meeting the
    other threads between the stages, as ``Simulation.step`` does them:

        kick-drift | meet | [thread 0: the walls' poses | meet] | leave if some thread's drift asks for a
        rebuild | pair pass and wall stage | meet

    then the closing kick. ``start_with_build`` = 1 resumes a step whose drift asked for a rebuild, after
    the host has sorted the grid: the step goes on from the list build (and the mesh broad phase).
    ``progress[thread]``: the steps completed (fewer than ``steps``: the loop left for a rebuild)."""
    from .contacts import make_build_body, make_build_inputs
    from .integrate import make_integrate_body, make_integrate_inputs
    from .physics.forces import make_pair_body, make_pair_inputs
    from .physics.meshes import make_candidate_inputs, make_candidates_body
    from .physics.wall_contacts import make_wall_body, make_wall_inputs
    from .physics.wall_motion import make_pose_body, make_pose_inputs

    scalar = features.scalar
    Span = make_span(features.vec3)
    KickInputs = make_integrate_inputs(scalar)
    PairInputs, WallInputs, BuildInputs = (make_pair_inputs(features), make_wall_inputs(features),
                                           make_build_inputs(scalar))
    meshes, moving = features.meshes, features.moving_walls
    kick = make_integrate_body(scalar, rotation, predicted, leaving, meshes and moving, threaded=True)
    pairs = make_pair_body(features, predicted, threaded=True)
    walls = features.walls or meshes
    wall_stage = make_wall_body(features, predicted) if walls else None
    build = make_build_body(scalar, features.friction, features.rolling_history)
    MeshInputs, PoseInputs = make_candidate_inputs(scalar), make_pose_inputs(scalar)
    candidates = make_candidates_body(scalar, moving) if meshes else None
    pose = make_pose_body(scalar) if moving else None

    @wp.kernel(module="unique")
    def step_loop(opening_kick: KickInputs, kick_drift: KickInputs, closing_kick: KickInputs, pair: PairInputs,
                  wall: WallInputs, lists: BuildInputs, mesh: MeshInputs, poses: PoseInputs, span: Span, steps: int,
                  opening: int, start_with_build: int, threads: int, status_all: wp.array(dtype=wp.int32),
                  arrivals: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32),
                  progress: wp.array(dtype=wp.int32)):
        # The stages' inputs, unpacked once a launch: a struct passed by value into a function once a slot
        # costs a copy of all of it (1-3 KB; the kick-drift took 1.5x as long). The three kicks share every
        # field but kick_dt and drift_dt.
        k_particle_inv_mass, k_particle_inv_inertia = kick_drift.particle_inv_mass, kick_drift.particle_inv_inertia
        k_gravity, k_wall_speed, k_wall_rotation = kick_drift.gravity, kick_drift.wall_speed, kick_drift.wall_rotation
        k_wall_translation, k_num_planes = kick_drift.wall_translation, kick_drift.num_planes
        k_position_in_mesh, k_kick_dt = kick_drift.position_in_mesh, kick_drift.kick_dt
        k_drift_dt, k_half_skin_sq, k_predict_dt = kick_drift.drift_dt, kick_drift.half_skin_sq, kick_drift.predict_dt
        k_position_at_build, k_forces, k_torques = kick_drift.position_at_build, kick_drift.forces, kick_drift.torques
        k_positions, k_velocities = kick_drift.positions, kick_drift.velocities
        k_angular_velocities, k_orientations = kick_drift.angular_velocities, kick_drift.orientations
        k_velocities_predicted = kick_drift.velocities_predicted
        k_angular_velocities_predicted = kick_drift.angular_velocities_predicted
        k_domain_lower, k_domain_upper = kick_drift.domain_lower, kick_drift.domain_upper
        k_outlet_lower, k_outlet_upper = kick_drift.outlet_lower, kick_drift.outlet_upper
        k_wall_force, k_wall_torque, k_num_walls = kick_drift.wall_force, kick_drift.wall_torque, kick_drift.num_walls
        k_status = kick_drift.status
        open_kick_dt, open_drift_dt = opening_kick.kick_dt, opening_kick.drift_dt
        close_kick_dt, close_drift_dt = closing_kick.kick_dt, closing_kick.drift_dt
        p_particle_radius, p_particle_mass = pair.particle_radius, pair.particle_mass
        p_particle_material, p_pair_constants = pair.particle_material, pair.pair_constants
        p_num_materials, p_v_ref, p_dt, p_max_overlap = pair.num_materials, pair.v_ref, pair.dt, pair.max_overlap
        p_positions, p_velocities, p_angular_velocities = pair.positions, pair.velocities, pair.angular_velocities
        p_velocities_predicted = pair.velocities_predicted
        p_angular_velocities_predicted, p_neighbor_count = pair.angular_velocities_predicted, pair.neighbor_count
        p_neighbor_partner, p_capacity, p_contact_history = pair.neighbor_partner, pair.capacity, pair.contact_history
        p_contact_rolling, p_forces, p_torques = pair.contact_rolling, pair.forces, pair.torques
        p_status = pair.status
        w_particle_radius, w_particle_mass = wall.particle_radius, wall.particle_mass
        w_particle_material, w_wall_constants = wall.particle_material, wall.wall_constants
        w_num_planes, w_num_walls, w_mesh_vertices = wall.num_planes, wall.num_walls, wall.mesh_vertices
        w_mesh_triangles, w_triangle_group = wall.mesh_triangles, wall.triangle_group
        w_triangle_wall, w_v_ref, w_dt, w_max_overlap = wall.triangle_wall, wall.v_ref, wall.dt, wall.max_overlap
        w_triangle_capacity, w_plane_point = wall.triangle_capacity, wall.plane_point
        w_plane_normal, w_wall_rotation = wall.plane_normal, wall.wall_rotation
        w_wall_translation, w_wall_enabled = wall.wall_translation, wall.wall_enabled
        w_wall_velocity, w_wall_angular_velocity = wall.wall_velocity, wall.wall_angular_velocity
        w_wall_origin, w_wall_surface_velocity = wall.wall_origin, wall.wall_surface_velocity
        w_positions, w_velocities, w_angular_velocities = wall.positions, wall.velocities, wall.angular_velocities
        w_velocities_predicted = wall.velocities_predicted
        w_angular_velocities_predicted, w_candidate_count = wall.angular_velocities_predicted, wall.candidate_count
        w_candidate_triangle, w_record_count = wall.candidate_triangle, wall.record_count
        w_record_wall, w_record_key, w_record_normal = wall.record_wall, wall.record_key, wall.record_normal
        w_record_overlap, w_wall_slots, w_wall_key = wall.record_overlap, wall.wall_slots, wall.wall_key
        w_wall_history, w_wall_rolling, w_forces = wall.wall_history, wall.wall_rolling, wall.forces
        w_torques, w_wall_force, w_wall_torque = wall.torques, wall.wall_force, wall.wall_torque
        w_wall_work, w_status = wall.wall_work, wall.status
        b_cell_position, b_cell_particle, b_cell_first = lists.cell_position, lists.cell_particle, lists.cell_first
        b_cell_width_inv, b_dim_x, b_dim_y, b_dim_z = lists.cell_width_inv, lists.dim_x, lists.dim_y, lists.dim_z
        b_positions, b_velocities, b_particle_radius = lists.positions, lists.velocities, lists.particle_radius
        b_radius_max, b_skin, b_inv_dt, b_max_overlap = lists.radius_max, lists.skin, lists.inv_dt, lists.max_overlap
        b_capacity, b_neighbor_count = lists.capacity, lists.neighbor_count
        b_neighbor_partner, b_contact_history = lists.neighbor_partner, lists.contact_history
        b_contact_rolling, b_position_at_build = lists.contact_rolling, lists.position_at_build
        b_status = lists.status
        c_particle_radius, c_mesh_id = mesh.particle_radius, mesh.mesh_id
        c_mesh_first_triangle, c_mesh_vertices = mesh.mesh_first_triangle, mesh.mesh_vertices
        c_mesh_triangles, c_skin, c_positions = mesh.mesh_triangles, mesh.skin, mesh.positions
        c_wall_rotation, c_wall_translation, c_num_planes = mesh.wall_rotation, mesh.wall_translation, mesh.num_planes
        c_capacity, c_candidate_count = mesh.capacity, mesh.candidate_count
        c_candidate_triangle, c_position_in_mesh = mesh.candidate_triangle, mesh.position_in_mesh
        c_status = mesh.status
        q_linear_velocity, q_angular_velocity = poses.linear_velocity, poses.angular_velocity
        q_origin_at_ref, q_rotation_at_ref = poses.origin_at_ref, poses.rotation_at_ref
        q_translation_at_ref, q_times, q_enabled = poses.translation_at_ref, poses.times, poses.enabled
        q_plane_point_body, q_plane_normal_body = poses.plane_point_body, poses.plane_normal_body
        q_num_planes, q_step, q_step_slot, q_dt = poses.num_planes, poses.step, poses.step_slot, poses.dt
        q_rotation, q_translation, q_velocity, q_spin = poses.rotation, poses.translation, poses.velocity, poses.spin
        q_origin, q_plane_point, q_plane_normal = poses.origin, poses.plane_point, poses.plane_normal
        lo = span.first
        hi = span.end
        me = span.thread
        counts = lo > 0 or hi == lo  # slot 0 is not ours: this loop does its once-a-step work
        nw = k_num_walls
        s = int(0)
        rebuilt = start_with_build
        while s < steps:
            if rebuilt == 0:
                if counts:  # this thread's step count and wall loads (this pass into the block's sums)
                    status_all[me * dg.SIZE + dg.STEP] = status_all[me * dg.SIZE + dg.STEP] + 1
                    for k in range(nw):
                        k_wall_force[nw + k] = k_wall_force[nw + k] + k_wall_force[k]
                        k_wall_torque[nw + k] = k_wall_torque[nw + k] + k_wall_torque[k]
                        k_wall_force[k] = wp.vec3d(0.0, 0.0, 0.0)
                        k_wall_torque[k] = wp.vec3d(0.0, 0.0, 0.0)
                if s == 0 and opening == 1:
                    for i in range(lo, hi):
                        kick(i, k_particle_inv_mass, k_particle_inv_inertia, k_gravity, k_wall_speed, k_wall_rotation,
                            k_wall_translation, k_num_planes, k_position_in_mesh, open_kick_dt, open_drift_dt,
                            k_half_skin_sq, k_predict_dt, k_position_at_build, k_forces, k_torques, k_positions,
                            k_velocities, k_angular_velocities, k_orientations, k_velocities_predicted,
                            k_angular_velocities_predicted, k_domain_lower, k_domain_upper, k_outlet_lower,
                            k_outlet_upper, k_wall_force, k_wall_torque, k_num_walls, k_status, span)
                else:
                    for i in range(lo, hi):
                        kick(i, k_particle_inv_mass, k_particle_inv_inertia, k_gravity, k_wall_speed, k_wall_rotation,
                            k_wall_translation, k_num_planes, k_position_in_mesh, k_kick_dt, k_drift_dt,
                            k_half_skin_sq, k_predict_dt, k_position_at_build, k_forces, k_torques, k_positions,
                            k_velocities, k_angular_velocities, k_orientations, k_velocities_predicted,
                            k_angular_velocities_predicted, k_domain_lower, k_domain_upper, k_outlet_lower,
                            k_outlet_upper, k_wall_force, k_wall_torque, k_num_walls, k_status, span)
                meet(arrivals, rounds, me, threads)
                if wp.static(moving):  # where the walls are at the new time, for the build and the forces
                    if me == 0:
                        for k in range(nw):
                            pose(k, q_linear_velocity, q_angular_velocity, q_origin_at_ref, q_rotation_at_ref,
                                q_translation_at_ref, q_times, q_enabled, q_plane_point_body, q_plane_normal_body,
                                q_num_planes, q_step, q_step_slot, q_dt, q_rotation, q_translation, q_velocity,
                                q_spin, q_origin, q_plane_point, q_plane_normal)
                    meet(arrivals, rounds, me, threads)
                for t in range(threads):
                    if status_all[t * dg.SIZE + dg.REBUILD] != 0:
                        progress[me] = s
                        return
            else:
                for i in range(lo, hi):  # (the host has cleared the flag and counted the build: first = -1)
                    build(i, b_cell_position, b_cell_particle, b_cell_first, b_cell_width_inv, b_dim_x, b_dim_y,
                        b_dim_z, b_positions, b_velocities, b_particle_radius, b_radius_max, b_skin, b_inv_dt,
                        b_max_overlap, b_capacity, b_neighbor_count, b_neighbor_partner, b_contact_history,
                        b_contact_rolling, b_position_at_build, b_status, -1)
                    if wp.static(meshes):
                        candidates(i, c_particle_radius, c_mesh_id, c_mesh_first_triangle, c_mesh_vertices,
                            c_mesh_triangles, c_skin, c_positions, c_wall_rotation, c_wall_translation, c_num_planes,
                            c_capacity, c_candidate_count, c_candidate_triangle, c_position_in_mesh, c_status)
                rebuilt = 0
            for i in range(lo, hi):
                pairs(i, p_particle_radius, p_particle_mass, p_particle_material, p_pair_constants, p_num_materials,
                    p_v_ref, p_dt, p_max_overlap, p_positions, p_velocities, p_angular_velocities,
                    p_velocities_predicted, p_angular_velocities_predicted, p_neighbor_count, p_neighbor_partner,
                    p_capacity, p_contact_history, p_contact_rolling, p_forces, p_torques, p_status, span)
                if wp.static(walls):
                    wall_stage(i, w_particle_radius, w_particle_mass, w_particle_material, w_wall_constants,
                        w_num_planes, w_num_walls, w_mesh_vertices, w_mesh_triangles, w_triangle_group,
                        w_triangle_wall, w_v_ref, w_dt, w_max_overlap, w_triangle_capacity, w_plane_point,
                        w_plane_normal, w_wall_rotation, w_wall_translation, w_wall_enabled, w_wall_velocity,
                        w_wall_angular_velocity, w_wall_origin, w_wall_surface_velocity, w_positions, w_velocities,
                        w_angular_velocities, w_velocities_predicted, w_angular_velocities_predicted,
                        w_candidate_count, w_candidate_triangle, w_record_count, w_record_wall, w_record_key,
                        w_record_normal, w_record_overlap, w_wall_slots, w_wall_key, w_wall_history, w_wall_rolling,
                        w_forces, w_torques, w_wall_force, w_wall_torque, w_wall_work, w_status)
            meet(arrivals, rounds, me, threads)
            s += 1
        if steps > 0:
            for i in range(lo, hi):
                kick(i, k_particle_inv_mass, k_particle_inv_inertia, k_gravity, k_wall_speed, k_wall_rotation,
                    k_wall_translation, k_num_planes, k_position_in_mesh, close_kick_dt, close_drift_dt,
                    k_half_skin_sq, k_predict_dt, k_position_at_build, k_forces, k_torques, k_positions, k_velocities,
                    k_angular_velocities, k_orientations, k_velocities_predicted, k_angular_velocities_predicted,
                    k_domain_lower, k_domain_upper, k_outlet_lower, k_outlet_upper, k_wall_force, k_wall_torque,
                    k_num_walls, k_status, span)
        progress[me] = steps

    return step_loop


def unsupported(features, device) -> str | None:
    """Why a simulation cannot step on several threads, or None where it can."""
    if device.is_cuda:
        return "a CUDA device runs every slot in parallel already"
    if wp.config.mode == "debug":
        # Warp's CPU kernels share one static pointer to their tile storage (native/tile.h: LLVM's JIT has
        # no thread-local storage), and in debug mode each launch reads through it as it ends: a launch
        # that ends after another began reads the other's, or a stale one (it crashed here)
        return "Warp's debug mode (its CPU launches share a tile-storage pointer that debug builds read)"
    return None


def merge(words: np.ndarray, out: np.ndarray) -> None:
    """The threads' status words (T, SIZE) into one: the largest of each flag, count and particle, the
    earliest error step, and the tunnelling partner of the word that names the tunnelling particle."""
    out[:] = words.max(axis=0)
    out[dg.ERROR_STEP] = words[:, dg.ERROR_STEP].min()
    out[dg.TUNNEL_PARTNER] = words[int(np.argmax(words[:, dg.TUNNEL_PARTICLE])), dg.TUNNEL_PARTNER]


class ThreadedSteps:
    """``advance(k)``: k steps of a ``Simulation`` on ``threads`` CPU threads (the module docstring).

    ``inputs``: the stages' field lists, each ending with the status word (replaced by each thread's
    own): "open", "mid", "close" (kicks), "pair", "wall" (or None). The list build, the mesh broad phase
    and the walls' poses come from the simulation's contacts and walls. Threads after the first add the
    walls' loads and work into their own sums, added to the simulation's after each loop.
    """

    def __init__(self, sim, threads: int, inputs: dict):
        from concurrent.futures import ThreadPoolExecutor

        from .contacts import make_build_inputs
        from .integrate import make_integrate_inputs
        from .physics.forces import make_pair_inputs
        from .physics.meshes import make_candidate_inputs
        from .physics.wall_contacts import make_wall_inputs
        from .physics.wall_motion import make_pose_inputs

        f = sim.model.features
        self.sim, self.threads, n, dev = sim, int(threads), sim.model.capacity, sim.device
        self.kernel = make_step_loop(f, sim.integrator == "verlet_predicted", f.rotation,
                                     sim.scene.domain is not None or bool(sim.scene.outlets))
        T, c, st, wl = self.threads, sim.contacts, sim.state, sim.walls
        self.status_all = wp.zeros(T * dg.SIZE, dtype=wp.int32, device=dev)  # (T*SIZE,) each thread's status word
        self.words = [self.status_all[t * dg.SIZE:(t + 1) * dg.SIZE] for t in range(T)]
        self.reaction_force = wp.zeros(T * n, dtype=f.vec3, device=dev)  # (T*N,) N, reactions for later threads
        self.reaction_torque = wp.zeros(T * n, dtype=f.vec3, device=dev)  # (T*N,) N m
        self.arrivals = wp.zeros(1, dtype=wp.int32, device=dev)  # the barrier's count of arrivals
        self.rounds = wp.zeros(T, dtype=wp.int32, device=dev)  # (T,) each thread's arrivals
        self.progress = wp.zeros(T, dtype=wp.int32, device=dev)  # (T,) steps each thread completed
        # (T-1, ...) the walls' loads and work of threads 1.. (thread 0 adds into the simulation's own)
        self.loads = [(wp.zeros_like(wl.force), wp.zeros_like(wl.torque), wp.zeros_like(wl.work)) for _ in range(1, T)]
        self.merge_loads = bool(self.loads) and (f.wall_loads or f.moving_walls)  # else no stage writes them
        kick_type, wall_type = make_integrate_inputs(f.scalar), make_wall_inputs(f)
        self.per_thread = []
        for t, word in enumerate(self.words):
            own = {name: pack(kick_type, inputs[name][:-1] + [word]) for name in ("open", "mid", "close")}
            own["pair"] = pack(make_pair_inputs(f), inputs["pair"][:-1] + [word])
            own["wall"] = wall_type() if inputs["wall"] is None else pack(wall_type, inputs["wall"][:-1] + [word])
            if t > 0:
                force, torque, work = self.loads[t - 1]
                for kick in ("open", "mid", "close"):
                    own[kick].wall_force, own[kick].wall_torque = force, torque
                if inputs["wall"] is not None:
                    own["wall"].wall_force, own["wall"].wall_torque, own["wall"].wall_work = force, torque, work
            own["lists"] = pack(make_build_inputs(f.scalar), c.build_args(st.positions, st.velocities, word))
            own["mesh"] = (pack(make_candidate_inputs(f.scalar), c.candidate_args(st.positions, word)) if f.meshes
                           else make_candidate_inputs(f.scalar)())
            own["poses"] = (pack(make_pose_inputs(f.scalar), wl.pose_args(word, dg.STEP)) if f.moving_walls and t == 0
                            else make_pose_inputs(f.scalar)())
            self.per_thread.append(own)
        self.pool = ThreadPoolExecutor(T, thread_name_prefix="warp_dem-step") if T > 1 else None
        # each thread's launch, its arguments packed once; a run changes only its span and step counts
        self.spans = [make_span(f.vec3)() for _ in range(T)]
        for t, span in enumerate(self.spans):
            span.thread, span.slots = t, n
            span.reaction_force, span.reaction_torque = self.reaction_force, self.reaction_torque
        self.launches = [wp.launch(self.kernel, dim=1, device=dev, record_cmd=True,
                                   inputs=[own["open"], own["mid"], own["close"], own["pair"], own["wall"], own["lists"],
                                           own["mesh"], own["poses"], span, 0, 0, 1, T, self.status_all, self.arrivals,
                                           self.rounds, self.progress])
                         for own, span in zip(self.per_thread, self.spans)]
        self._set(0, 0, 1, [(0, 0)] * T)
        self.launches[0].launch()  # compiles and loads the loop (no steps, no slots)
        self.ranges = self._ranges()  # (lo, hi) of each thread's slots, as of the last launch

    def _ranges(self) -> list[tuple[int, int]]:
        """Contiguous ranges of the active slots with about equal work each: a slot costs its listed pairs
        plus two (its kick and walls), by the list of the last build; each edge at the slot boundary
        nearest its share. A range may be empty (fewer slots than threads)."""
        a = self.sim.population.active
        cost = np.concatenate([[0], np.cumsum(self.sim.contacts.neighbor_count.numpy()[:a].astype(np.int64) + 2)])
        edges = [0]
        for t in range(1, self.threads):
            share = cost[-1] * t / self.threads
            k = int(np.searchsorted(cost, share))  # cost[k - 1] < share <= cost[k]
            if k > 0 and share - cost[k - 1] < cost[min(k, a)] - share:
                k -= 1
            edges.append(min(max(k, edges[-1]), a))
        edges.append(a)
        return [(edges[t], edges[t + 1]) for t in range(self.threads)]

    def _set(self, steps: int, opening: int, start_with_build: int, ranges) -> None:
        for launch, span, (lo, hi) in zip(self.launches, self.spans, ranges):
            span.first, span.end = lo, hi
            launch.set_param_by_name("span", span)
            launch.set_param_by_name("steps", steps)
            launch.set_param_by_name("opening", opening)
            launch.set_param_by_name("start_with_build", start_with_build)

    def _run(self, steps: int, opening: int, start_with_build: int) -> int:
        ranges = self.ranges = self._ranges()
        main = self.sim.status.numpy()
        for word in self.words:  # every thread starts from the simulation's status word
            word.numpy()[:] = main
        self.arrivals.zero_()
        self.rounds.zero_()
        self._set(steps, opening, start_with_build, ranges)
        jobs = [self.pool.submit(launch.launch) for launch in self.launches]
        for job in jobs:
            job.result()
        merge(self.status_all.numpy().reshape(self.threads, dg.SIZE), main)
        wl = self.sim.walls
        for own, total in zip(zip(*self.loads), (wl.force, wl.torque, wl.work)) if self.merge_loads else ():
            sums = total.numpy()  # (a view: the CPU's arrays are host memory)
            for part in own:
                sums += part.numpy()
                part.zero_()
        return int(self.progress.numpy()[0])

    def advance(self, k: int) -> None:
        """k steps: kick-drift ... closing kick, with each rebuild's grid sort on the host in between."""
        opening, start_with_build = 1, 0
        while True:
            done = self._run(k, opening, start_with_build)
            if done == k:
                return
            self.sim.contacts.sort_grid(self.sim.state.positions, self.sim.status)
            status = self.sim.status.numpy()  # what the list build's first slot does on one thread
            status[dg.REBUILD] = 0
            status[dg.REBUILDS] += 1
            k -= done
            opening, start_with_build = 0, 1
