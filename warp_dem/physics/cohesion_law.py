"""The cohesion models' device functions (warp_dem/cohesion.py has the models, their formulas and sources):
JKR's contact radius and rupture overlap, a liquid bridge's pull, and where a held contact lets go. The
contact law (hertz_mindlin.py) and the pair and wall passes call them."""

import functools
import math

import warp as wp

# float64 constants of the laws (a literal product in a kernel would be worked out in float32)
PI, TWO_PI, THREE_PI, SIX_PI, EIGHT_PI, THIRD = (math.pi, 2.0 * math.pi, 3.0 * math.pi, 6.0 * math.pi, 8.0 * math.pi,
                                                1.0 / 3.0)
HALF_PI = 0.5 * math.pi


@functools.cache
def make_jkr_radius(scalar=wp.float32):
    """Return ``jkr_radius(overlap, r_eff, youngs, adhesion) -> a``: the JKR contact radius [m] of an
    overlap delta (> delta_c, may be negative), the stable root of delta = a^2/R* - sqrt(2 pi w a / E*)
    (warp_dem/cohesion.py). In x = sqrt(a) it is the quartic x^4 - c R* x - R* delta = 0, c = sqrt(2 pi w /
    E*), convex for x > 0: Newton from x0 = (c R*)^(1/3) + (R* |delta|)^(1/4), which lies right of the root
    ((p + q)^3 - p^3 >= q^3 makes f(x0) >= 0), falls to it without overshoot; it stops once a step is below
    1e-6 of x in float32 (1e-8 in float64: the quadratic convergence leaves an error of about its square),
    or no longer lowers x (round-off), at most 60 steps (near delta_c, a double root, it converges linearly).
    Five to seven steps from delta = 0 to deep compression."""
    tol = 1e-6 if scalar == wp.float32 else 1e-8

    @wp.func
    def jkr_radius(overlap: scalar, r_eff: scalar, youngs: scalar, adhesion: scalar):
        c = wp.sqrt(scalar(TWO_PI) * adhesion / youngs)
        cr = c * r_eff
        x = wp.pow(cr, scalar(THIRD)) + wp.sqrt(wp.sqrt(r_eff * wp.abs(overlap)))
        for _ in range(60):
            x2 = x * x
            slope = scalar(4.0) * x2 * x - cr
            if slope <= scalar(0.0):
                break
            step = (x2 * x2 - cr * x - r_eff * overlap) / slope
            if step <= scalar(0.0):
                break
            x = x - step
            if step < scalar(tol) * x:
                break
        return x * x

    return jkr_radius


@functools.cache
def make_jkr_rupture(scalar=wp.float32):
    """Return ``jkr_rupture(r_eff, youngs, adhesion) -> delta_c``: the JKR rupture overlap [m], -3/4 (pi^2 w^2
    R* / E*^2)^(1/3) (cohesion.py), where a held contact lets go."""

    @wp.func
    def jkr_rupture(r_eff: scalar, youngs: scalar, adhesion: scalar):
        u = scalar(PI) * adhesion / youngs
        return scalar(-0.75) * wp.pow(u * u * r_eff, scalar(THIRD))

    return jkr_rupture


@functools.cache
def make_bridge_pull(scalar=wp.float32):
    """Return ``bridge_pull(overlap, r_eff, v_n, gamma, volume, theta, mu) -> F`` [N]: a liquid bridge's
    capillary force (Willett et al. 2000, cohesion.py), 2 pi R gamma cos(theta) / (1 + 2.1 S+ + 10 S+^2),
    S+ = (S/2) sqrt(R/V), S = max(-overlap, 0), R = 2 R*, less its lubrication force 6 pi mu R*^2 v_n /
    max(S, 1e-3 R*) (v_n > 0 closing)."""

    @wp.func
    def bridge_pull(overlap: scalar, r_eff: scalar, v_n: scalar, gamma: scalar, volume: scalar, theta: scalar,
                    mu: scalar):
        radius = scalar(2.0) * r_eff
        gap = wp.max(-overlap, scalar(0.0))
        s_plus = scalar(0.5) * gap * wp.sqrt(radius / volume)
        f = (scalar(TWO_PI) * radius * gamma * wp.cos(theta)
             / (scalar(1.0) + scalar(2.1) * s_plus + scalar(10.0) * s_plus * s_plus))
        return f - scalar(SIX_PI) * mu * r_eff * r_eff * v_n / wp.max(gap, scalar(1.0e-3) * r_eff)

    return bridge_pull


@functools.cache
def make_release(scalar=wp.float32, cohesion: str = "jkr"):
    """Return ``release(r_eff, c) -> overlap`` [m] (< 0): where a held contact of pair constants ``c`` lets
    go, JKR's delta_c or minus a bridge's rupture distance S_c = (1 + theta/2)(V*^(1/3) + 0.1 V*^(2/3)) R,
    V* = V/R^3, R = 2 R* (cohesion.py)."""
    from .constants import pair_constants_struct

    constants = pair_constants_struct(scalar, cohesion)
    jkr_rupture = make_jkr_rupture(scalar)
    bridge = cohesion == "bridge"

    @wp.func
    def release(r_eff: scalar, c: constants):
        if wp.static(bridge):
            radius = scalar(2.0) * r_eff
            v = wp.pow(c.bridge_volume / (radius * radius * radius), scalar(THIRD))
            return -(scalar(1.0) + scalar(0.5) * c.bridge_contact_angle) * (v + scalar(0.1) * v * v) * radius
        return jkr_rupture(r_eff, c.youngs, c.adhesion)

    return release
