"""Single-sphere kinematics with exact rigid-body answers (physics-reference §4.2, §5.8), as validation cases.

Every case builds its scene, runs it and returns ``(rows, curves)``: ``rows`` is a list of result rows
(see ``result_row``), ``curves`` a dict of numpy arrays for plots. Every case takes ``precision``
("float64" or "float32") and ``quick`` (a smaller, shorter variant asserting the same physics).

Set-up shared by the cases: one sphere on the rigid plane z = 0 (``material=None``: E* = E/(1 - nu^2),
G* = G/(2 - nu)). Inclines tilt gravity, not the plane: g = g (sin theta, 0, -cos theta), so the
sphere runs down along +x and rolls about +y. The sphere starts resting at the static Hertz overlap
delta_s = (3 m g_n / (4 E* sqrt(R)))^(2/3) (g_n = g cos theta), so no normal oscillation is excited.
Contact-point convention of the package (walls.py): v_c = v + R w x n with n = -z, so the slip
velocity along x is v_x - R w_y, and rolling without slip means w_y = v_x / R.

Time steps are the package's automatic ones (min(0.2 t_R, t_H/20)); samples are taken every step, and
crossings are located by linear interpolation between samples.
"""

from __future__ import annotations

import math
import time

import numpy as np

G_MFIX = 9.81  # slip-to-roll and rolling benchmarks
G_MERCURY = 9.8  # MercuryDPM InclinedPlaneUnitTest: setGravity(9.8 * (sin, -cos, 0))


# --- result rows -----------------------------------------------------------------------------------

def result_row(test: str, quantity: str, measured: float, reference: float, tolerance: float,
               kind: str = "rel") -> dict:
    """One checked figure. ``kind`` "rel": passed if |measured - reference| <= tolerance |reference|;
    "abs": passed if |measured - reference| <= tolerance. NaN never passes."""
    if kind not in ("rel", "abs"):
        raise ValueError(f"kind={kind!r}; allowed: 'rel', 'abs'")
    measured, reference, tolerance = float(measured), float(reference), float(tolerance)
    limit = tolerance * abs(reference) if kind == "rel" else tolerance
    err = abs(measured - reference)
    return {"test": test, "quantity": quantity, "measured": measured, "reference": reference,
            "tolerance": tolerance, "kind": kind, "passed": bool(np.isfinite(err) and err <= limit)}


def error(row: dict) -> float:
    """The row's error in its own kind: relative or absolute."""
    d = abs(row["measured"] - row["reference"])
    return d / abs(row["reference"]) if row["kind"] == "rel" and row["reference"] != 0 else d


def timed(case, *args, **kwargs):
    """Run ``case`` and return (rows, curves, wall seconds)."""
    t0 = time.perf_counter()
    rows, curves = case(*args, **kwargs)
    return rows, curves, time.perf_counter() - t0


# --- one sphere resting on the plane z = 0 ---------------------------------------------------------

#: the sphere of all kinematics cases: R = 10 mm, rho = 2500 kg/m^3, nu = 0.3, e = 0.5
RADIUS = 0.01
DENSITY = 2500.0
POISSON = 0.3
RESTITUTION = 0.5


def sphere_mass(radius: float = RADIUS, density: float = DENSITY) -> float:
    return 4.0 / 3.0 * math.pi * radius**3 * density


def static_overlap(mass: float, g_n: float, youngs: float, poisson: float, radius: float) -> float:
    """delta_s = (3 m g_n / (4 E* sqrt(R)))^(2/3) on a rigid plane, E* = E/(1 - nu^2) (§2)."""
    e_star = youngs / (1.0 - poisson**2)
    return (3.0 * mass * g_n / (4.0 * e_star * math.sqrt(radius))) ** (2.0 / 3.0)


def wall_tangential_stiffness(youngs: float, poisson: float, radius: float, overlap: float) -> float:
    """k_t = 8 G* sqrt(R delta) on a rigid plane, G* = G/(2 - nu)."""
    g_star = youngs / (2.0 * (1.0 + poisson)) / (2.0 - poisson)
    return 8.0 * g_star * math.sqrt(radius * overlap)


