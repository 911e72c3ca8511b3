"""Tests for warp_dem.restitution: the restitution <-> damping maps.

References: physics-reference 3.1-3.4 (tables 3.2, 3.3, fractions in 3.4).
The independent integrator below is a plain fixed-step RK4 in time (graded
steps at the start for the x^{1/4} singularity), sharing no code with the module.
"""

import math
import time

import numpy as np
import pytest

import warp_dem.restitution as rst
from warp_dem.restitution import (
    beta_no_tension,
    beta_tension,
    restitution_tsuji,
    restitution_viscous,
    zeta_viscous,
)

# physics-reference 3.2, column 3: LIGGGHTS beta, F_n clipped >= 0
TABLE_CLIPPED = {0.1: 0.2527, 0.2: 0.3249, 0.3: 0.3971, 0.4: 0.4720, 0.5: 0.5503, 0.6: 0.6323,
                 0.7: 0.7182, 0.8: 0.8081, 0.9: 0.9020, 0.95: 0.9505, 0.98: 0.9801}
E_ROUNDTRIP = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98]


def rk4_impact(force, m, v0, T, clipped=True, h_rel=2e-4, t_max=100.0):
    """m x'' = -F, F = force(x, v) (clipped at 0 if asked), x(0) = 0, x'(0) = v0.

    Runs until x returns to 0 (None if not by t_max T).  Returns e_out = -v/v0 there, plus diagnostics:
    the speed when F first reached zero, the largest raw force after that, the
    positive and negative impulses / (m v0).
    """
    h = h_rel * T
    t = 1e-9 * T  # x = v0 t, v = v0 up to O(t^{5/4}): negligible
    x, v = v0 * t, v0

    def acc(x, v):
        f = force(max(x, 0.0), v)
        return -(max(f, 0.0) if clipped else f) / m

    v_clip, f_after, imp_pos, imp_neg = None, -math.inf, 0.0, 0.0
    f0 = force(x, v)
    while t < t_max * T:
        dt = min(h, 0.05 * t)
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * dt * k1v, acc(x + 0.5 * dt * k1x, v + 0.5 * dt * k1v)
        k3x, k3v = v + 0.5 * dt * k2v, acc(x + 0.5 * dt * k2x, v + 0.5 * dt * k2v)
        k4x, k4v = v + dt * k3v, acc(x + dt * k3x, v + dt * k3v)
        xn = x + dt / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if xn <= 0.0:
            return dict(e=-(v + (vn - v) * x / (x - xn)) / v0, v_clip=v_clip, f_after=f_after,
                        imp_pos=imp_pos / (m * v0), imp_neg=imp_neg / (m * v0))
        f1 = force(xn, vn)
        imp_pos += 0.5 * dt * (max(f0, 0.0) + max(f1, 0.0))
        imp_neg += 0.5 * dt * (min(f0, 0.0) + min(f1, 0.0))
        if v_clip is not None:
            f_after = max(f_after, f1)
        elif f1 <= 0.0 and vn < 0.0:
            v_clip = v + (vn - v) * f0 / (f0 - f1)  # speed where F crossed 0
        x, v, t, f0 = xn, vn, t + dt, f1
    return None


def tsuji_force(c):  # dimensionless, m = 1, v0 = 1, T = 1
    return lambda x, v: x ** 1.5 + c * x ** 0.25 * v


def visc_force(z):
    return lambda x, v: x ** 1.5 + z * v


# ---- Tsuji / LIGGGHTS -------------------------------------------------------

def test_liggghts_beta_is_exact_with_tension():
    for e in np.linspace(0.05, 0.99, 13):
        assert restitution_tsuji(beta_tension(e), clipped=False) == pytest.approx(e, abs=1e-9)


def test_liggghts_beta_clipped_reproduces_table_3_2():
    for e, e_clip in TABLE_CLIPPED.items():
        assert restitution_tsuji(beta_tension(e), clipped=True) == pytest.approx(e_clip, abs=1e-4)


def test_ode_matches_closed_form():
    # Scale invariance of the Tsuji ODE gives e(beta) in closed form (module notes);
    # the ODE forward map must agree with it.
    for b in [1e-5, 1e-3, 0.05, 0.2, 0.5, 0.9, 0.999, 1.0, 1.5, 4.0, 30.0, 500.0]:
        assert restitution_tsuji(-b) == pytest.approx(rst._restitution_tsuji_exact(-b), abs=1e-10, rel=1e-8)
        if b < 1:
            assert restitution_tsuji(-b, clipped=False) == pytest.approx(
                rst._restitution_tsuji_exact(-b, clipped=False), abs=1e-10)
    assert restitution_tsuji(-1.0) == pytest.approx(math.exp(-2.0), abs=1e-11)  # critical case


