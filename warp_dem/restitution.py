"""Restitution <-> damping maps for Hertz normal contact (numpy only, float64).

Two dashpots, both with the normal force clipped at zero (no attraction):

* Tsuji / LIGGGHTS (physics-reference 3.1):
  m* d'' = -k d^{3/2} - g_n d',  g_n = 2 sqrt(5/6) |beta| sqrt(S_n m*),
  S_n = 2 E* sqrt(R* d) = (3/2) k d^{1/2},  k = (4/3) E* sqrt(R*).
  With L = (m* v^2 / k)^{2/5}, T = L / v, x = d / L, tau = t / T this becomes
      x'' + c x^{1/4} x' + x^{3/2} = 0,  x(0) = 0, x'(0) = 1,  c = sqrt(5) |beta|
  (2 sqrt(5/6) sqrt(3/2) = sqrt(5)), so e depends on beta only.
* Constant viscous coefficient (seed paper): m* d'' = -k d^{3/2} - gamma m* d'.
  The same scaling gives x'' + zeta x' + x^{3/2} = 0 with
  zeta = gamma T = gamma (m*/k)^{2/5} v^{-1/5}, so e depends on the impact speed.

Clipped contact: F = max(x^{3/2} + D(x) x', 0).  F = -x'', so the force first
reaches zero on the way out where the velocity is most negative.  From then on
x' is constant and x^{3/2} (x^{5/4} after dividing by x^{1/4} for Tsuji) falls
while D(x)|x'| does not grow, so the clipped force stays zero and e = -x'(t*)
(checked with an independent integrator in tests/test_restitution.py).

The Tsuji equation is scale invariant, which gives its e(beta) in closed form
(see _tsuji_cj); beta_no_tension inverts that, and the ODE map checks it.
The constant dashpot has no closed form: zeta_viscous inverts the ODE map.

Integration.  x^{1/4} (and x^{3/2}) are not smooth at x = 0, so near x = 0 we
integrate in the phase plane with y = x^{1/4} as the independent variable:
      dv/dy = -4 y^3 (D + y^6 / v)
which is smooth for v != 0 (D = c y or zeta).  Around the turning point (v = 0)
we integrate in time.  Each leg uses an adaptive Dormand-Prince 5(4) scheme;
events (force zero, leg switches) are located to round-off by re-stepping
from the start of the step that crossed them.
"""

import functools
import math

import numpy as np

__all__ = [
    "beta_tension",
    "beta_no_tension",
    "zeta_viscous",
    "restitution_tsuji",
    "restitution_viscous",
]

_TOL = 1e-11        # DP54 per-step relative tolerance (gives e to ~1e-11)
# Nearly pure relative error control: under heavy damping the exit speed e ~
# 1/(4 beta^2) is tiny and is set by a slow drift of order e / beta^2, which an
# absolute tolerance on v would swamp.
_ATOL = 1e-9
_V_SWITCH = 0.5     # phase plane -> time once v <= 0.5 on the way in
_E_TOL = 1e-10      # inverse maps: stop when |e(param) - e| < this (x min(1, 1e3 e))

# Dormand & Prince (1980) RK5(4)7M coefficients.
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


def _dp_step(f, s, u, h, k1):
    """One DP5 step; returns (u_new, error estimate, f at the new point)."""
    n = len(u)
    ks = [k1]
    for i in range(1, 7):
        a = _A[i]
        ui = [u[j] + h * sum(a[m] * ks[m][j] for m in range(i)) for j in range(n)]
        ks.append(f(s + _C[i] * h, ui))
    u_new = ui  # stage 7 is evaluated at the 5th-order solution (FSAL)
    err = [h * sum(_E[m] * ks[m][j] for m in range(7)) for j in range(n)]
    return u_new, err, ks[6]