def _sphere_on_plane(youngs: float, friction: float, gravity, velocity=(0.0, 0.0, 0.0),
                     angular_velocity=(0.0, 0.0, 0.0), rolling_friction: float = 0.0, rolling: str = "epsd2",
                     precision: str = "float64", radius: float = RADIUS):
    import warp_dem as wd

    mat = wd.Material(DENSITY, youngs, POISSON, RESTITUTION, friction, rolling_friction=rolling_friction)
    g = np.asarray(gravity, dtype=np.float64)
    d0 = static_overlap(sphere_mass(radius), -g[2], youngs, POISSON, radius)
    scene = wd.Scene(gravity=tuple(g))
    scene.add_spheres([[0.0, 0.0, radius - d0]], radius, mat, velocities=[velocity],
                      angular_velocities=[angular_velocity])
    scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), None)
    return wd.Simulation(scene, precision=precision, rolling=rolling), d0


def _record(sim, steps: int) -> dict:
    """Step ``steps`` times, sampling sphere 0 after every step (t = 0 included)."""
    t, x, v, w = [sim.time], [], [], []

    def sample():
        x.append(sim.get("positions")[0].astype(np.float64))
        v.append(sim.get("velocities")[0].astype(np.float64))
        w.append(sim.get("angular_velocities")[0].astype(np.float64))

    sample()
    for _ in range(steps):
        sim.step(1)
        t.append(sim.time)
        sample()
    return {"t": np.array(t), "x": np.array(x), "v": np.array(v), "w": np.array(w)}


def _first_crossing(t: np.ndarray, y: np.ndarray, start: int = 0) -> tuple[float, int]:
    """Time of the first sign change of y from positive to <= 0 at or after sample ``start`` (linear
    interpolation) and the index of the first sample <= 0; (nan, -1) if none."""
    idx = np.flatnonzero(y[start:] <= 0.0)
    if idx.size == 0:
        return float("nan"), -1
    i = int(idx[0]) + start
    if i == 0:
        return float(t[0]), 0
    return float(t[i - 1] + (t[i] - t[i - 1]) * y[i - 1] / (y[i - 1] - y[i])), i


def _steps(sim, duration: float) -> int:
    return int(math.ceil(duration / sim.dt - 1e-9))


# --- 1. slip to roll (MFIX DEM04) ------------------------------------------------------------------

def slip_to_roll(precision: str = "float64", quick: bool = False, v0: float = 1.0, friction: float = 0.3):
    """Sphere launched along +x at v0 with w0 = 0 on a rigid plane (MFIX DEM04; §5.8).

    Rigid-body answer: v = v0 - mu g t, w R = (5/2) mu g t while sliding; slip ends at
    t_s = 2 v0 / (7 mu g) with v = w R = 5 v0 / 7, after which it rolls at that speed.
    Measured: t_s = first zero of the slip velocity v_x - R w_y; v and wR there and at the end of the run.
    E = 1 GPa (quick: 0.1 GPa), R = 10 mm: the tangential contact oscillation (period ~1 ms, 3 ms quick)
    is short against t_s = 97 ms. How sharply the stick begins depends on the Coulomb rescale of the
    spring: with xi = -(F_t + c_t v_t)/k_t (dashpot folded into the spring, LAMMPS ``mindlin``) the
    friction force starts to fall while the slip speed is below ~ (7/2) mu g c_t/k_t and t_s comes out
    2e-4 (E = 1 GPa) to 4e-4 (0.1 GPa) late; with xi = -F_t/k_t (LIGGGHTS ``history``) it is exact to ~4e-7.
    """
    g = G_MFIX
    youngs = 1e8 if quick else 1e9
    sim, _ = _sphere_on_plane(youngs, friction, (0.0, 0.0, -g), velocity=(v0, 0.0, 0.0), precision=precision)
    t_s = 2.0 * v0 / (7.0 * friction * g)
    h = _record(sim, _steps(sim, (1.5 if quick else 2.0) * t_s))
    t, v, wr = h["t"], h["v"][:, 0], h["w"][:, 1] * RADIUS
    t_end, _ = _first_crossing(t, v - wr)
    v_end = 5.0 * v0 / 7.0
    name = "kinematics.slip_to_roll"
    rows = [
        result_row(name, "slip end t_s [s]", t_end, t_s, 1e-3),
        result_row(name, "v at slip end [m/s]", np.interp(t_end, t, v), v_end, 1e-3),
        result_row(name, "wR at slip end [m/s]", np.interp(t_end, t, wr), v_end, 1e-3),
        result_row(name, "v at end of run [m/s]", v[-1], v_end, 1e-3),
        result_row(name, "wR at end of run [m/s]", wr[-1], v_end, 1e-3),
    ]
    curves = {"t": t, "v": v, "wR": wr, "v_rigid": np.where(t < t_s, v0 - friction * g * t, v_end),
              "wR_rigid": np.where(t < t_s, 2.5 * friction * g * t, v_end)}
    return rows, curves