def test_tsuji_forward_converged():
    # tighter tolerance changes nothing at 1e-9; an independent RK4 agrees to 1e-8
    for b in [0.05, 0.3, 1.2]:
        c = math.sqrt(5) * b
        e_ref = rst._restitution(("tsuji", c), True, 1e-13)
        assert restitution_tsuji(-b) == pytest.approx(e_ref, abs=1e-10)
        assert rk4_impact(tsuji_force(c), 1.0, 1.0, 1.0)["e"] == pytest.approx(e_ref, abs=1e-8)


def test_beta_no_tension_roundtrip():
    for e in E_ROUNDTRIP:
        b = beta_no_tension(e)
        assert b < beta_tension(e) < 0  # clipping needs more damping
        assert restitution_tsuji(b) == pytest.approx(e, abs=1e-9)
    for e in [1e-6, 1e-3, 0.999, 1 - 1e-9]:
        assert rst._restitution_tsuji_exact(beta_no_tension(e)) == pytest.approx(e, rel=1e-12)


def test_force_stays_zero_after_clipped_exit():
    # After F first hits 0 the raw force x^{3/2} + D x' stays <= 0 (x shrinks at
    # constant speed), so the overlap closes in free flight and e = speed at F = 0.
    for e in [0.1, 0.5, 0.9]:
        for force, e_mod in [(tsuji_force(math.sqrt(5) * -beta_no_tension(e)), e),
                             (visc_force(zeta_viscous(e)), e)]:
            r = rk4_impact(force, 1.0, 1.0, 1.0)
            assert r["f_after"] <= 0.0
            assert -r["v_clip"] == pytest.approx(r["e"], abs=1e-8)
            assert r["e"] == pytest.approx(e_mod, abs=1e-7)
            # impulse identity (3.4): integral of max(F, 0) = m v (1 + e_clip)
            assert r["imp_pos"] == pytest.approx(1 + e, abs=1e-6)


def test_tensile_impulse_fractions_3_4():
    # LIGGGHTS beta with tension: integral F^- dt / integral F dt (3.4)
    for e, frac in [(0.3, 0.0747), (0.5, 0.0335), (0.7, 0.0107), (0.9, 0.0011)]:
        r = rk4_impact(tsuji_force(math.sqrt(5) * -beta_tension(e)), 1.0, 1.0, 1.0, clipped=False)
        assert r["e"] == pytest.approx(e, abs=1e-5)
        assert -r["imp_neg"] / (r["imp_pos"] + r["imp_neg"]) == pytest.approx(frac, abs=1e-4)
        assert -r["imp_neg"] == pytest.approx(TABLE_CLIPPED[e] - e, abs=1e-4)  # = e_clip - e


def test_dimensional_reduction_al_oxide():
    # Al oxide sphere on a rigid plane; gamma_n from 3.1 with beta_no_tension(0.5)
    R, Es, m = 2.5e-3, 4.012e11, 2.618e-4
    k = 4 / 3 * Es * math.sqrt(R)
    beta = beta_no_tension(0.5)

    def force(d, dd):
        sn = 2 * Es * math.sqrt(R * d)
        return k * d ** 1.5 + 2 * math.sqrt(5 / 6) * abs(beta) * math.sqrt(sn * m) * dd

    for v in [0.39, 3.9, 39.0]:  # Tsuji: e independent of speed (3.3)
        T = (m * v * v / k) ** 0.4 / v
        assert rk4_impact(force, m, v, T)["e"] == pytest.approx(0.5, abs=1e-5)


# ---- constant viscous dashpot -------------------------------------------------

def test_zeta_viscous_roundtrip_and_forward_converged():
    for e in E_ROUNDTRIP:
        assert restitution_viscous(zeta_viscous(e)) == pytest.approx(e, abs=1e-9)
    for e in [1e-6, 1e-3, 0.999, 1 - 1e-9]:
        assert rst._restitution(("visc", zeta_viscous(e)), True, 1e-13) == pytest.approx(e, abs=1e-10, rel=1e-6)
    for z in [0.05, 0.5, 3.0]:
        e_ref = rst._restitution(("visc", z), True, 1e-13)
        assert restitution_viscous(z) == pytest.approx(e_ref, abs=1e-10)
        assert rk4_impact(visc_force(z), 1.0, 1.0, 1.0)["e"] == pytest.approx(e_ref, abs=1e-8)