def _integrate(f, s, u, s_end, h, g, tol=_TOL):
    """Integrate u' = f(s, u) from s toward s_end until g(s, u) <= 0.

    g must be > 0 at the start.  Returns (s, u, hit).  On a hit the crossing
    is located by re-stepping from the last accepted point (Illinois method on
    the step length), so its accuracy is that of the integrator, not of the
    step size.
    """
    direction = 1.0 if s_end > s else -1.0
    h = direction * abs(h)
    k1 = f(s, u)
    g0 = g(s, u)
    for _ in range(20000):
        if direction * (s + h - s_end) > 0:
            h = s_end - s
        u1, err, k7 = _dp_step(f, s, u, h, k1)
        sc = max(abs(e) / (tol * (_ATOL + max(abs(a), abs(b)))) for e, a, b in zip(err, u, u1))
        if not all(math.isfinite(x) for x in u1) or sc > 1.0:
            h *= max(0.1, 0.9 * sc ** -0.2) if math.isfinite(sc) else 0.1
            if abs(h) < 1e-15 * max(abs(s), 1e-3):
                break
            continue
        g1 = g(s + h, u1)
        if g1 <= 0.0:
            return _locate(f, s, u, k1, h, g, g0, s + h, u1, g1)
        if s + h == s_end or (direction * (s + h - s_end) >= 0):
            return s_end, u1, False
        s, u, k1, g0 = s + h, u1, k7, g1
        h *= min(5.0, 0.9 * sc ** -0.2) if sc > 0 else 5.0
    raise RuntimeError("restitution: integration did not finish")


def _locate(f, s, u, k1, h, g, ga, s_b, u_b, gb):
    """Illinois regula falsi for g = 0 on the step length in (0, h]."""
    ha, hb = 0.0, h
    side = 0
    for _ in range(60):
        hm = hb - gb * (hb - ha) / (gb - ga)
        if not (min(ha, hb) < hm < max(ha, hb)):
            hm = 0.5 * (ha + hb)
        um = _dp_step(f, s, u, hm, k1)[0]
        gm = g(s + hm, um)
        if gm <= 0.0:
            hb, gb, s_b, u_b = hm, gm, s + hm, um
            if side == -1:
                ga *= 0.5
            side = -1
        else:
            ha, ga = hm, gm
            if side == 1:
                gb *= 0.5
            side = 1
        if gm == 0.0 or abs(hb - ha) <= 1e-15 * max(abs(s), abs(h), 1e-300):
            break
    return s_b, u_b, True


def _restitution(damp, clipped, tol=_TOL):
    """e for x'' + D(x) x' + x^{3/2} = 0, x(0) = 0, x'(0) = 1.

    damp = (kind, coef): ('tsuji', c) gives D = c x^{1/4}; ('visc', zeta) D = zeta.
    """
    kind, coef = damp
    # Tension mode is only validated for Tsuji with |beta| < 1: for a heavily
    # damped viscous contact the return leg creeps along x' = -x^{3/2}/zeta forever.
    assert clipped or kind == "tsuji"
    if coef == 0.0:
        return 1.0  # undamped Hertz: elastic, F >= 0 throughout
    if kind == "tsuji":
        def dvdy(y, u):
            return [-4.0 * y ** 3 * (coef * y + y ** 6 / u[0])]

        def acc(t, u):
            x = u[0] if u[0] > 0.0 else 0.0
            return [u[1], -(x ** 1.5 + coef * x ** 0.25 * u[1])]

        # F / x^{1/4} has the sign of F and is smooth
        def force_t(t, u):
            return (u[0] if u[0] > 0.0 else 0.0) ** 1.25 + coef * u[1]

        def force_y(y, u):
            return y ** 5 + coef * u[0]
    else:
        def dvdy(y, u):
            return [-4.0 * y ** 3 * (coef + y ** 6 / u[0])]

        def acc(t, u):
            x = u[0] if u[0] > 0.0 else 0.0
            return [u[1], -(x ** 1.5 + coef * u[1])]

        def force_t(t, u):
            return (u[0] if u[0] > 0.0 else 0.0) ** 1.5 + coef * u[1]

        def force_y(y, u):
            return y ** 6 + coef * u[0]

    # Leg 1: phase plane, y = x^{1/4} from 0 until v = _V_SWITCH.
    y_a, (v_a,), _ = _integrate(dvdy, 0.0, [1.0], 10.0, 1e-3, lambda y, u: u[0] - _V_SWITCH, tol)
    x_a = y_a ** 4
    x_c = 0.5 * x_a  # return leg switches back to the phase plane here
    # Leg 2: time, through the turning point, until F = 0 (clipped) or x = x_c.
    if clipped:
        def g2(t, u):
            return min(force_t(t, u), u[0] - x_c)
    else:
        def g2(t, u):
            return u[0] - x_c
    _, (x_b, v_b), hit = _integrate(acc, 0.0, [x_a, v_a], 1e3, 1e-3 * x_a, g2, tol)
    if not hit:
        return 0.0  # never came back: over-damped capture (tension case only)
    if clipped and force_t(0.0, [x_b, v_b]) <= x_b - x_c:  # F hit zero first
        return -v_b
    if v_b >= 0.0:
        return 0.0
    # Leg 3: phase plane again, y from x_c^{1/4} down to 0 (or to F = 0).
    if clipped:
        g3 = force_y
    else:
        # tension: v -> 0 before x = 0 means an over-damped capture (e = 0)
        def g3(y, u):
            return -u[0] - 1e-12
    _, (v_c,), hit = _integrate(dvdy, x_c ** 0.25, [v_b], 0.0, 1e-3, g3, tol)
    if hit and not clipped:
        return 0.0
    return max(-v_c, 0.0)