# --- 2. incline (MercuryDPM InclinedPlaneUnitTest) -------------------------------------------------

def _incline_run(theta_deg: float, friction: float, duration: float, youngs: float, precision: str,
                 g: float = G_MERCURY):
    th = math.radians(theta_deg)
    sim, d0 = _sphere_on_plane(youngs, friction, (g * math.sin(th), 0.0, -g * math.cos(th)), precision=precision)
    return _record(sim, _steps(sim, duration)), sim, d0


def incline(precision: str = "float64", quick: bool = False, theta_deg: float = 15.0, friction: float = 0.5,
            sliding_friction: float = 0.05):
    """Sphere released at rest on a 15 degree incline (gravity tilted, g = 9.8 as MercuryDPM).

    Rolling (tan theta <= 3.5 mu, mu = 0.5): a = (5/7) g sin theta, v(1 s) = 1.81173 m/s; MercuryDPM's
    InclinedPlaneUnitTest asserts 1.81167 (physics-reference §5.8 quotes 1.8116), checked within 0.1 %,
    and the exact value within 1e-4.
    Sliding (tan theta > 3.5 mu, mu = 0.05): a = g (sin theta - mu cos theta), spin-up
    dw/dt = 5 mu g cos theta / (2R); both from least-squares slopes of v_x(t) and w_y(t) over the run
    after its first 10 %. Quick mode: 0.5 s runs with E = 0.1 GPa (full: 1 s, E = 1 GPa).
    """
    g = G_MERCURY
    th = math.radians(theta_deg)
    youngs = 1e8 if quick else 1e9
    duration = 0.5 if quick else 1.0
    name = "kinematics.incline"
    rows = []
    # rolling
    if not math.tan(th) <= 3.5 * friction:
        raise ValueError("the rolling case needs tan(theta) <= 3.5 mu")
    h, sim, _ = _incline_run(theta_deg, friction, duration, youngs, precision)
    t, v, wr = h["t"], h["v"][:, 0], h["w"][:, 1] * RADIUS
    a_roll = 5.0 / 7.0 * g * math.sin(th)
    v_at = float(np.interp(duration, t, v))
    if duration == 1.0:
        rows.append(result_row(name, "rolling v(1 s) vs MercuryDPM [m/s]", v_at, 1.8116, 1e-3))
    rows.append(result_row(name, f"rolling v({duration:g} s) vs (5/7) g sin(theta) t [m/s]", v_at,
                           a_roll * duration, 1e-4))
    rows.append(result_row(name, "rolling slip velocity v - wR at end [m/s]", v[-1] - wr[-1], 0.0, 1e-5, "abs"))
    curves = {"t_roll": t, "v_roll": v, "wR_roll": wr}
    # sliding
    if not math.tan(th) > 3.5 * sliding_friction:
        raise ValueError("the sliding case needs tan(theta) > 3.5 mu")
    h, sim, _ = _incline_run(theta_deg, sliding_friction, duration, youngs, precision)
    t, v, w = h["t"], h["v"][:, 0], h["w"][:, 1]
    fit = t >= 0.1 * duration
    a_fit = np.polyfit(t[fit], v[fit], 1)[0]
    wdot_fit = np.polyfit(t[fit], w[fit], 1)[0]
    a_slide = g * (math.sin(th) - sliding_friction * math.cos(th))
    rows.append(result_row(name, f"sliding (mu {sliding_friction:g}) a [m/s^2]", a_fit, a_slide, 1e-3))
    rows.append(result_row(name, f"sliding (mu {sliding_friction:g}) dw/dt [rad/s^2]", wdot_fit,
                           5.0 * sliding_friction * g * math.cos(th) / (2.0 * RADIUS), 1e-3))
    curves.update({"t_slide": t, "v_slide": v, "wR_slide": w * RADIUS})
    return rows, curves


# --- 3. rolling resistance -------------------------------------------------------------------------

