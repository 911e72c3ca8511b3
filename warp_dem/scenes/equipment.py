"""Meshes of common equipment, built in code: a drum's shell and a plate with a square orifice.

Shared by the examples (``examples/rotating_drum.py``, ``examples/silo_discharge.py``) and the drum
benchmark (``warp-dem bench --scene drum``).
"""

from __future__ import annotations

import numpy as np

from ..materials import Material
from ..scene import Scene
from ..walls import Motion


def drum_mesh(radius: float, length: float, sides: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """The shell of a cylinder about the y axis, centred on the origin: ``sides`` flat faces (two
    triangles each) between y = -length/2 and +length/2 (open ends: add end planes)."""
    a = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.c_[radius * np.cos(a), np.zeros(sides), radius * np.sin(a)]
    v = np.r_[ring + [0.0, -0.5 * length, 0.0], ring + [0.0, 0.5 * length, 0.0]]
    k = np.arange(sides)
    t = np.r_[np.c_[k, (k + 1) % sides, sides + k], np.c_[(k + 1) % sides, sides + (k + 1) % sides, sides + k]]
    return v, t


def plate_with_hole(half: float, hole: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A square plate [-half, half]^2 at height z with a centred square orifice of side ``hole``:
    8 triangles around the hole."""
    h = 0.5 * hole
    outer = [(-half, -half), (half, -half), (half, half), (-half, half)]
    inner = [(-h, -h), (h, -h), (h, h), (-h, h)]
    v = np.array([[x, y, z] for x, y in outer + inner])
    t = []
    for k in range(4):
        j = (k + 1) % 4
        t += [[k, j, 4 + j], [k, 4 + j, 4 + k]]
    return v, np.array(t)


def drum_scene(spheres: int = 1500, radius: float = 0.05, length: float = 0.02, sphere_radius: float = 1.5e-3,
               omega: float = 3.0, material: Material | None = None, seed: int = 1) -> Scene:
    """A drum of ``radius`` and ``length`` [m] turning at ``omega`` [rad/s] about y, end planes at rest,
    filled at random (a loose fill of its lower part) with ``spheres`` spheres that settle as it turns."""
    mat = material or Material(density=2500.0, youngs_modulus=5e6, poisson_ratio=0.3, restitution=0.5,
                               friction=0.5, rolling_friction=0.05)
    s = Scene(gravity=(0.0, 0.0, -9.81))
    s.add_mesh(*drum_mesh(radius, length), material=mat, motion=Motion(angular_velocity=(0.0, omega, 0.0)),
               name="drum")
    s.add_plane((0.0, -0.5 * length, 0.0), (0.0, 1.0, 0.0), material=mat)
    s.add_plane((0.0, 0.5 * length, 0.0), (0.0, -1.0, 0.0), material=mat)
    box = 0.7 * radius
    s.add_box_fill((-box, -0.5 * length, -box), (box, 0.5 * length, box), mat, radii=sphere_radius, count=spheres,
                   seed=seed)
    return s
