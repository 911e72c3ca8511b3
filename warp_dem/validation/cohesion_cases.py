"""Validation of cohesion (``warp-dem validate`` rows; warp_dem/cohesion.py).

- ``sjkr_force``: the SJKR pull between two spheres of unequal radii, of a sphere on a plane and of a
  sphere on a triangulated floor, at overlaps from 2^-13 to 2^-3 of the radius (dyadic, so exact in the
  positions), against k pi a^2 with a^2 from the two spheres' intersection circle, ((S^2 - d^2)(d^2 - (R_i - R_j)^2))/(4 d^2) (LIGGGHTS'
  cohesion_model_sjkr.h form; a plane: R^2 - (R - delta)^2), in float64 NumPy. The pull measured is the Hertz
  force of the overlap (NumPy, 4/3 E* sqrt(R*) delta^1.5) less the force the simulation applies.
- ``sjkr_rest``: a sticky sphere set down on a plane without gravity settles where Hertz holds the pull,
  4/3 E* sqrt(R) delta^1.5 = k pi delta (2R - delta), solved by bisection.
- ``jkr_cycle``: a sphere driven onto a frozen one and back: JKR's force-overlap loop against a float64
  bisection reference, the pull-off force, the rupture overlap and the energy the cycle loses.
- ``bridge_cycle``: two wetted spheres driven apart: Willett's force against the gap, the rupture at S_c,
  and a viscous bridge's lubrication force.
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
        r_eff = R1 * R2 / (R1 + R2)
        ref = _pull_pair(d)
        got = _hertz(delta, r_eff, False) + float(f[0, 0])  # F on sphere 0 along -x is the push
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
            ref = _pull_wall(delta)
            worst[kind] = max(worst[kind], abs(_hertz(delta, R1, True) - fz - ref) / ref)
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


W_ADHESION = 0.5  # J/m^2: JKR's w, a strongly adhesive pair of 1 mm spheres (F_c ~ 1e-3 N, 100 x their weight)


def _jkr_radius_ref(delta: float, w: float, youngs: float, r_eff: float) -> float:
    """JKR's contact radius of an overlap on the stable branch, by bisection in float64 (the reference)."""
    a_c = (math.pi * w * r_eff**2 / (8.0 * youngs)) ** (1.0 / 3.0)  # the branch starts at the turning point
    lo, hi = a_c, a_c + math.sqrt(r_eff * max(delta, 0.0)) + 10.0 * a_c
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid**2 / r_eff - math.sqrt(2.0 * math.pi * w * mid / youngs) < delta:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _jkr_loss(w: float, youngs: float, r_eff: float) -> float:
    """The energy [J] an approach-separation cycle loses: -int_{delta_c}^{0} F d(delta) along the curve,
    U(a) = 8 E* a^5 / (15 R*^2) - 4 sqrt(2 pi w E*) a^(7/2) / (3 R*) + pi w a^2 between a_c and a_1, the
    radius where delta = 0: a_1 = (2 pi w R*^2 / E*)^(1/3)."""
    def u(a):
        return (8.0 * youngs * a**5 / (15.0 * r_eff**2) - 4.0 * math.sqrt(2.0 * math.pi * w * youngs) * a**3.5
                / (3.0 * r_eff) + math.pi * w * a**2)

    a_c = (math.pi * w * r_eff**2 / (8.0 * youngs)) ** (1.0 / 3.0)
    a_1 = (2.0 * math.pi * w * r_eff**2 / youngs) ** (1.0 / 3.0)
    return -(u(a_1) - u(a_c))


