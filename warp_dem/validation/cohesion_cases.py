"""Validation of cohesion (``warp-dem validate`` rows; warp_dem/cohesion.py).

- ``sjkr_force``: the SJKR pull between two spheres of unequal radii, of a sphere on a plane and of a
  sphere on a triangulated floor, at overlaps from 2^-13 to 2^-3 of the radius (dyadic, so exact in the positions), against k pi a^2 with a^2 from
  the two spheres' intersection circle, ((S^2 - d^2)(d^2 - (R_i - R_j)^2))/(4 d^2) (LIGGGHTS'
  cohesion_model_sjkr.h form; a plane: R^2 - (R - delta)^2), in float64 NumPy. The pull measured is the Hertz
  force of the overlap (NumPy, 4/3 E* sqrt(R*) delta^1.5) less the force the simulation applies.
- ``sjkr_rest``: a sticky sphere set down on a plane without gravity settles where Hertz holds the pull,
  4/3 E* sqrt(R) delta^1.5 = k pi delta (2R - delta), solved by bisection.
"""

from __future__ import annotations

import math

import numpy as np

from ..cohesion import SJKR
from ..materials import Material
from ..scene import Scene
from ..scenes.equipment import grid_floor
from ..simulation import Simulation
from .rows import check

E, NU = 5e6, 0.3
K = 3e5  # J/m^3, a strongly cohesive powder's energy density in LIGGGHTS studies
R1, R2 = 2.0**-10, 1.5 * 2.0**-10  # m (about 1 and 1.5 mm): dyadic, so that every overlap below is exact in the
# positions and the rows measure the law, not the cancellation in R_i + R_j - d (which alone costs ~S/delta ulps)


def _material(friction: float = 0.0) -> Material:
    return Material(2500.0, E, NU, 0.5, friction, cohesion=SJKR(K))


def _e_star(wall: bool) -> float:
    t = (1.0 - NU * NU) / E
    return 1.0 / (t if wall else 2.0 * t)


def _pull_pair(d: float) -> float:
    s2 = (R1 + R2) ** 2
    return K * math.pi * (s2 - d * d) * (d * d - (R1 - R2) ** 2) / (4.0 * d * d)


def _pull_wall(delta: float) -> float:
    return K * math.pi * (R1 * R1 - (R1 - delta) ** 2)


def _hertz(delta: float, r_eff: float, wall: bool) -> float:
    return 4.0 / 3.0 * _e_star(wall) * math.sqrt(r_eff) * delta**1.5


def sjkr_force(precision: str = "float64", quick: bool = False):
    fractions = 2.0 ** -np.arange(13, 2, -3 if quick else -1)
    worst = {"pair": 0.0, "plane": 0.0, "mesh": 0.0}
    curves = {"overlap_over_r": fractions, "pull_ref": [], "pull_measured": [], "hertz": []}
    for q in fractions:
        delta = q * R1
        s = Scene(gravity=(0.0, 0.0, 0.0))
        d = R1 + R2 - delta
        s.add_spheres(np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]]), np.array([R1, R2]), _material())
        f = Simulation(s, dt=1e-8, precision=precision).get("forces")
        x = d
        r_eff = R1 * R2 / (R1 + R2)
        ref = _pull_pair(x)
        got = _hertz(R1 + R2 - x, r_eff, False) - (-float(f[0, 0]))  # F on sphere 0 along -x is the push
        worst["pair"] = max(worst["pair"], abs(got - ref) / ref)
        curves["pull_ref"].append(ref)
        curves["pull_measured"].append(got)
        curves["hertz"].append(_hertz(delta, r_eff, False))
        for kind in ("plane", "mesh"):
            w = Scene(gravity=(0.0, 0.0, 0.0))
            w.add_spheres(np.array([[0.0013, -0.0021, R1 - delta]]), R1, _material())
            if kind == "plane":
                w.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
            else:
                w.add_mesh(*grid_floor())
            fz = float(Simulation(w, dt=1e-8, precision=precision).get("forces")[0, 2])
            dz = delta
            ref = _pull_wall(dz)
            worst[kind] = max(worst[kind], abs(_hertz(dz, R1, True) - fz - ref) / ref)
    eps = 1e-12 if precision == "float64" else 2e-3
    name = "cohesion.sjkr_force"
    rows = [check(name, f"max |k A_measured - k A| / k A, {kind}, delta/R 2^-13..2^-3", worst[kind], 0.0, eps, "abs")
            for kind in ("pair", "plane", "mesh")]
    return rows, {k: np.asarray(v) for k, v in curves.items()}


def _rest_overlap() -> float:
    """delta where 4/3 E* sqrt(R) delta^1.5 = k pi delta (2R - delta), by bisection (the nonzero root)."""
    lo, hi = 1e-12 * R1, R1
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _hertz(mid, R1, True) < K * math.pi * mid * (2.0 * R1 - mid):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def sjkr_rest(precision: str = "float64", quick: bool = False):
    ref = _rest_overlap()
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(np.array([[0.0, 0.0, R1]]), R1, Material(2500.0, E, NU, 0.3, 0.0, cohesion=SJKR(K)))
    s.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    # set down touching, at zero overlap, with a small push: the pull then draws it in and the damping settles it
    sim = Simulation(s, precision=precision)
    sim.set("velocities", np.array([[0.0, 0.0, -1e-3]]))
    steps = 20_000 if quick else 60_000
    z = []
    for _ in range(steps // 500):
        sim.step(500)
        z.append(float(sim.get("positions")[0, 2]))
    delta = R1 - z[-1]
    tol = 1e-6 if precision == "float64" else 1e-3
    rows = [check("cohesion.sjkr_rest", f"rest overlap on a plane / delta_ref = {ref:.4e} m (Hertz = k A, k = {K:g} J/m^3)",
                  delta / ref, 1.0, tol, "rel")]
    return rows, {"t": np.arange(1, len(z) + 1) * 500 * sim.dt, "overlap": R1 - np.asarray(z), "overlap_ref": np.array([ref])}
