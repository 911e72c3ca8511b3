"""Model: the immutable Warp arrays built once from a Scene (radii, masses, pair tables, walls),
and the Features that decide which physics the kernels are compiled with."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from .materials import pair_constants
from .scene import Scene

#: per-pair constants packed as one vector: E* [Pa], G* [Pa], damping [-], mu_s, mu_k, mu_r
PAIR_WIDTH = 6
pair_vec_f = wp.types.vector(PAIR_WIDTH, wp.float32)
pair_vec_d = wp.types.vector(PAIR_WIDTH, wp.float64)


@dataclass(frozen=True)
class Features:
    """What the kernels are specialised to; physics a scene does not use is not compiled in."""

    scalar: type  # wp.float32 or wp.float64
    friction: bool  # some pair has mu > 0: tangential springs and torques
    walls: bool  # the scene has planes
    damping: str  # "restitution" or "viscous"
    rolling: str = ""  # "", "cdt" or "epsd2": rolling resistance, compiled in only when some mu_r > 0
    integrator: str = "verlet"  # "verlet", "euler" (symplectic) or "verlet_predicted"
    single_material: bool = False  # one pair-constant row for every contact: no per-pair lookups

    @property
    def predicted(self) -> bool:
        """Dashpots see a predicted full-step velocity v_(n+1/2) + dt/2 a_n instead of v_(n+1/2)."""
        return self.integrator == "verlet_predicted"

    @property
    def rotation(self) -> bool:
        """Something can exert a torque, so spins must be integrated."""
        return self.friction or bool(self.rolling)

    @property
    def rolling_history(self) -> bool:
        return self.rolling == "epsd2"

    @property
    def vec3(self):
        return wp.vec3d if self.scalar == wp.float64 else wp.vec3

    @property
    def quat(self):
        return wp.quatd if self.scalar == wp.float64 else wp.quat

    @property
    def pair_vec(self):
        return pair_vec_d if self.scalar == wp.float64 else pair_vec_f


class Model:
    """Static arrays of a simulation (shapes, dtypes and units stated where they are made)."""

    def __init__(self, scene: Scene, precision: str = "float32", damping: str = "restitution", device="cpu",
                 rolling: str = "epsd2", integrator: str = "verlet", specialize: bool = True):
        if precision not in ("float32", "float64"):
            raise ValueError(f"precision={precision!r}; allowed: 'float32', 'float64'")
        if scene.num_spheres == 0:
            raise ValueError("scene has no spheres; add some with Scene.add_spheres")
        scalar = wp.float64 if precision == "float64" else wp.float32
        np_scalar = np.float64 if precision == "float64" else np.float32
        mats = scene.materials
        nm, npl = len(mats), len(scene.planes)
        pairs = [[pair_constants(a, b, damping) for b in mats] for a in mats]
        walls = [[pair_constants(a, p.material, damping) for p in scene.planes] for a in mats]

        def pack(c):
            return [c.youngs, c.shear, c.damping, c.static_friction, c.friction, c.rolling_friction]

        self.pairs, self.wall_pairs = pairs, walls
        friction = any(c.static_friction > 0 for row in pairs + walls for c in row)
        rolls = any(c.rolling_friction > 0 for row in pairs + walls for c in row)
        if specialize:  # compile only the physics the scene uses
            self.features = Features(scalar=scalar, friction=friction, walls=npl > 0, damping=damping,
                                     rolling=rolling if rolls else "", integrator=integrator,
                                     single_material=nm == 1)
        else:  # the general kernels, for measuring what the specialisation saves
            self.features = Features(scalar=scalar, friction=True, walls=True, damping=damping, rolling=rolling,
                                     integrator=integrator, single_material=False)
        self.device = device
        self.num_particles = scene.num_spheres
        self.num_materials = nm
        self.num_planes = npl

        r = scene.radii
        rho = np.array([m.density for m in mats])[scene.material_index]
        mass = 4.0 / 3.0 * np.pi * r**3 * rho
        inertia = 0.4 * mass * r**2  # solid sphere, I = 2/5 m R^2
        self.radius_min, self.radius_max = float(r.min()), float(r.max())
        self.mass_np, self.radius_np = mass, r.copy()
        vec3, pv = self.features.vec3, self.features.pair_vec

        def arr(a, dtype):
            return wp.array(np.asarray(a, dtype=np_scalar if dtype in (scalar, vec3, pv) else None),
                            dtype=dtype, device=device)

        self.particle_radius = arr(r, scalar)  # (N,) m
        self.particle_mass = arr(mass, scalar)  # (N,) kg
        self.particle_inv_mass = arr(1.0 / mass, scalar)  # (N,) 1/kg
        self.particle_inv_inertia = arr(1.0 / inertia, scalar)  # (N,) 1/(kg m^2)
        self.particle_material = wp.array(scene.material_index.astype(np.int32), dtype=wp.int32, device=device)  # (N,)
        self.pair_constants = arr(np.array([pack(c) for row in pairs for c in row]).reshape(nm * nm, PAIR_WIDTH), pv)  # (M*M,)
        wall_rows = [pack(c) for row in walls for c in row] or [[0.0] * PAIR_WIDTH]
        self.wall_constants = arr(np.array(wall_rows).reshape(-1, PAIR_WIDTH), pv)  # (M*P,) or (1,) without walls
        pts = np.array([p.point for p in scene.planes]).reshape(-1, 3) if npl else np.zeros((1, 3))
        nrm = np.array([p.normal for p in scene.planes]).reshape(-1, 3) if npl else np.zeros((1, 3))
        self.plane_point = arr(pts, vec3)  # (P,) m
        self.plane_normal = arr(nrm, vec3)  # (P,) unit
        self.gravity = vec3(*scene.gravity)  # m/s^2