def _check_e(e):
    try:
        ef = float(e)
    except (TypeError, ValueError):
        raise ValueError(f"restitution coefficient must be a number in (0, 1], got {e!r}") from None
    if not (0.0 < ef <= 1.0):  # also rejects NaN
        raise ValueError(f"restitution coefficient must be in (0, 1], got {e!r}")
    return ef


def _check_param(name, p):
    pf = float(p)
    if not math.isfinite(pf):
        raise ValueError(f"{name} must be finite, got {p!r}")
    return pf


# ---- closed form for the Tsuji dashpot --------------------------------------
# x'' + c x^{1/4} x' + x^{3/2} = 0 is invariant under x -> l x, t -> l^{-1/4} t,
# so w = x'/x^{5/4} obeys the separable  d ln x / dw = -w / Q(w),
# Q = 1 + c w + (5/4) w^2  (derived for this module).  The clipped exit F = 0 is
# the ray w = -1/c, which gives
#     e_clip = exp(-c J),  J = (1/2) * integral_{-1/c}^{inf} dw / Q(w),
# and exiting at x = 0 (w -> -inf, tension allowed) gives
#     e = exp(-pi |beta| / sqrt(1 - beta^2)),  |beta| < 1,
# i.e. exactly the LIGGGHTS form beta = ln e / sqrt(ln^2 e + pi^2).  For
# |beta| >= 1 (c^2 >= 5) Q has real roots: invariant rays that a tension-allowed
# contact approaches forever (e = 0).  Limits: 1 - e ~ pi |beta| (weak),
# e ~ 1/(4 beta^2) (strong), e = exp(-2) at |beta| = 1.


def _tsuji_cj(c):
    """c * J(c) = -ln(e_clip), numerically stable for all c > 0."""
    z = c - 2.5 / c
    if c * c < 5.0:
        s = math.sqrt(5.0 - c * c)
        if z > 0.0 and s < 1e-3 * z:  # near c^2 = 5: series of atan(t)/t
            t2 = (s / z) ** 2
            return c * (1.0 - t2 / 3.0 + t2 * t2 / 5.0) / z
        return c * math.atan2(s, z) / s
    s = c * math.sqrt(1.0 - 5.0 / (c * c))
    if s < 1e-3 * z:  # series of atanh(t)/t
        t2 = (s / z) ** 2
        return c * (1.0 + t2 / 3.0 + t2 * t2 / 5.0) / z
    # atanh(s/z) = ln(c (z + s) / 2.5) since (z + s)(z - s) = 6.25 / c^2
    return c * (math.log(c) + math.log(z + s) - math.log(2.5)) / s


def _restitution_tsuji_exact(beta, clipped=True):
    """Closed-form e(beta) for the Tsuji dashpot (cross-check of the ODE map)."""
    b = abs(float(beta))
    if b == 0.0:
        return 1.0
    if not clipped:
        return math.exp(-math.pi * b / math.sqrt(1.0 - b * b)) if b < 1.0 else 0.0
    return math.exp(-_tsuji_cj(math.sqrt(5.0) * b))


