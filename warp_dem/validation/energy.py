"""Energy audit of an elastic, frictionless granular gas in a closed box (physics-reference §2, §6).

``closed_box`` returns ``(rows, curves)`` like the other validation cases (see ``kinematics.result_row``).

With e = 1 and mu = 0 the contact forces derive from the Hertz potential, so the total energy
    E = sum 1/2 m v^2 + sum_contacts W_n,   W_n = (8/15) E* sqrt(R*) delta^(5/2)
(sphere pairs: E* = E/(2(1 - nu^2)), R* = R/2; sphere on a rigid wall: E* = E/(1 - nu^2), R* = R)
is conserved up to the integrator's error. E is computed on the host with numpy from the positions
and velocities, which ``Simulation.step`` returns synchronised (velocity Verlet, closing half kick).
The figure of merit is max_t |E(t) - E0| / E0 over samples taken every ~t_c/4, so every contact is
seen in flight at least once; the same samples count contact starts (a pair or sphere-wall overlap
that was absent at the previous sample), which gives the collisions per particle achieved.

t_c is the elastic Hertz contact time of a sphere pair at the typical relative speed, taken as the rms
relative speed of two spheres, v_typ = sqrt(2 <|v|^2>) (physics-reference §2). Pass criteria (§6):
|dE/E| < 1e-3 at dt = t_c/20 and < 1e-4 at dt = t_c/50.
"""

from __future__ import annotations

import math

import numpy as np

from ..timestep import hertz_time  # t_c = 2.86827 (m*^2/(R* E*^2 v))^(1/5) (physics-reference §2)
from .kinematics import result_row

# the gas: R = 1 mm spheres, rho = 2500 kg/m^3, E = 1 GPa, nu = 0.25, e = 1, mu = 0, per-component speed
# sigma = 1 m/s, solid fraction 0.3. At v_typ = sqrt(6) m/s the pair overlap peaks at 2.3 % of R.
RADIUS = 1e-3
DENSITY = 2500.0
YOUNGS = 1e9
POISSON = 0.25
SIGMA = 1.0
SOLID_FRACTION = 0.3


def _chi(solid_fraction: float) -> float:
    """Carnahan-Starling contact value of the pair correlation, (1 - phi/2)/(1 - phi)^3."""
    return (1.0 - 0.5 * solid_fraction) / (1.0 - solid_fraction) ** 3


def enskog_collision_rate(solid_fraction: float, sigma: float, diameter: float) -> float:
    """Sphere-sphere collisions per particle per second in an elastic hard-sphere gas (Enskog):
    24 phi chi sigma / (sqrt(pi) d)."""
    return 24.0 * solid_fraction * _chi(solid_fraction) * sigma / (math.sqrt(math.pi) * diameter)


def wall_collision_rate(n: int, side: float, radius: float, solid_fraction: float, sigma: float) -> float:
    """Sphere-wall collisions per particle per second in the cube: flux n_w sigma/sqrt(2 pi) on 6 L^2,
    with the hard-sphere contact density at a wall n_w = n_c (1 + 4 phi chi) (pressure / kT) and
    n_c = N/(L - 2R)^3 the density of centres in the volume they can reach."""
    n_wall = n / (side - 2.0 * radius) ** 3 * (1.0 + 4.0 * solid_fraction * _chi(solid_fraction))
    return 6.0 * side**2 * n_wall * sigma / math.sqrt(2.0 * math.pi) / n


def box_gas(n: int, seed: int = 1, radius: float = RADIUS, solid_fraction: float = SOLID_FRACTION,
            sigma: float = SIGMA):
    """n spheres on random sites of a simple cubic lattice filling a cube of side L (solid fraction
    ``solid_fraction``), Maxwellian velocities (per-component std ``sigma``, zero mean). Returns
    (positions, velocities, L)."""
    side = (n * 4.0 / 3.0 * math.pi * radius**3 / solid_fraction) ** (1.0 / 3.0)
    k = int(math.ceil(n ** (1.0 / 3.0)))
    spacing = side / k
    if spacing <= 2.0 * radius * 1.01:
        raise ValueError("solid fraction too high for the starting lattice")
    rng = np.random.default_rng(seed)
    g = (np.arange(k) + 0.5) * spacing
    sites = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = sites[rng.choice(len(sites), n, replace=False)]
    vel = rng.normal(0.0, sigma, (n, 3))
    vel -= vel.mean(0)
    vel *= sigma * math.sqrt(3.0) / math.sqrt(np.mean(np.sum(vel**2, 1)))  # rms speed exactly sqrt(3) sigma
    return pos, vel, side


