"""The pour benchmark: monodisperse spheres settling from a jittered lattice into an open box.

Radius 1 mm, density 2500 kg/m^3, E = 5e6 Pa, nu = 0.3, e = 0.5, mu = 0.5, no rolling resistance, one
material for spheres and walls. Cell centres at (index + 0.5) x 2.4 mm on an nx x ny x nz lattice
(index order x, y, z with z fastest: ``np.indices((nx, ny, nz)).reshape(3, -1).T``), each coordinate
jittered by U(-0.1, 0.1) mm from ``numpy.random.default_rng(12345)``, all at rest. Walls: floor z = 0
and planes x = 0, x = nx x 2.4 mm, y = 0, y = ny x 2.4 mm; open top. Gravity 9.81 m/s^2 along -z.
dt = 2.4e-5 s (about 20 % of the Rayleigh time); 15,000 steps settle the bed.
"""

import math

import numpy as np

from ..materials import Material
from ..scene import Scene

POUR_MATERIAL = Material(density=2500.0, youngs_modulus=5.0e6, poisson_ratio=0.3, restitution=0.5, friction=0.5)
POUR_RADIUS = 1.0e-3
POUR_SPACING = 2.4e-3
POUR_DT = 2.4e-5
POUR_STEPS = 15_000
#: the benchmark's lattices by particle count
POUR_LATTICES = {1_000: (10, 10, 10), 10_000: (20, 20, 25), 50_000: (50, 50, 20), 100_000: (100, 100, 10),
                 1_000_000: (100, 100, 100)}


def pour_lattice(particles: int) -> tuple[int, int, int]:
    """The benchmark lattice for ``particles``; other counts get a square 25-layer lattice."""
    if particles in POUR_LATTICES:
        return POUR_LATTICES[particles]
    if particles < 1:
        raise ValueError(f"particles={particles} is out of range; allowed: >= 1")
    side = max(1, math.ceil(math.sqrt(particles / 25)))
    return side, side, math.ceil(particles / side**2)


def pour_scene(nx: int, ny: int, nz: int, material: Material = POUR_MATERIAL) -> Scene:
    idx = np.indices((nx, ny, nz)).reshape(3, -1).T
    rng = np.random.default_rng(12345)
    pos = (idx + 0.5) * POUR_SPACING + rng.uniform(-1e-4, 1e-4, idx.shape)
    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(pos, POUR_RADIUS, material)
    lx, ly = nx * POUR_SPACING, ny * POUR_SPACING
    for point, normal in [((0, 0, 0), (0, 0, 1)), ((0, 0, 0), (1, 0, 0)), ((lx, 0, 0), (-1, 0, 0)),
                          ((0, 0, 0), (0, 1, 0)), ((0, ly, 0), (0, -1, 0))]:
        scene.add_plane(point, normal, material)
    return scene


GAS_MATERIAL = Material(density=2500.0, youngs_modulus=5.0e6, poisson_ratio=0.3, restitution=1.0, friction=0.0)
BENCH_SCENES = ("pour", "gas", "cluster", "drum")


def benchmark_scene(name: str, nx: int, ny: int, nz: int) -> Scene:
    """The pour, or a variant that needs less physics (for measuring what specialisation saves):
    "gas": elastic frictionless spheres (no tangential history, no spin) with random velocities
    (sigma 0.1 m/s, seed 12345) in a closed box, no gravity; "cluster": the pour's frictional spheres
    with no walls and no gravity, all moving towards the lattice centre at 0.1 m/s; "drum": the pour's
    spheres and material (with rolling resistance 0.05) in a rotating drum (a 64-sided mesh shell, length
    20 mm, radius sized for a loose fill of a third of it, 3 rad/s), end plates at rest."""
    if name == "pour":
        return pour_scene(nx, ny, nz)
    if name == "drum":
        from ..scenes.equipment import drum_scene

        n = nx * ny * nz
        radius = max(math.sqrt(n * 4.0 / 3.0 * math.pi * POUR_RADIUS**3 / (0.2 * 1.96 * 0.02)), 0.01)
        mat = Material(density=2500.0, youngs_modulus=5.0e6, poisson_ratio=0.3, restitution=0.5, friction=0.5,
                       rolling_friction=0.05)
        return drum_scene(spheres=n, radius=radius, length=0.02, sphere_radius=POUR_RADIUS, material=mat)
    if name not in BENCH_SCENES:
        raise ValueError(f"scene={name!r}; allowed: {BENCH_SCENES}")
    base = pour_scene(nx, ny, nz)
    rng = np.random.default_rng(12345)
    scene = Scene(gravity=(0.0, 0.0, 0.0))
    if name == "gas":
        scene.add_spheres(base.positions, POUR_RADIUS, GAS_MATERIAL, velocities=rng.normal(0.0, 0.1, base.positions.shape))
        top = nz * POUR_SPACING
        for p in base.planes:
            scene.add_plane(p.point, p.normal)
        scene.add_plane((0.0, 0.0, top), (0.0, 0.0, -1.0))
    else:
        d = base.positions.mean(0) - base.positions
        v = 0.1 * d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]
        scene.add_spheres(base.positions, POUR_RADIUS, POUR_MATERIAL, velocities=v)
    return scene