def _solve_increasing(f, target, lo, hi, tol=1e-15):
    """Illinois regula falsi for f(p) = target, f increasing on [lo, hi]."""
    fa, fb = f(lo) - target, f(hi) - target
    if fa >= 0.0:
        return lo
    if fb <= 0.0:
        return hi
    side = 0
    for _ in range(200):
        p = hi - fb * (hi - lo) / (fb - fa)
        if not (lo < p < hi):
            p = 0.5 * (lo + hi)
        fp = f(p) - target
        if fp == 0.0:
            return p
        if fp > 0.0:
            hi, fb = p, fp
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            lo, fa = p, fp
            if side == -1:
                fb *= 0.5
            side = -1
        if hi - lo <= tol * max(1.0, abs(p)):
            break
    return 0.5 * (lo + hi)


# ---- public maps ------------------------------------------------------------

def beta_tension(e) -> float:
    """LIGGGHTS/Tsuji beta = ln e / sqrt(ln^2 e + pi^2) (physics-reference 3.1).

    Exact when the normal force may become tensile at the end of contact.
    """
    e = _check_e(e)
    if e == 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi ** 2)


def beta_no_tension(e) -> float:
    """beta (<= 0) such that the CLIPPED Tsuji contact gives restitution e.

    Use instead of beta_tension when F_n is clipped at zero: with the LIGGGHTS
    beta a clipped contact gives e = 0.5503 for a target of 0.5.  Inverts the
    closed form above (p = ln c, monotone), so it is exact and takes microseconds.
    """
    e = _check_e(e)
    if e == 1.0:
        return 0.0
    target = math.log(-math.log(e))
    p = _solve_increasing(lambda p: math.log(_tsuji_cj(math.exp(p))), target, -80.0, 700.0)
    return -math.exp(p) / math.sqrt(5.0)


def restitution_tsuji(beta, clipped=True) -> float:
    """Forward map beta -> e for the Tsuji/LIGGGHTS dashpot (uses |beta|), by ODE.

    clipped=True: F_n = max(k d^{3/2} + g_n d', 0), contact ends when F_n hits 0.
    clipped=False: tension allowed, contact ends when the overlap returns to 0;
    for |beta| >= 1 it never does (e = 0).
    """
    b = abs(_check_param("beta", beta))
    if not clipped and b >= 1.0:
        return 0.0
    if b > 1e4:  # e < 2.5e-9: too stiff for the explicit ODE, use the exact result
        return _restitution_tsuji_exact(b, clipped)
    return _restitution(("tsuji", math.sqrt(5.0) * b), bool(clipped))


def restitution_viscous(zeta) -> float:
    """Forward map zeta -> e for the constant dashpot, F_n clipped at 0.

    zeta = gamma (m*/k)^{2/5} v^{-1/5}, gamma the coefficient in m* d'' = ... - gamma m* d'.
    (physics-reference 3.3 tabulates the tension-allowed variant; see tests.)
    """
    z = _check_param("zeta", zeta)
    if z < 0.0:
        raise ValueError(f"zeta must be >= 0, got {zeta!r}")
    return _e_visc(z)


def _e_visc(z, tol=_TOL):
    if z > 1e4:
        # e < 1e-10, too stiff for the explicit ODE.  Heavy-damping limit:
        # x -> 1/zeta, then x' = -x^{3/2}/zeta; relative error < 1e-8 here.
        return z ** -2.5
    return _restitution(("visc", z), True, tol)


# ---- inverse for the constant dashpot ----------------------------------------
# No closed form (the equation is not scale invariant).  Table of
# q = ln(-ln e) against p = ln zeta (monotone), PCHIP start, asymptotes outside
# it, then a bracketed secant on the ODE forward map: first at a loose
# tolerance (cheap), then at _TOL for the final answer.

_P_GRID = np.linspace(math.log(1e-2), math.log(3e2), 20)
# Weak damping: 1 - e = K zeta + O(zeta^{5/3}), K = integral of v^2 dt over the
# elastic Hertz impact = 2 x_m B(2/5, 3/2) / (5/2), x_m = (5/4)^{2/5}.
_K_VISC = 2.0 * 1.25 ** 0.4 * math.gamma(0.4) * math.gamma(1.5) / (2.5 * math.gamma(1.9))


