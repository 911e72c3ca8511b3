"""Chung & Ooi (2011) single-contact benchmarks (physics-reference §1-§2), float64, gravity 0.

Cases and measurements live in ``warp_dem.validation.chung_ooi``; this file states the tolerances.
Time steps are fractions of the elastic Hertz contact time t_c at the impact's normal speed:
t_c/100 for tests 1, 2, 4 and 7, t_c/200 for test 3 (the half-step dashpot makes e first order in dt;
over the phase of contact start within a step, |e_out - e_in| reaches 2.9e-3 at t_c/100 for e = 0.2,
1.4e-3 at t_c/200).
"""

import math

import numpy as np
import pytest

from warp_dem.validation import chung_ooi as co

ELASTIC_DT = 1 / 100  # tests 1, 2
RESTITUTION_DT = 1 / 200  # test 3
OBLIQUE_DT = 1 / 100  # test 4
SPIN_DT = 1 / 100  # test 7
TABLE_ROUNDING = 5e-4  # the §1.3 table prints 4-5 significant figures


# --- analytical references -----------------------------------------------------------------------------

def test_table_1_3_is_reproduced_by_the_formulas():
    for row, quantities in co.table_check().items():
        for name, (formula, printed) in quantities.items():
            assert formula == pytest.approx(printed, rel=TABLE_ROUNDING), (row, name)


def test_hertz_reference_is_self_consistent():
    ref = co.pair_reference(co.SOLIDS["glass"], 0.010, 20.0)
    # energy: 1/2 m* v^2 = 2/5 k delta_max^(5/2); t_c = 2.94328 delta_max / v (§2). The constant is written
    # out on purpose, not imported from warp_dem.timestep (HERTZ_CONSTANT): an independent check of it
    assert 0.5 * ref.m_eff * ref.speed**2 == pytest.approx(0.4 * ref.stiffness * ref.delta_max**2.5, rel=1e-12)
    assert ref.contact_time == pytest.approx(2.94328 * ref.delta_max / ref.speed, rel=2e-5)
    assert ref.f_max == pytest.approx(ref.stiffness * ref.delta_max**1.5, rel=1e-12)


# --- tests 1 and 2: elastic normal impacts -------------------------------------------------------------

ELASTIC_CASES = {
    "T1 glass": (co.case1, "glass"),
    "T1 limestone": (co.case1, "limestone"),
    "T2 Al alloy": (co.case2, "al_alloy"),
    "T2 Mg alloy": (co.case2, "mg_alloy"),
}


@pytest.fixture(scope="module")
def elastic():
    return {row: fn(mat, dt_fraction=ELASTIC_DT) for row, (fn, mat) in ELASTIC_CASES.items()}


@pytest.mark.parametrize("row", list(ELASTIC_CASES))
def test_elastic_impact_matches_hertz(elastic, row):
    r = elastic[row]
    printed = co.TABLE_1_3[row][1]
    # the reference used is the §1.3 table's row
    assert r.reference.delta_max * 1e6 == pytest.approx(printed[2], rel=TABLE_ROUNDING)
    assert r.reference.f_max == pytest.approx(printed[3], rel=TABLE_ROUNDING)
    assert r.reference.contact_time * 1e6 == pytest.approx(printed[4], rel=TABLE_ROUNDING)
    assert 99 <= r.steps_in_contact <= 101
    for name in ("f_max", "f_max_sampled", "delta_max", "delta_max_sampled"):
        assert abs(r.rel(name)) < 2e-3, (name, r.rel(name))
    assert abs(r.rel("contact_time")) < 5e-3, r.rel("contact_time")
    assert abs(r.restitution - 1.0) < 1e-5, r.restitution - 1.0
    # the force reported in sim.state.forces is the Hertz force of the sampled overlap
    assert r.hertz_law_residual < 1e-6


@pytest.mark.parametrize("phase", np.linspace(0.05, 0.95, 7))
def test_elastic_impact_at_every_phase_of_the_step(phase):
    """The contact starts at a different point within a step; e = 1 must hold at each (§7)."""
    r = co.case1("glass", dt_fraction=ELASTIC_DT, gap_steps=float(phase))
    assert abs(r.restitution - 1.0) < 1e-5, r.restitution - 1.0
    assert abs(r.rel("contact_time")) < 5e-3
    assert abs(r.rel("delta_max")) < 2e-3 and abs(r.rel("f_max")) < 2e-3


