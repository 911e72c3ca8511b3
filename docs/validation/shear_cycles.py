"""A long sheared-and-loaded contact (issue 15): the energy balance of each tangential form over 10^4 cycles.

    python docs/validation/shear_cycles.py        # writes docs/validation/shear_cycles.json, prints a table

A sphere on a plate (the objectivity contact of ``warp_dem.validation.objectivity``: R* = 5 mm, E = 70 GPa,
nu = 0.25, mu = 0.5, e = 1 so no dashpot dissipates) whose overlap oscillates, delta = delta0 (1 - 0.5 sin wt),
while the plate moves tangentially a quarter period out of phase about a mean displacement,
s = A (1 - cos wt)/2 (from the contact's start, s = 0), 100 steps a cycle, 10^4 cycles. (About a zero mean, s = A cos wt, the loop in
(delta, s^2) that decides the total form's energy encloses no area; the offset gives it one, traversed in
the sense in which the total form gains energy: it stores s^2 k_t/2 at fixed s and releases it at a
higher k_t.) Two amplitudes: A = 0.3 of the slip distance mu F_n(delta0)/k_t(delta0) (the contact sticks
throughout) and A = 1.2 (it slides over part of each cycle). The pair law is called step after step from
one test kernel (``objectivity.run_sequence``), in float64.

Reported per form: the work the plate puts into the contact, sum -(F_k-1 + F_k)/2 . v_t dt, over all
cycles; the stored tangential energy |F_t|^2/(2 k_t) at the end; and the energy created, stored minus work
in (positive: the contact is an energy source). Elastic normal energy returns exactly over each cycle
and is left out.
"""

import json
import math
from pathlib import Path

import numpy as np

from warp_dem.validation import objectivity as obj

CYCLES, PER_CYCLE = 10_000, 100


def run(form: str, amplitude: float) -> dict:
    c = obj._contact(1.0)
    d0 = obj.OVERLAP
    k_n = 4.0 / 3.0 * c["youngs"] * math.sqrt(c["r_eff"])
    slip = obj.FRICTION * k_n * d0**1.5 / (8.0 * c["shear"] * math.sqrt(c["r_eff"] * d0))
    phase = 2.0 * np.pi * np.arange(CYCLES * PER_CYCLE + 1) / PER_CYCLE
    delta = d0 * (1.0 - 0.5 * np.sin(phase))
    s = amplitude * slip * 0.5 * (1.0 - np.cos(phase))
    rate_n, rate_t = np.diff(delta) / obj.DT, np.diff(s) / obj.DT  # the drift's rates, as in a simulation
    v_c = np.c_[rate_t, np.zeros_like(rate_t), rate_n]
    out = obj.run_sequence(np.tile([0.0, 0.0, 1.0], (len(v_c), 1)), delta[1:], v_c, restitution=1.0,
                           tangential=form)
    f = np.vstack([np.zeros(3), out["f_t"]])
    work = float(-np.sum(0.5 * (f[1:, 0] + f[:-1, 0]) * rate_t * obj.DT))
    k_t = 8.0 * c["shear"] * math.sqrt(c["r_eff"] * delta[-1])
    stored = float(np.sum(out["f_t"][-1] ** 2) / (2.0 * k_t))
    scale = 0.5 * 8.0 * c["shear"] * math.sqrt(c["r_eff"] * d0) * (amplitude * slip) ** 2  # k_t0 A^2/2
    return {"form": form, "amplitude": amplitude, "work_in": work, "stored_end": stored,
            "created": stored - work, "created_per_cycle_over_kA2": (stored - work) / CYCLES / scale,
            "max_cap_fraction": float(np.max(np.linalg.norm(out["f_t"], axis=1) / (obj.FRICTION * out["f_n"])))}


def main():
    rows = [run(form, a) for a in (0.3, 1.2) for form in ("incremental", "total")]
    Path(__file__).with_name("shear_cycles.json").write_text(json.dumps({"cycles": CYCLES, "per_cycle": PER_CYCLE,
                                                                         "rows": rows}, indent=1))
    print(f"{CYCLES} cycles of {PER_CYCLE} steps; energies in J")
    print(f"{'form':12s} {'A/slip':>6s} {'work in':>11s} {'stored end':>11s} {'created':>11s} "
          f"{'created/cycle/(k A^2/2)':>24s} {'max |F_t|/mu F_n':>17s}")
    for r in rows:
        print(f"{r['form']:12s} {r['amplitude']:6.1f} {r['work_in']:11.4g} {r['stored_end']:11.4g} {r['created']:11.4g} "
              f"{r['created_per_cycle_over_kA2']:24.4g} {r['max_cap_fraction']:17.3f}")


if __name__ == "__main__":
    main()
