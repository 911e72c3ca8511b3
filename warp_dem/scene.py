"""Scene: what the user describes (spheres, planes, gravity), validated as it is added."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from . import checks as ck
from .materials import Material


def _per_sphere(name: str, value, n: int, width: int | None, default: float | None = None) -> np.ndarray:
    shape = (n,) if width is None else (n, width)
    if value is None:
        return np.full(shape, default, dtype=np.float64)
    a = ck.real_array(name, value)
    if a.ndim == 0 and width is None:
        a = np.full(shape, float(a))
    elif width is not None and a.shape == (width,):
        a = np.tile(a, (n, 1))
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return a


@dataclass(frozen=True)
class Plane:
    """An infinite rigid wall through ``point`` with unit ``normal`` pointing into the domain."""

    point: np.ndarray
    normal: np.ndarray
    material: Material | None


@dataclass
class Scene:
    """Spheres, planes and gravity [m/s^2]. Built up with ``add_spheres`` and ``add_plane``."""

    gravity: tuple = (0.0, 0.0, -9.81)
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    angular_velocities: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    material_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    materials: list = field(default_factory=list)
    planes: list = field(default_factory=list)

    def __post_init__(self):
        self.gravity = tuple(float(g) for g in ck.vec3("Scene: gravity", self.gravity))

    @property
    def num_spheres(self) -> int:
        return len(self.radii)

    def _material_id(self, material: Material) -> int:
        if not isinstance(material, Material):
            raise TypeError(f"material={material!r} must be a warp_dem.Material, not {type(material).__name__}")
        for k, m in enumerate(self.materials):
            if m == material:
                return k
        self.materials.append(material)
        return len(self.materials) - 1

    def add_spheres(self, positions, radii, material: Material, velocities=None, angular_velocities=None) -> range:
        """Add N spheres: positions (N,3) [m], radii (N,) or scalar [m] > 0, velocities (N,3) [m/s],
        angular_velocities (N,3) [rad/s]. Returns the range of the new sphere indices."""
        p = ck.real_array("add_spheres: positions", positions)
        if p.shape == (3,):
            p = p[None, :]
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
            raise ValueError(f"add_spheres: positions must have shape (N, 3) with N >= 1, got {p.shape}")
        n = p.shape[0]
        r = _per_sphere("add_spheres: radii", radii, n, None)
        bad = np.flatnonzero(~(r > 0.0))
        if bad.size:
            raise ValueError(f"add_spheres: radii[{bad[0]}]={r[bad[0]]} is out of range; allowed: > 0 m")
        v = _per_sphere("add_spheres: velocities", velocities, n, 3, 0.0)
        w = _per_sphere("add_spheres: angular_velocities", angular_velocities, n, 3, 0.0)
        mid = self._material_id(material)
        start = self.num_spheres
        self.positions = np.concatenate([self.positions, p])
        self.radii = np.concatenate([self.radii, r])
        self.velocities = np.concatenate([self.velocities, v])
        self.angular_velocities = np.concatenate([self.angular_velocities, w])
        self.material_index = np.concatenate([self.material_index, np.full(n, mid, dtype=np.int32)])
        return range(start, start + n)

    def add_plane(self, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), material: Material | None = None) -> int:
        """Add an infinite wall; ``normal`` points into the domain; ``material=None``: perfectly rigid,
        with the touching sphere's surface values (restitution, friction). Returns the plane index."""
        pt = ck.vec3("add_plane: point", point)
        nv = ck.vec3("add_plane: normal", normal, nonzero=True)
        if material is not None:
            self._material_id(material)
        self.planes.append(Plane(pt, nv / np.linalg.norm(nv), material))
        return len(self.planes) - 1

    def reordered(self, order: np.ndarray) -> "Scene":
        """A copy whose sphere k is this scene's sphere ``order[k]`` (same materials, planes, gravity)."""
        return dataclasses.replace(self, positions=self.positions[order], radii=self.radii[order],
                                   velocities=self.velocities[order],
                                   angular_velocities=self.angular_velocities[order],
                                   material_index=self.material_index[order], materials=list(self.materials),
                                   planes=list(self.planes))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box around all spheres [m]."""
        if self.num_spheres == 0:
            return np.zeros(3), np.zeros(3)
        r = self.radii[:, None]
        return (self.positions - r).min(0), (self.positions + r).max(0)
