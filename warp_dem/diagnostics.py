"""Run-time detectors and the device status word they write into.

The kernels record problems in a small int32 status array on the device; the host reads it once per
checked block of steps (never every step), and ``check`` turns it into an error that names the
particle, the step and the likely cause.
"""

from __future__ import annotations

import numpy as np

REBUILD = 0  # 1: some particle moved more than skin/2, the neighbour list must be rebuilt
REBUILDS = 1  # number of neighbour-list builds so far
OVERFLOW_COUNT = 2  # largest candidate count seen beyond the capacity
OVERFLOW_PARTICLE = 3  # 1 + a particle whose slots overflowed
NONFINITE_PARTICLE = 4  # 1 + a particle whose position or velocity is NaN or infinite
OVERLAP_PARTICLE = 5  # 1 + a particle whose overlap exceeds the allowed fraction of its radius
WALL_PARTICLE = 6  # 1 + a particle whose centre went through a wall
ERROR_STEP = 7  # step counter when the first error was recorded (NO_STEP while none)
STEP = 8  # steps taken (a device counter, written by one thread)
SIZE = 9
NO_STEP = 2**31 - 1


class SimulationError(RuntimeError):
    """A run stopped because it blew up or a fixed capacity overflowed."""


def check(status: np.ndarray, capacity: int, dt: float, rayleigh_time: float, max_overlap: float) -> None:
    """Raise ``SimulationError`` with a diagnostic if the status word reports a problem."""
    step = int(status[ERROR_STEP])
    hint = (f"likely cause: dt={dt:.3g} s is too large for the contact stiffness (Rayleigh time "
            f"{rayleigh_time:.3g} s; dt/t_R={dt / rayleigh_time:.3g}) or impacts are faster than the "
            "time step resolves; lower dt")
    if status[NONFINITE_PARTICLE]:
        raise SimulationError(f"particle {status[NONFINITE_PARTICLE] - 1} has a non-finite position or "
                              f"velocity at step {step}; {hint}")
    if status[OVERLAP_PARTICLE]:
        raise SimulationError(f"particle {status[OVERLAP_PARTICLE] - 1} overlaps a neighbour by more than "
                              f"{max_overlap:.3g} of the smaller radius at step {step}; {hint}")
    if status[WALL_PARTICLE]:
        raise SimulationError(f"particle {status[WALL_PARTICLE] - 1} passed through a wall at step {step}; {hint}")
    if status[OVERFLOW_COUNT] > capacity:
        raise SimulationError(f"neighbour capacity exceeded: particle {status[OVERFLOW_PARTICLE] - 1} has "
                              f"{status[OVERFLOW_COUNT]} candidate neighbours but max_neighbors={capacity}; "
                              f"raise Simulation(..., max_neighbors=) to at least {status[OVERFLOW_COUNT]}")


def kinetic_energy(mass: np.ndarray, radius: np.ndarray, v: np.ndarray, w: np.ndarray) -> float:
    """Translational plus rotational kinetic energy [J] of solid spheres."""
    inertia = 0.4 * mass * radius**2
    return float(0.5 * np.sum(mass * np.sum(v * v, 1)) + 0.5 * np.sum(inertia * np.sum(w * w, 1)))