def jkr_cycle(precision: str = "float64", quick: bool = False):
    """A sphere driven at a constant speed onto a frozen one and back (no damping, no friction): the force-
    overlap loop against JKR's curve, the pull-off force F_c = 1.5 pi w R*, the rupture overlap delta_c and
    the energy the cycle loses."""
    from ..cohesion import JKR, jkr_pull_off, jkr_rupture

    m = Material(2500.0, E, NU, 1.0, 0.0, cohesion=JKR(W_ADHESION))
    r_eff, youngs = R1 / 2.0, _e_star(False)
    d_c, f_c = jkr_rupture(W_ADHESION, youngs, r_eff), jkr_pull_off(W_ADHESION, r_eff)
    a0 = (9.0 * math.pi * W_ADHESION * r_eff**2 / (2.0 * youngs)) ** (1.0 / 3.0)
    d_max = 2.0 * a0**2 / (3.0 * r_eff)  # twice the unloaded contact's overlap
    dt, speed = 1e-7, 2e-2 if quick else 5e-3  # m/s: a step moves 2e-9 (5e-10) m, 5e-4 (1.2e-4) of |delta_c|
    s = Scene(gravity=(0.0, 0.0, 0.0))
    s.add_spheres(np.array([[0.0, 0.0, 0.0]]), R1, m, fixed=True)
    gap = 0.05 * abs(d_c)
    s.add_spheres(np.array([[2.0 * R1 + gap, 0.0, 0.0]]), R1, m)
    sim = Simulation(s, dt=dt, precision=precision)
    overlap, force = [], []
    direction = -1.0
    for _ in range(int(4.0 * (d_max + abs(d_c) + gap) / (speed * dt))):
        sim.set("velocities", np.array([[0.0, 0.0, 0.0], [direction * speed, 0.0, 0.0]]))
        sim.step(1)
        x = sim.get("positions")
        overlap.append(2.0 * R1 - (float(x[1, 0]) - float(x[0, 0])))
        force.append(float(sim.get("forces")[1, 0]))  # along +x: > 0 pushes the spheres apart
        if overlap[-1] >= d_max:
            direction = 1.0
        if direction > 0 and force[-1] == 0.0:
            break
    delta, f = np.asarray(overlap), np.asarray(force)
    turn = int(np.argmax(delta))
    touched = np.flatnonzero(f != 0.0)
    on_curve = touched[touched > turn]  # the retraction, on JKR's curve all the way to the rupture
    ref = np.array([jkr_force_ref(d, youngs, r_eff) for d in delta[on_curve]])
    # work the contact does on the moving sphere over the cycle (forces at the step's end, trapezoid in x)
    x1 = 2.0 * R1 - delta
    work = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x1)))
    eps = 1e-9 if precision == "float64" else 1e-3
    name = "cohesion.jkr_cycle"
    rows = [check(name, "max |F - F_JKR(delta)| / F_c on the retraction (bisection reference)",
                  np.abs(f[on_curve] - ref).max() / f_c, 0.0, eps, "abs"),
            check(name, "pull-off force -min F / (1.5 pi w R*)", -f.min() / f_c, 1.0, 1e-3),
            check(name, "rupture overlap / delta_c", delta[touched[-1]] / d_c, 1.0, 1e-3),
            check(name, "contact forms at delta = 0 on approach: first overlap touched / |delta_c|",
                  delta[touched[0]] / abs(d_c), 0.0, 1e-3, "abs"),
            check(name, "energy lost in the cycle / -int F d(delta) over [delta_c, 0]", -work / _jkr_loss(
                W_ADHESION, youngs, r_eff), 1.0, 2e-3)]
    a = np.linspace((math.pi * W_ADHESION * r_eff**2 / (8.0 * youngs)) ** (1.0 / 3.0), 1.2 * a0, 400)
    d_ref = a**2 / r_eff - np.sqrt(2.0 * math.pi * W_ADHESION * a / youngs)
    f_ref = 4.0 * youngs * a**3 / (3.0 * r_eff) - np.sqrt(8.0 * math.pi * W_ADHESION * youngs * a**3)
    return rows, {"overlap": delta, "force": f, "curve_overlap": d_ref, "curve_force": f_ref,
                  "pull_off": np.array([f_c]), "rupture": np.array([d_c])}


def jkr_force_ref(delta: float, youngs: float, r_eff: float, w: float = W_ADHESION) -> float:
    """JKR's force [N] of an overlap (float64 reference, ``_jkr_radius_ref``)."""
    a = _jkr_radius_ref(delta, w, youngs, r_eff)
    return 4.0 * youngs * a**3 / (3.0 * r_eff) - math.sqrt(8.0 * math.pi * w * youngs * a**3)