def test_float64_normal_force_is_the_hertz_law_to_round_off(elastic):
    assert elastic["T1 glass"].hertz_law_residual < 1e-12


# --- test 3: restitution -------------------------------------------------------------------------------

@pytest.mark.parametrize("material", ["al_oxide", "cast_iron"])
@pytest.mark.parametrize("e_in", [0.2, 0.4, 0.6, 0.8])
def test_restitution_is_reproduced(material, e_in):
    """At t_c/200, for contacts starting anywhere within a step (12 phases)."""
    (row,) = co.restitution_study((material,), (e_in,), (RESTITUTION_DT,))
    assert row["max_error"] < 2e-3, row["errors"]


@pytest.mark.parametrize("material", ["al_oxide", "cast_iron"])
def test_restitution_is_independent_of_impact_speed(material):
    """One simulation setup (dt = t_c(10 m/s)/200) at 0.1, 1 and 10 m/s (§3.3)."""
    dt = co.speed_study_dt(material, RESTITUTION_DT, 10.0)
    e = [co.case3(material, 0.5, v, dt=dt).restitution for v in (0.1, 1.0, 10.0)]
    assert max(abs(x - 0.5) for x in e) < 2e-3, e
    assert max(e) - min(e) < 1e-3, e


def test_restitution_error_is_first_order_and_dissipative():
    """Dashpot at the half-step velocity (§7): averaged over the phase of contact start within a step,
    e_out < e_in and the error halves with dt (single phases can err either way)."""
    fractions = (1 / 50, 1 / 100, 1 / 200)
    rows = co.restitution_study(materials=("al_oxide",), restitutions=(0.2, 0.5, 0.8), dt_fractions=fractions)
    for e in (0.2, 0.5, 0.8):
        err = [r["mean_error"] for r in rows if r["e_in"] == e]
        assert all(x < 0 for x in err), err
        for coarse, fine in zip(err, err[1:]):
            assert 1.7 < coarse / fine < 2.4, err


# --- test 4: oblique impact on a rigid plane -----------------------------------------------------------

@pytest.fixture(scope="module")
def oblique():
    return [co.case4(theta, dt_fraction=OBLIQUE_DT) for theta in range(5, 90, 5)]


def test_oblique_impact_sliding_branch_matches_rigid_body(oblique):
    """theta >= 35 deg: friction is saturated through the contact, so §1.4 holds."""
    sliding = [r for r in oblique if r.theta >= 35]
    assert all(r.sliding for r in sliding)
    for r in sliding:
        assert r.e_t == pytest.approx(r.rigid_e_t, rel=5e-3), r.theta
        assert r.omega == pytest.approx(r.rigid_omega, rel=5e-3), r.theta
        assert r.rebound_angle == pytest.approx(r.rigid_rebound_angle, rel=5e-3), r.theta


def test_oblique_impact_obeys_coulomb_bound(oblique):
    """|J_t| <= mu J_n at every angle: spin and tangential loss bounded by the sliding values."""
    for r in oblique:
        assert abs(r.e_n - 0.98) < 1e-3
        th = math.radians(r.theta)
        mu1e = 0.092 * (1.0 + r.e_n)  # with the measured normal impulse
        assert 0.0 < r.omega <= 2.5 * mu1e * 3.9 * math.cos(th) / 0.0025 * (1 + 1e-9), r.theta
        assert 1.0 - r.e_t <= mu1e / math.tan(th) * (1 + 1e-9), r.theta


# --- test 7: two spheres with opposite spins -----------------------------------------------------------

@pytest.mark.parametrize("omega0", [0.175, 1.0, 21.0])
@pytest.mark.parametrize("direction,axis", [((1, 0, 0), (0, 0, 1)), ((0.3, -0.5, 0.81), (1.0, 0.2, 0.4))],
                         ids=["x_axis", "oblique_axes"])
def test_counter_spinning_spheres_do_not_slip(omega0, direction, axis):
    r = co.case7(omega0, dt_fraction=SPIN_DT, direction=direction, spin_axis=axis)
    assert r.tangential_velocity < 1e-10
    assert r.spin_error < 1e-10
    assert abs(r.e_n - 0.5) < 2e-3
