"""Simulation: builds the model, state and contacts from a scene, compiles kernels specialised to
the scene, and advances it. ``step`` reads as the algorithm:

    kick(dt/2) + drift(dt)  ->  [rebuild neighbour list if someone moved > skin/2]  ->  contact forces
    -> kick(dt/2)            (closing and opening half kicks of consecutive steps are fused)
"""

from __future__ import annotations

import time as _time

import numpy as np
import warp as wp

from . import diagnostics as dg
from .contacts import Contacts
from .integrate import make_integrate_kernel
from .model import Model
from .physics.forces import make_force_kernel
from .scene import Scene
from .state import State
from .timestep import automatic_dt, expected_impact_speed


class Simulation:
    """A running DEM simulation of a ``Scene``.

    dt: time step [s]; None picks min(0.2 t_R, t_H/20) (see ``timestep.automatic_dt``).
    precision: "float32" or "float64" for the state and the contact history.
    rolling: rolling-resistance model when some material has rolling_friction > 0: "epsd2" (elastic-plastic
        spring, holds a sphere at rest) or "cdt" (constant directional torque); see physics/rolling.py.
    damping: "restitution" (Tsuji form, e independent of impact speed) or "viscous" (the seed
        paper's constant coefficient, tuned to give e at ``damping_reference_speed``, default the
        fastest expected impact speed).
    skin: neighbour-list skin [m] (default 0.2 x the largest radius); max_neighbors: slots per particle
        (default 12 for equal spheres, more for polydisperse); max_overlap: stop when an overlap exceeds
        this fraction of the smaller radius; check_every: steps between host-side checks.
    """

    def __init__(self, scene: Scene, dt: float | None = None, device: str = "cpu", precision: str = "float32",
                 damping: str = "restitution", skin: float | None = None, max_neighbors: int | None = None,
                 max_overlap: float = 0.25, damping_reference_speed: float | None = None,
                 check_every: int = 500, use_graph: bool = True, rolling: str = "epsd2"):
        if rolling not in ("cdt", "epsd2"):
            raise ValueError(f"rolling={rolling!r}; allowed: 'cdt', 'epsd2'")
        if damping not in ("restitution", "viscous"):
            raise ValueError(f"damping={damping!r}; allowed: 'restitution', 'viscous'")
        for name, val, ok, rng in [
            ("dt", dt, dt is None or (np.isfinite(dt) and dt > 0), "> 0 s, or None for automatic"),
            ("skin", skin, skin is None or (np.isfinite(skin) and skin >= 0), ">= 0 m, or None"),
            ("max_neighbors", max_neighbors, max_neighbors is None or max_neighbors >= 1, ">= 1, or None"),
            ("max_overlap", max_overlap, 0 < max_overlap <= 1, "0 < max_overlap <= 1"),
            ("check_every", check_every, check_every >= 1, ">= 1"),
            ("damping_reference_speed", damping_reference_speed,
             damping_reference_speed is None or damping_reference_speed > 0, "> 0 m/s, or None"),
        ]:
            if not ok:
                raise ValueError(f"Simulation: {name}={val!r} is out of range; allowed: {rng}")
        wp.init()
        self.device = wp.get_device(device)
        self.scene = scene
        self.model = Model(scene, precision, damping, self.device, rolling)
        self.state = State(self.model, scene)
        m, f = self.model, self.model.features
        auto_dt, self.rayleigh_time = automatic_dt(m, scene)
        self.dt = float(dt) if dt is not None else auto_dt
        ratio = m.radius_max / m.radius_min
        self.skin = 0.2 * m.radius_max if skin is None else float(skin)
        if max_neighbors is None:
            max_neighbors = 12 if ratio < 1.05 else int(min(12 * np.ceil(ratio) ** 2, 256))
        self.contacts = Contacts(m, self.skin, max_neighbors)
        self.contacts.size_grid(scene.positions)
        self.max_overlap = float(max_overlap)
        self.check_every = int(check_every)
        v_ref = damping_reference_speed or max(expected_impact_speed(scene), 1e-3)
        self.damping_reference_speed = float(v_ref)
        self.time = 0.0
        self.steps = 0
        status = np.zeros(dg.SIZE, dtype=np.int32)
        status[dg.ERROR_STEP] = dg.NO_STEP
        self.status = wp.array(status, dtype=wp.int32, device=self.device)

        s = f.scalar
        self._integrate = make_integrate_kernel(s, rotation=f.rotation)
        self._forces = make_force_kernel(f)
        st, c = self.state, self.contacts
        self._force_args = [m.particle_radius, m.particle_mass, m.particle_material, m.pair_constants,
                            m.num_materials, m.plane_point, m.plane_normal, m.wall_constants, m.num_planes,
                            s(v_ref), s(self.dt), s(self.max_overlap), st.positions, st.velocities,
                            st.angular_velocities, c.neighbor_count, c.neighbor_partner, c.capacity,
                            c.contact_history, c.wall_history, c.contact_rolling, c.wall_rolling,
                            st.forces, st.torques, self.status]
        half_skin_sq = s((0.5 * self.skin) ** 2)

        def integrate_args(kick, drift):
            return [m.particle_inv_mass, m.particle_inv_inertia, m.gravity, s(kick), s(drift), half_skin_sq,
                    c.position_at_build, st.forces, st.torques, st.positions, st.velocities,
                    st.angular_velocities, st.orientations, self.status]

        self._open_args = integrate_args(0.5 * self.dt, self.dt)
        self._mid_args = integrate_args(self.dt, self.dt)
        self._close_args = integrate_args(0.5 * self.dt, 0.0)
        # initial neighbour list and forces at t = 0
        self.contacts.rebuild(st.positions, self.status)
        self._launch_forces()
        self._check()
        self._graphs = None
        if use_graph:
            self._graphs = self._capture()

    # --- the algorithm -------------------------------------------------------------------------
    def _launch_forces(self):
        wp.launch(self._forces, dim=self.model.num_particles, inputs=self._force_args, device=self.device)

    def _rebuild(self):
        self.contacts.rebuild(self.state.positions, self.status)

    def _substep(self, integrate_args):
        wp.launch(self._integrate, dim=self.model.num_particles, inputs=integrate_args, device=self.device)
        wp.capture_if(self.status, on_true=self._rebuild)  # status[0] = REBUILD, set on the device
        self._launch_forces()

    def _close(self):
        wp.launch(self._integrate, dim=self.model.num_particles, inputs=self._close_args, device=self.device)

    def _capture(self):
        """Capture open, middle, a block of middle steps, and close as graphs (no allocation inside)."""
        graphs = {}
        for name, body in [("open", lambda: self._substep(self._open_args)),
                           ("mid", lambda: self._substep(self._mid_args)),
                           ("block", lambda: [self._substep(self._mid_args) for _ in range(self._BLOCK)]),
                           ("close", self._close)]:
            with wp.ScopedCapture(device=self.device) as cap:
                body()
            graphs[name] = cap.graph
        return graphs

    _BLOCK = 16

    def step(self, steps: int = 1) -> None:
        """Advance ``steps`` time steps; checks for blow-ups and overflow every ``check_every`` steps."""
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps={steps!r} must be a non-negative integer")
        left = int(steps)
        while left > 0:
            k = min(left, self.check_every)
            self._advance(k)
            left -= k
            self.steps += k
            self.time = self.steps * self.dt
            self._check()

    def _advance(self, k: int) -> None:
        g = self._graphs
        if g is None:
            self._substep(self._open_args)
            for _ in range(k - 1):
                self._substep(self._mid_args)
            self._close()
            return
        wp.capture_launch(g["open"])
        blocks, rest = divmod(k - 1, self._BLOCK)
        for _ in range(blocks):
            wp.capture_launch(g["block"])
        for _ in range(rest):
            wp.capture_launch(g["mid"])
        wp.capture_launch(g["close"])

    def _check(self) -> None:
        dg.check(self.status.numpy(), self.contacts.capacity, self.dt, self.rayleigh_time, self.max_overlap)

    # --- reporting -----------------------------------------------------------------------------
    @property
    def rebuilds(self) -> int:
        """Neighbour-list builds so far (the initial build included)."""
        return int(self.status.numpy()[dg.REBUILDS])

    def kinetic_energy(self) -> float:
        st = self.state
        return dg.kinetic_energy(self.model.mass_np, self.model.radius_np, st.velocities.numpy().astype(float),
                                 st.angular_velocities.numpy().astype(float))

    def memory_bytes(self) -> int:
        """Bytes held on the device by the state, model and contacts."""
        arrays = [v for obj in (self.state, self.model) for v in vars(obj).values() if isinstance(v, wp.array)]
        return sum(a.capacity for a in arrays) + self.contacts.memory_bytes() + self.status.capacity

    def run(self, duration: float, callback=None, frames: int = 0):
        """Advance by ``duration`` seconds; with ``frames`` > 0 call ``callback(sim)`` after each of
        ``frames`` equal chunks (and once at t = 0). Returns wall seconds."""
        total = int(round(duration / self.dt))
        t0 = _time.perf_counter()
        if frames and callback:
            callback(self)
            done = 0
            for k in range(1, frames + 1):
                target = round(total * k / frames)
                self.step(target - done)
                done = target
                callback(self)
        else:
            self.step(total)
        return _time.perf_counter() - t0