def rolling_stop(precision: str = "float64", quick: bool = False, v0: float = 0.5, rolling_friction: float = 0.1,
                 friction: float = 0.5, models=("cdt", "epsd2")):
    """Sphere rolling without slip (w0 = v0/R) on a rigid plane with rolling friction (§4.2).

    (m + I/R^2) a = -mu_r m g, so a = -(5/7) mu_r g, stop distance s = 7 v0^2/(10 mu_r g) = 0.1784 m,
    stop time 7 v0/(5 mu_r g) = 0.7135 s, for each rolling model. Stop = first zero of v_x; the
    distance there and at the end of the run (1.2 t_stop) within 1 %. The speed left over the last 0.05 s:
    the CDT torque flips sign every step about w = 0, so |v| chatters at up to one step of deceleration,
    (5/7) mu_r g dt (measured: half of it); EPSD2 holds the sphere, and its recoil from the loaded spring
    decays through the tangential dashpot (checked < 0.1 of the CDT bound; full mode reaches ~1e-10 m/s).
    E = 1 GPa (quick: 0.1 GPa).
    """
    g = G_MFIX
    youngs = 1e8 if quick else 1e9
    s_ref = 7.0 * v0**2 / (10.0 * rolling_friction * g)
    t_ref = 7.0 * v0 / (5.0 * rolling_friction * g)
    rows, curves = [], {}
    for model in models:
        name = f"kinematics.rolling_stop[{model}]"
        sim, _ = _sphere_on_plane(youngs, friction, (0.0, 0.0, -g), velocity=(v0, 0.0, 0.0),
                                  angular_velocity=(0.0, v0 / RADIUS, 0.0), rolling_friction=rolling_friction,
                                  rolling=model, precision=precision)
        h = _record(sim, _steps(sim, 1.2 * t_ref))
        t, x, v = h["t"], h["x"][:, 0], h["v"][:, 0]
        t_stop, i = _first_crossing(t, v)
        x_stop = float(np.interp(t_stop, t, x)) if i >= 0 else float("nan")
        tail = t >= t[-1] - 0.05
        residual = float(np.abs(v[tail]).max())
        rows += [
            result_row(name, "stop distance [m]", x_stop, s_ref, 1e-2),
            result_row(name, "stop time [s]", t_stop, t_ref, 1e-2),
            result_row(name, "distance at 1.2 t_stop [m]", x[-1], s_ref, 1e-2),
        ]
        chatter = 5.0 / 7.0 * rolling_friction * g * sim.dt  # one step of the rolling deceleration
        if model == "cdt":  # the torque flips each step about w = 0: |v| ~ half a step of deceleration
            rows.append(result_row(name, "max |v| in the last 0.05 s (chatter) <= (5/7) mu_r g dt [m/s]", residual,
                                   0.0, chatter, "abs"))
        else:  # the spring holds: the recoil oscillation decays through the tangential dashpot
            rows.append(result_row(name, "max |v| in the last 0.05 s (at rest) <= 0.1 (5/7) mu_r g dt [m/s]",
                                   residual, 0.0, 0.1 * chatter, "abs"))
        curves[f"t_{model}"], curves[f"x_{model}"], curves[f"v_{model}"] = t, x, v
        curves[f"wR_{model}"] = h["w"][:, 1] * RADIUS
    return rows, curves