def _pchip_slopes(x, y):
    """Fritsch-Carlson slopes (monotone cubic Hermite), numpy only."""
    h = np.diff(x)
    d = np.diff(y) / h
    m = np.empty_like(y)
    w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
    same = d[:-1] * d[1:] > 0
    dl, dr = np.where(same, d[:-1], 1.0), np.where(same, d[1:], 1.0)
    m[1:-1] = np.where(same, (w1 + w2) / (w1 / dl + w2 / dr), 0.0)
    m[0], m[-1] = d[0], d[-1]
    return m


def _q_visc(p, tol=_TOL):
    e = _e_visc(math.exp(p), tol)
    e = min(max(e, 1e-300), 1.0 - 1e-16)
    return math.log(-math.log(e)), e


@functools.lru_cache(maxsize=None)
def _visc_table():
    # a starting guess only: a loose tolerance keeps the cold call fast
    q = np.array([_q_visc(p, 1e-7)[0] for p in _P_GRID])
    return q, _P_GRID.copy(), _pchip_slopes(q, _P_GRID)


def _visc_guess(qt):
    """(p, dq/dp) from the table; the asymptotes beyond it."""
    q, p, m = _visc_table()
    if qt <= q[0]:  # -ln e = K zeta
        return qt - math.log(_K_VISC), 1.0
    if qt >= q[-1]:  # e = zeta^{-5/2}
        return 0.4 * math.exp(qt), 1.0 / (0.4 * math.exp(qt))  # p = -0.4 ln e
    i = int(np.searchsorted(q, qt)) - 1
    hq = q[i + 1] - q[i]
    t = (qt - q[i]) / hq
    pg = ((1 + 2 * t) * (1 - t) ** 2 * p[i] + t * (1 - t) ** 2 * hq * m[i]
          + t * t * (3 - 2 * t) * p[i + 1] + t * t * (t - 1) * hq * m[i + 1])
    return float(pg), float(hq / (p[i + 1] - p[i]))


@functools.lru_cache(maxsize=1024)
def _zeta_inverse(e):
    qt = math.log(-math.log(e))
    p0, slope = _visc_guess(qt)
    etol = _E_TOL * min(1.0, 1e3 * e)  # relative 1e-7 for tiny e
    for tol, etol_stage in ((1e-9, 3e-9 * min(1.0, 1e3 * e)), (_TOL, etol)):
        q0, e0 = _q_visc(p0, tol)
        lo, hi = -math.inf, math.inf  # bracket on p: e decreases with p
        for _ in range(60):
            if abs(e0 - e) < etol_stage or hi - lo < 1e-14:
                break
            if e0 > e:
                lo = p0
            else:
                hi = p0
            p1 = p0 + max(-1.0, min(1.0, (qt - q0) / slope))
            if not (lo < p1 < hi):
                p1 = 0.5 * (lo + hi) if math.isfinite(lo + hi) else p0 + (1.0 if e0 > e else -1.0)
            q1, e1 = _q_visc(p1, tol)
            if q1 != q0 and (q1 - q0) / (p1 - p0) > 0:
                slope = (q1 - q0) / (p1 - p0)
            p0, q0, e0 = p1, q1, e1
        else:
            raise RuntimeError(f"restitution: zeta_viscous did not converge for e={e}")
    return math.exp(p0)


def zeta_viscous(e) -> float:
    """Dimensionless constant-dashpot coefficient zeta giving restitution e (clipped).

    The physical coefficient for a reference impact speed v_ref is
    gamma = zeta (k/m*)^{2/5} v_ref^{1/5}; other speeds then give other e
    (zeta scales as v^{-1/5}).
    """
    e = _check_e(e)
    if e == 1.0:
        return 0.0
    if e < 1e-8:
        return e ** -0.4  # heavy-damping limit, relative error in e < 1e-6
    if e > 1.0 - 1e-6:
        return -math.log(e) / _K_VISC  # weak-damping limit, error in e < 1e-10
    return _zeta_inverse(e)
