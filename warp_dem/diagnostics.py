"""Run-time detectors and the device status word they write into.

The kernels record problems in a small int32 status array on the device; the host reads it once per
checked block of steps (never every step), and ``check`` turns it into an error that names the
particle, the step and the likely cause.
"""

import functools

import numpy as np
import warp as wp

REBUILD = 0  # 1: some particle moved more than skin/2, the neighbour list must be rebuilt
REBUILDS = 1  # number of neighbour-list builds so far
OVERFLOW_COUNT = 2  # largest candidate count seen beyond the capacity
OVERFLOW_PARTICLE = 3  # 1 + a particle whose slots overflowed
NONFINITE_PARTICLE = 4  # 1 + a particle whose position or velocity is NaN or infinite
OVERLAP_PARTICLE = 5  # 1 + a particle whose overlap exceeds the allowed fraction of its radius
WALL_PARTICLE = 6  # 1 + a particle whose centre went through a wall
ERROR_STEP = 7  # step counter when the first error was recorded (NO_STEP while none)
STEP = 8  # steps taken (a device counter, written by one thread)
GRID_ORDER = 9  # 1: the hash grid's sorted order disagrees with contacts' cell index (neighbours could be missed)
SIZE = 10
NO_STEP = 2**31 - 1


class SimulationError(RuntimeError):
    """A run stopped because it blew up or a fixed capacity overflowed."""


def check(status: np.ndarray, capacity: int, dt: float, rayleigh_time: float, max_overlap: float,
          order: np.ndarray) -> None:
    """Raise ``SimulationError`` with a diagnostic if the status word reports a problem. Every flagged
    condition is listed (the first in time is not known per condition: the step is the first of any);
    each names one particle that raised it (the highest internal index), by its scene index
    ``order[k]``."""
    hint = (f"likely cause: dt={dt:.3g} s is too large for the contact stiffness (Rayleigh time "
            f"{rayleigh_time:.3g} s; dt/t_R={dt / rayleigh_time:.3g}) or impacts are faster than the "
            "time step resolves; lower dt")
    found = []
    if status[OVERLAP_PARTICLE]:
        found.append(f"particle {order[status[OVERLAP_PARTICLE] - 1]} overlaps a neighbour or wall by more than "
                     f"{max_overlap:.3g} of the smaller radius")
    if status[WALL_PARTICLE]:
        found.append(f"particle {order[status[WALL_PARTICLE] - 1]} passed through a wall")
    if status[NONFINITE_PARTICLE]:
        found.append(f"particle {order[status[NONFINITE_PARTICLE] - 1]} has a non-finite position or velocity")
    if found:
        raise SimulationError(f"at step {int(status[ERROR_STEP])}: " + "; ".join(found) + f"; {hint}")
    if status[GRID_ORDER]:
        raise SimulationError("internal error: the wp.HashGrid sorted its points in an order that "
                              "warp_dem.contacts' cell index does not reproduce (has Warp's cell hash changed?); "
                              "the neighbour lists may miss pairs")
    if status[OVERFLOW_COUNT] > capacity:
        raise SimulationError(f"neighbour capacity exceeded: particle {order[status[OVERFLOW_PARTICLE] - 1]} has "
                              f"{status[OVERFLOW_COUNT]} candidate neighbours but max_neighbors={capacity}; "
                              f"raise Simulation(..., max_neighbors=) to at least {status[OVERFLOW_COUNT]}")


@functools.cache
def make_energy_kernel(scalar):
    """Kinetic (translation + spin) plus gravitational energy, summed in float64 on the device."""
    vec3 = wp.vec3d if scalar == wp.float64 else wp.vec3

    @wp.kernel(module="unique")
    def mechanical_energy(
        particle_mass: wp.array(dtype=scalar),  # (N,) kg
        particle_inv_inertia: wp.array(dtype=scalar),  # (N,) 1/(kg m^2)
        gravity: vec3,  # m/s^2
        positions: wp.array(dtype=vec3),
        velocities: wp.array(dtype=vec3),
        angular_velocities: wp.array(dtype=vec3),
        energy: wp.array(dtype=wp.float64),  # (1,) J, accumulated
    ):
        i = wp.tid()
        m = wp.float64(particle_mass[i])
        v = velocities[i]
        w = angular_velocities[i]
        ke = wp.float64(0.5) * m * wp.float64(wp.dot(v, v))
        ke += wp.float64(0.5) * wp.float64(wp.dot(w, w)) / wp.float64(particle_inv_inertia[i])
        wp.atomic_add(energy, 0, ke - m * wp.float64(wp.dot(gravity, positions[i])))

    return mechanical_energy


def elastic_energy(x: np.ndarray, radius: np.ndarray, pairs: np.ndarray, youngs: np.ndarray, planes,
                   wall_youngs) -> float:
    """Hertz normal energy W = 8/15 E* sqrt(R*) delta^(5/2) [J] (physics-reference §2) of the touching
    ``pairs`` (P,2) with E* ``youngs`` (P,), and of spheres touching ``planes`` [(point, normal)] with
    E* ``wall_youngs`` (N, planes)."""
    w = 0.0
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = radius[i] + radius[j] - np.linalg.norm(x[i] - x[j], axis=1)
        r = radius[i] * radius[j] / (radius[i] + radius[j])
        w += float(np.sum(8.0 / 15.0 * youngs * np.sqrt(r) * np.clip(d, 0.0, None) ** 2.5))
    for k, (p, n) in enumerate(planes):
        d = np.clip(radius - (x - p) @ n, 0.0, None)
        w += float(np.sum(8.0 / 15.0 * wall_youngs[:, k] * np.sqrt(radius) * d**2.5))
    return w


def kinetic_energy(mass: np.ndarray, radius: np.ndarray, v: np.ndarray, w: np.ndarray) -> float:
    """Translational plus rotational kinetic energy [J] of solid spheres."""
    inertia = 0.4 * mass * radius**2
    return float(0.5 * np.sum(mass * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * np.sum(w * w, 1)))