def rolling_incline(precision: str = "float64", quick: bool = False, rolling_friction: float = 0.1,
                    friction: float = 0.5, v0: float = 0.5, duration: float = 0.5):
    """EPSD2 rolling resistance on an incline (gravity tilted, g = 9.81), theta = 0.9 and 1.1 atan(mu_r) (§4.2).

    From rest: at 0.9 the sphere must stay at rest. The rolling spring (k_r = k_t R^2) and the tangential
    spring (k_t) must first load to hold it: statically the centre moves by the elastic settling
    x_s = m g sin(theta) (1/k_t + R^2/k_r) = 2 m g sin(theta)/k_t (0.1 um here). Released suddenly, the
    undamped rolling spring overshoots towards twice its static torque, which is above the cap
    mu_r R F_n once tan(theta)/mu_r > ~0.6, so it slips plastically during the first oscillations and the
    sphere creeps a few x_s before it holds (measured: 4.5 x_s at 0.9; 1.0 x_s at 0.5). Checked:
    |x(0.5 s) - x_s| <= 10 x_s, no creep over the second half of the run (1e-9 m), v(0.5 s) = 0, and the
    final rolling-spring torque equals the gravity torque m g sin(theta) R (1e-3). At 1.1 the spring saturates at
    mu_r R F_n and the sphere rolls with a = (5/7) g (sin theta - mu_r cos theta): the slope of v_x(t)
    over the second half of the run within 1 %.
    With v0 = 0.5 m/s down the slope (rolling, w0 = v0/R): x(0.5 s) = v0 t + a t^2/2 = 0.2412 and
    0.2588 m (the sheet's values) within 1 %, and the acceleration from the same run within 1 %.
    Quick mode: E = 0.1 GPa (full: 1 GPa).
    """
    g = G_MFIX
    youngs = 1e8 if quick else 1e9
    m = sphere_mass()
    rows, curves = [], {}
    sheet = {0.9: 0.2412, 1.1: 0.2588}
    for factor in (0.9, 1.1):
        th = factor * math.atan(rolling_friction)
        gvec = (g * math.sin(th), 0.0, -g * math.cos(th))
        a_ref = 5.0 / 7.0 * g * (math.sin(th) - rolling_friction * math.cos(th))
        name = f"kinematics.rolling_incline[{factor:g} atan(mu_r)]"
        # from rest
        sim, d0 = _sphere_on_plane(youngs, friction, gvec, rolling_friction=rolling_friction, rolling="epsd2",
                                   precision=precision)
        h = _record(sim, _steps(sim, duration))
        t, x, v = h["t"], h["x"][:, 0] - h["x"][0, 0], h["v"][:, 0]
        curves[f"t_rest_{factor:g}"], curves[f"x_rest_{factor:g}"] = t, x
        curves[f"v_rest_{factor:g}"] = v
        late = t >= 0.5 * duration
        if factor < 1.0:
            k_t = wall_tangential_stiffness(youngs, POISSON, RADIUS, d0)
            x_settle = 2.0 * m * g * math.sin(th) / k_t
            hold = sim.contacts.wall_rolling.numpy()[0].astype(np.float64)
            x_end = float(np.interp(duration, t, x))
            rows += [
                result_row(name, f"from rest: x({duration:g} s) [m] vs x_s = 2 m g sin/k_t, abs tol 10 x_s",
                           x_end, x_settle, 10.0 * x_settle, "abs"),
                result_row(name, f"from rest: creep x({duration:g} s) - x({duration / 2:g} s) [m]",
                           x_end - float(np.interp(0.5 * duration, t, x)), 0.0, 1e-9, "abs"),
                result_row(name, f"from rest: v({duration:g} s) [m/s]", np.interp(duration, t, v), 0.0, 1e-6,
                           "abs"),
                result_row(name, "from rest: rolling spring torque / (m g sin R)", -hold[1] / (m * g * math.sin(th)
                                                                                          * RADIUS), 1.0, 1e-3),
            ]
            curves[f"settle_ratio_{factor:g}"] = np.array([x_end / x_settle])
        else:
            a_fit = np.polyfit(t[late], v[late], 1)[0]
            rows.append(result_row(name, "from rest: a (second half) [m/s^2]", a_fit, a_ref, 1e-2))
        # launched at v0 down the slope
        sim, _ = _sphere_on_plane(youngs, friction, gvec, velocity=(v0, 0.0, 0.0),
                                  angular_velocity=(0.0, v0 / RADIUS, 0.0), rolling_friction=rolling_friction,
                                  rolling="epsd2", precision=precision)
        h = _record(sim, _steps(sim, duration))
        t, x, v = h["t"], h["x"][:, 0] - h["x"][0, 0], h["v"][:, 0]
        late = t >= 0.5 * duration
        a_fit = np.polyfit(t[late], v[late], 1)[0]
        rows += [
            result_row(name, f"v0 = {v0:g}: x({duration:g} s) vs sheet [m]", np.interp(duration, t, x),
                       sheet[factor], 1e-2),
            result_row(name, f"v0 = {v0:g}: a (second half) [m/s^2]", a_fit, a_ref, 1e-2),
        ]
        curves[f"t_v0_{factor:g}"], curves[f"x_v0_{factor:g}"], curves[f"v_v0_{factor:g}"] = t, x, v
    return rows, curves
