"""The incremental tangential spring (issue 15): the Warp pair law, called step after step along prescribed
contact histories (``objectivity.run_sequence``), against a float64 NumPy integration of the same law,
and the law's energy property over random closed load paths (property-based).

The law (physics/hertz_mindlin.py, physics-reference §3.5, Thornton et al. 2013): with the stored spring
xi = -F_t/k_t, a step at overlap delta from delta_old = delta - (v_c . n) dt scales xi by
sqrt(max(delta_old, 0)/delta) where delta_old < delta (loading: the force is kept) and keeps it otherwise
(unloading: the force falls with k_t); then xi += v_t dt, F_t = -k_t xi, capped at mu F_n with the spring
cut to carry the cap. Its stored energy |F_t|^2/(2 k_t) can then rise only by the work the bodies do,
sum -(F_t,k-1 + F_t,k)/2 . v_t,k dt: around a closed path no energy is created.
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from warp_dem.validation import objectivity as obj

C = obj._contact(1.0)  # e = 1: no dashpots, the law's elastic and friction parts alone
K_N = 4.0 / 3.0 * C["youngs"] * math.sqrt(C["r_eff"])
N0 = np.array([0.0, 0.0, 1.0])


def reference(overlap, v_c, dt, mu=obj.FRICTION, xi0=np.zeros(3)):
    """The incremental law, integrated in float64 (normal fixed along z, no damping): F_t per step."""
    xi, out = xi0.astype(np.float64), []
    for delta, v in zip(overlap, v_c):
        k_t = 8.0 * C["shear"] * math.sqrt(C["r_eff"] * delta)
        old = delta - v[2] * dt
        if old < delta:
            xi = xi * math.sqrt(max(old, 0.0) / delta)
        xi = xi + np.array([v[0], v[1], 0.0]) * dt
        f = -k_t * xi
        cap = mu * K_N * delta**1.5
        if np.linalg.norm(f) > cap:
            f = f * (cap / np.linalg.norm(f))
            xi = -f / k_t
        out.append(f)
    return np.array(out)


def path(corners, steps_per_leg):
    """A piecewise-linear path through ``corners`` (delta [m], s_x, s_y [m]) with the drift's rates:
    (overlap (K,), v_c (K, 3)) with v_c = ((s_k - s_k-1)/dt, (delta_k - delta_k-1)/dt), as a simulation's
    force pass sees them."""
    pts = np.asarray(corners, dtype=np.float64)
    seq = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:]):
        for s in range(1, steps_per_leg + 1):
            seq.append(a + (b - a) * s / steps_per_leg)
    seq = np.array(seq)
    rate = np.diff(seq, axis=0) / obj.DT
    v_c = np.c_[rate[:, 1], rate[:, 2], rate[:, 0]]
    return seq[1:, 0], v_c


def work_and_energy(f_t, overlap, v_c):
    """(work done on the contact by the bodies, trapezoidal along v_t dt; stored energy at each step)."""
    f = np.vstack([np.zeros(3), f_t])
    v_t = np.c_[v_c[:, 0], v_c[:, 1], np.zeros(len(v_c))]
    work = -np.sum(0.5 * (f[1:] + f[:-1]) * v_t * obj.DT)
    k_t = 8.0 * C["shear"] * np.sqrt(C["r_eff"] * overlap)
    return work, np.sum(f_t**2, axis=1) / (2.0 * k_t)


#: a corner of a load path: overlap in units of delta0, tangential displacement in units of the slip
#: distance mu F_n(delta0)/k_t(delta0) (up to 1.5: some paths slide)
corner = st.tuples(st.floats(0.3, 1.8), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5))


def _scaled(corners):
    d0 = obj.OVERLAP
    slip = obj.FRICTION * K_N * d0**1.5 / (8.0 * C["shear"] * math.sqrt(C["r_eff"] * d0))
    return [(d0 * d, slip * x, slip * y) for d, x, y in corners]


@settings(derandomize=True, deadline=None, database=None, max_examples=40)
@given(st.lists(corner, min_size=2, max_size=6))
def test_the_law_equals_its_float64_reference_along_random_paths(corners):
    start = (1.0, 0.0, 0.0)
    overlap, v_c = path(_scaled([start] + corners), 25)
    got = obj.run_sequence(np.tile(N0, (len(overlap), 1)), overlap, v_c, restitution=1.0,
                           tangential="incremental")["f_t"]
    ref = reference(overlap, v_c, obj.DT)
    scale = max(np.abs(ref).max(), 1e-30)
    assert np.abs(got - ref).max() <= 1e-12 * scale


@settings(derandomize=True, deadline=None, database=None, max_examples=60)
@given(st.lists(corner, min_size=1, max_size=6), st.booleans())
def test_no_closed_load_path_creates_energy(corners, separate_legs):
    """Random closed paths in (overlap, tangential displacement), starting and ending at delta0 with the
    bodies back where they were; ``separate_legs``: each leg changes either the overlap or the
    displacement (the non-proportional loops of the validation case), else both at once. The stored
    energy at the end minus the work the bodies put in must not be positive (to round-off)."""
    start = (1.0, 0.0, 0.0)
    pts = [start] + corners + [start]
    if separate_legs:  # overlap first, then displacement, at each corner
        split = [pts[0]]
        for (d, x, y) in pts[1:]:
            split += [(d, split[-1][1], split[-1][2]), (d, x, y)]
        pts = split
    overlap, v_c = path(_scaled(pts), 30)
    f_t = obj.run_sequence(np.tile(N0, (len(overlap), 1)), overlap, v_c, restitution=1.0,
                           tangential="incremental")["f_t"]
    work, energy = work_and_energy(f_t, overlap, v_c)
    moved = np.sum(np.abs(v_c[:, :2])) * obj.DT * np.abs(f_t).max()  # the size of the work terms
    assert energy[-1] - work <= 1e-9 * max(moved, 1e-30)


def test_the_total_form_does_create_energy_on_the_non_proportional_loop():
    """The check above can fail: the same measure on the total form finds the 73 % of the validation case."""
    pts = [(1.0, 0.0, 0.0), (0.5, 0.0, 0.0), (0.5, 0.5, 0.0), (1.5, 0.5, 0.0), (1.5, 0.0, 0.0), (1.0, 0.0, 0.0)]
    overlap, v_c = path(_scaled(pts), 50)
    out = {}
    for form in ("incremental", "total"):
        f_t = obj.run_sequence(np.tile(N0, (len(overlap), 1)), overlap, v_c, restitution=1.0, tangential=form)["f_t"]
        work, energy = work_and_energy(f_t, overlap, v_c)
        out[form] = energy[-1] - work
    assert out["total"] > 0.0 and out["incremental"] <= 0.0