def bridge_cycle(precision: str = "float64", quick: bool = False):
    """Two spheres wetted with a pendular bridge (0.1 % of a sphere's volume of water-like liquid, theta = 0.2
    rad), set touching and then driven apart at a constant speed: the capillary force against Willett's closed
    form (cohesion.bridge_force, float64 NumPy), the rupture at S_c, and the lubrication force of a viscous
    bridge against 6 pi mu R*^2 v / S."""
    from ..cohesion import LiquidBridge, bridge_force, bridge_rupture

    volume, gamma, theta = 1e-3 * 4.0 / 3.0 * math.pi * R1**3, 0.072, 0.2
    s_c = bridge_rupture(volume, theta, R1)
    dt = 1e-7
    rows, curves = [], {}
    name = "cohesion.bridge_cycle"
    eps = 1e-12 if precision == "float64" else 1e-4
    for mu in (0.0, 1e-3):
        m = Material(2500.0, E, NU, 1.0, 0.0, cohesion=LiquidBridge(volume, gamma, theta, viscosity=mu))
        speed = (0.5 if quick else 0.05) if mu == 0.0 else 0.01  # m/s: 2.8e-4 (2.8e-5) of S_c a step
        s = Scene(gravity=(0.0, 0.0, 0.0))
        s.add_spheres(np.array([[0.0, 0.0, 0.0]]), R1, m, fixed=True)
        s.add_spheres(np.array([[2.0 * R1 - 1e-8, 0.0, 0.0]]), R1, m)
        sim = Simulation(s, dt=dt, precision=precision)
        gap, force, before = [], [], [float(sim.get("forces")[1, 0])]
        for _ in range(int(2.0 * s_c / (speed * dt)) if mu == 0.0 else 2000):
            sim.set("velocities", np.array([[0.0, 0.0, 0.0], [speed, 0.0, 0.0]]))
            sim.step(1)
            x = sim.get("positions")
            gap.append(float(x[1, 0]) - float(x[0, 0]) - 2.0 * R1)
            force.append(float(sim.get("forces")[1, 0]))
            before.append(force[-1])
            if force[-1] == 0.0:
                break
        g, f = np.asarray(gap), np.asarray(force)
        # the force pass sees the half-kicked velocity, speed + (dt/2) F_previous / m
        v_pass = speed + 0.5 * dt * np.asarray(before[:len(f)]) / (4.0 / 3.0 * math.pi * R1**3 * 2500.0)
        apart = g > 0.0
        if mu == 0.0:
            held = apart & (f != 0.0)
            ref = -bridge_force(g[held], volume, gamma, theta, R1)
            rows += [check(name, "max |F - F_Willett(S)| / F(0), spheres apart", np.abs(f[held] - ref).max()
                           / bridge_force(0.0, volume, gamma, theta, R1), 0.0, eps, "abs"),
                     check(name, "rupture: last gap held / S_c", g[held][-1] / s_c, 1.0, 2.0 * speed * dt / s_c),
                     check(name, "ruptured within one step of S_c: first gap released / S_c", g[f == 0.0][0] / s_c,
                           1.0, 2.0 * speed * dt / s_c)]
            curves.update(gap=g[held], force=-f[held], force_ref=-ref, rupture=np.array([s_c]))
        else:
            r_eff = 0.5 * R1
            sel = apart & (g > 1e-3 * r_eff)
            v_n = -v_pass[sel]  # closing rate, < 0: separating
            ref = -(bridge_force(g[sel], volume, gamma, theta, R1) - 6.0 * math.pi * mu * r_eff**2 * v_n / g[sel])
            rows.append(check(name, "viscous bridge: max |F - (F_Willett - 6 pi mu R*^2 v_n / S)| / F(0)",
                              np.abs(f[sel] - ref).max() / bridge_force(0.0, volume, gamma, theta, R1), 0.0,
                              1e3 * eps, "abs"))
    return rows, curves