class _Audit:
    """Host-side energy and contact bookkeeping for equal spheres in the box [0, L]^3."""

    def __init__(self, n: int, radius: float, mass: float, side: float, youngs: float, poisson: float):
        self.n, self.r, self.m, self.side = n, radius, mass, side
        self.i, self.j = np.triu_indices(n, 1)
        e_pair = youngs / (2.0 * (1.0 - poisson**2))
        e_wall = youngs / (1.0 - poisson**2)
        self.c_pair = 8.0 / 15.0 * e_pair * math.sqrt(radius / 2.0)
        self.c_wall = 8.0 / 15.0 * e_wall * math.sqrt(radius)
        self.pairs_in = np.zeros(0, dtype=np.int64)
        self.walls_in = np.zeros((n, 6), dtype=bool)
        self.pair_starts = 0
        self.wall_starts = 0

    def __call__(self, x: np.ndarray, v: np.ndarray) -> tuple[float, float]:
        """Total energy and the elastic part; counts contact starts since the last call."""
        d = x[self.j] - x[self.i]
        ov = 2.0 * self.r - np.sqrt(np.einsum("ij,ij->i", d, d))
        touching = ov > 0.0
        w_pair = self.c_pair * np.sum(ov[touching] ** 2.5)
        ow = np.concatenate([self.r - x, self.r - (self.side - x)], axis=1)  # planes x=0.., x=L..
        wall = ow > 0.0
        w_wall = self.c_wall * np.sum(ow[wall] ** 2.5)
        now = np.flatnonzero(touching)
        self.pair_starts += int(np.setdiff1d(now, self.pairs_in, assume_unique=True).size)
        self.wall_starts += int(np.count_nonzero(wall & ~self.walls_in))
        self.pairs_in, self.walls_in = now, wall
        kinetic = 0.5 * self.m * float(np.sum(v * v))
        return kinetic + w_pair + w_wall, w_pair + w_wall


def _run_box(pos, vel, side, dt, steps, every, precision):
    import warp_dem as wd

    mat = wd.Material(DENSITY, YOUNGS, POISSON, 1.0, 0.0)
    scene = wd.Scene(gravity=(0.0, 0.0, 0.0))
    scene.add_spheres(pos, RADIUS, mat, velocities=vel)
    for axis in range(3):
        e = np.eye(3)[axis]
        scene.add_plane(np.zeros(3), e, None)
        scene.add_plane(side * e, -e, None)
    sim = wd.Simulation(scene, dt=dt, precision=precision)
    audit = _Audit(len(pos), RADIUS, float(sim.model.mass_np[0]), side, YOUNGS, POISSON)
    ts, es, ws = [], [], []

    def sample():
        e, w = audit(sim.get("positions").astype(np.float64), sim.get("velocities").astype(np.float64))
        ts.append(sim.time)
        es.append(e)
        ws.append(w)

    sample()
    done = 0
    while done < steps:
        k = min(every, steps - done)
        sim.step(k)
        done += k
        sample()
    return np.array(ts), np.array(es), np.array(ws), audit.pair_starts, audit.wall_starts


def closed_box(precision: str = "float64", quick: bool = False, n: int | None = None,
               collisions: float | None = None, fractions=(20, 50), seed: int = 1):
    """500 elastic frictionless spheres (quick: 100) in a closed box of six rigid planes, no gravity,
    Maxwellian velocities, solid fraction 0.3; run long enough for ~20 collisions per particle (quick: 5),
    estimated from the Enskog pair collision rate plus the hard-sphere wall collision rate. Same initial
    state for every dt = t_c/f, f in ``fractions``.
    Rows: max |E(t) - E0|/E0 (< 1e-3 at t_c/20, < 1e-4 at t_c/50; other fractions are reported against
    1e-3 (f < 50) or 1e-4), and the collisions per particle achieved, (2 pair starts + wall starts)/N,
    against the target within 25 %. t_c, the run time and the pair and wall shares go in ``curves``.
    """
    n = n or (100 if quick else 500)
    target = collisions or (5.0 if quick else 20.0)
    pos, vel, side = box_gas(n, seed)
    mass = 4.0 / 3.0 * math.pi * RADIUS**3 * DENSITY
    v_typ = math.sqrt(2.0 * np.mean(np.sum(vel**2, 1)))
    t_c = hertz_time(mass / 2.0, RADIUS / 2.0, YOUNGS / (2.0 * (1.0 - POISSON**2)), v_typ)
    rate = enskog_collision_rate(SOLID_FRACTION, SIGMA, 2.0 * RADIUS) + wall_collision_rate(
        n, side, RADIUS, SOLID_FRACTION, SIGMA)
    duration = target / rate
    name = "energy.closed_box"
    rows, curves = [], {}
    for f in fractions:
        dt = t_c / f
        steps = int(math.ceil(duration / dt))
        every = max(1, int(f // 4))
        t, e, w, pair_starts, wall_starts = _run_box(pos, vel, side, dt, steps, every, precision)
        err = np.abs(e - e[0]) / e[0]
        # each sphere-sphere start involves two particles, a wall start one
        per_particle = (2.0 * pair_starts + wall_starts) / n
        tol = 1e-3 if f < 50 else 1e-4
        rows.append(result_row(name, f"max |E(t) - E0|/E0, dt = t_c/{f:g}", float(err.max()), 0.0, tol, "abs"))
        rows.append(result_row(name, f"collisions per particle, dt = t_c/{f:g}", per_particle, target, 0.25))
        curves[f"pair_collisions_per_particle_{f:g}"] = np.array([2.0 * pair_starts / n])
        curves[f"wall_collisions_per_particle_{f:g}"] = np.array([wall_starts / n])
        curves[f"t_{f:g}"] = t
        curves[f"dE_{f:g}"] = (e - e[0]) / e[0]
        curves[f"elastic_fraction_{f:g}"] = w / e[0]
    curves["t_c"] = np.array([t_c])
    curves["duration"] = np.array([duration])
    curves["n"] = np.array([n])
    return rows, curves
