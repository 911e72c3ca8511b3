"""State: the time-varying arrays of the particles."""

from __future__ import annotations

import numpy as np
import warp as wp

from .model import Model
from .scene import Scene


class State:
    """Positions, velocities, spins and orientations, plus the force accumulators.

    All arrays have length N and the model's precision (vec3 / quat of float32 or float64), in the
    simulation's internal particle order: internal particle k is the scene's sphere ``order[k]``.
    ``numpy(name)`` returns an array in the scene's order.
    """

    def __init__(self, model: Model, scene: Scene, order: np.ndarray, predicted: bool = False):
        self.order = np.asarray(order)  # (N,) scene index of each internal particle
        # (N,) int32: the id of the particle in each storage slot (ids: the scene's sphere indices). Every
        # array here and in the model is in storage order, an internal detail: Simulation.get speaks ids
        self.particle_id = wp.array(self.order.astype(np.int32), dtype=wp.int32, device=model.device)
        f = model.features
        np_s = np.float64 if f.scalar == wp.float64 else np.float32
        n, dev = model.num_particles, model.device
        self.positions = wp.array(scene.positions.astype(np_s), dtype=f.vec3, device=dev)  # m
        self.velocities = wp.array(scene.velocities.astype(np_s), dtype=f.vec3, device=dev)  # m/s
        self.angular_velocities = wp.array(scene.angular_velocities.astype(np_s), dtype=f.vec3, device=dev)  # rad/s
        q = np.zeros((n, 4), dtype=np_s)
        q[:, 3] = 1.0
        self.orientations = wp.array(q, dtype=f.quat, device=dev)  # unit quaternions (x, y, z, w)
        self.forces = wp.zeros(n, dtype=f.vec3, device=dev)  # N, contact forces (gravity is added when integrating)
        self.torques = wp.zeros(n, dtype=f.vec3, device=dev)  # N m
        # predicted full-step velocities the dashpots see ("verlet_predicted" only; length 1 otherwise)
        npred = n if predicted else 1
        self.velocities_predicted = wp.zeros(npred, dtype=f.vec3, device=dev)  # m/s
        self.angular_velocities_predicted = wp.zeros(npred, dtype=f.vec3, device=dev)  # rad/s

    def numpy(self, name: str) -> np.ndarray:
        """A NumPy copy of ``positions``, ``velocities``, ``angular_velocities``, ``orientations``,
        ``forces`` or ``torques``, row k for particle id k (as ``Simulation.get``)."""
        a = getattr(self, name).numpy()
        out = np.empty_like(a)
        out[self.order] = a
        return out

    def reorder(self, perm: np.ndarray) -> None:
        """Move every per-particle array so that new slot s holds old slot ``perm[s]`` (in place)."""
        arrays = [self.positions, self.velocities, self.angular_velocities, self.orientations, self.forces,
                  self.torques, self.particle_id]
        if len(self.velocities_predicted) == len(self.positions):
            arrays += [self.velocities_predicted, self.angular_velocities_predicted]
        for a in arrays:
            a.assign(np.ascontiguousarray(a.numpy()[perm]))
        self.order = self.order[perm]