def test_viscous_velocity_dependence_3_3():
    # zeta = gamma (m*/k)^{2/5} v^{-1/5}: tune to e = 0.5 at v_ref, then change v.
    z_ref = zeta_viscous(0.5)
    e_clip = {r: restitution_viscous(z_ref * r ** -0.2) for r in (0.1, 10.0)}
    # Clipped contact (what the code uses), checked by the independent RK4:
    for r, e in e_clip.items():
        assert rk4_impact(visc_force(z_ref * r ** -0.2), 1.0, 1.0, 1.0)["e"] == pytest.approx(e, abs=1e-8)
    assert e_clip[0.1] == pytest.approx(0.3533, abs=1e-4)
    assert e_clip[10.0] == pytest.approx(0.6345, abs=1e-4)
    # Table 3.3 (0.089, 0.303, 0.657, 0.771) is the TENSION-ALLOWED dashpot
    # (independent RK4, tension allowed; zeta tuned to 0.5 by a secant):
    def e_t(z):
        return rk4_impact(visc_force(z), 1.0, 1.0, 1.0, clipped=False, h_rel=1e-3)["e"]

    z0, z1 = 0.3, 0.4
    f0, f1 = e_t(z0) - 0.5, e_t(z1) - 0.5
    while abs(f1) > 1e-7:
        z0, z1, f0 = z1, z1 - f1 * (z1 - z0) / (f1 - f0), f1
        f1 = e_t(z1) - 0.5
    for r, e in [(0.01, 0.089), (0.1, 0.303), (10.0, 0.657), (100.0, 0.771)]:
        assert e_t(z1 * r ** -0.2) == pytest.approx(e, abs=2e-3)


def test_viscous_dimensional_scaling():
    # Same physical gamma at 10x the speed gives restitution_viscous(zeta_ref * 10^{-1/5})
    R, Es, m, v_ref = 2.5e-3, 4.012e11, 2.618e-4, 3.9
    k = 4 / 3 * Es * math.sqrt(R)
    z_ref = zeta_viscous(0.5)
    gamma = z_ref * (k / m) ** 0.4 * v_ref ** 0.2  # 1/s
    for v, e in [(v_ref, 0.5), (10 * v_ref, restitution_viscous(z_ref * 10 ** -0.2))]:
        T = (m * v * v / k) ** 0.4 / v
        r = rk4_impact(lambda d, dd: k * d ** 1.5 + gamma * m * dd, m, v, T)
        assert r["e"] == pytest.approx(e, abs=1e-7)


# ---- API contract ---------------------------------------------------------------

@pytest.mark.parametrize("fn", [beta_tension, beta_no_tension, zeta_viscous])
@pytest.mark.parametrize("bad", [0.0, 1.2, float("nan"), -0.3, float("inf")])
def test_bad_restitution_rejected(fn, bad):
    with pytest.raises(ValueError, match=r"restitution.*\(0, 1\]") as err:
        fn(bad)
    assert repr(bad) in str(err.value)


def test_elastic_limit():
    assert beta_tension(1.0) == beta_no_tension(1.0) == zeta_viscous(1.0) == 0.0
    assert restitution_tsuji(0.0) == restitution_viscous(0.0) == 1.0
    assert restitution_tsuji(0.0, clipped=False) == 1.0
    assert restitution_tsuji(-1.0, clipped=False) == 0.0  # never separates
    with pytest.raises(ValueError, match="zeta"):
        restitution_viscous(-1.0)


def test_inverse_is_fast():
    # once per material pair at build time: < 50 ms a call (fresh e, no result cache)
    rst._visc_table.cache_clear()
    rst._zeta_inverse.cache_clear()
    t0 = time.perf_counter()
    zeta_viscous(0.61)
    cold = time.perf_counter() - t0
    warm = []
    for e in (0.15, 0.45, 0.85):
        t0 = time.perf_counter()
        beta_no_tension(e)
        zeta_viscous(e)
        warm.append(time.perf_counter() - t0)
    assert sorted(warm)[1] < 0.05
    assert cold < 0.1  # typically ~30 ms; loose for slow CI machines
