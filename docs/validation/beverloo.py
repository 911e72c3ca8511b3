"""Silo discharge against the Beverloo law, over three orifice sizes (issue 11, §5).

    python docs/validation/beverloo.py            # writes docs/validation/beverloo.json and prints a table
    python docs/validation/beverloo.py steady     # one orifice for longer: the rate while the fill drops
    python docs/validation/beverloo.py square     # square orifices of side L, five sizes (beverloo_square.json)
    python docs/validation/beverloo.py square-wide   # square, three sizes, a silo 56 mm wide (beverloo_square_wide.json)
    python docs/validation/beverloo.py steady-square # the wide silo's 9 mm square orifice for 1 s (beverloo_steady_square.json)

A flat-bottomed square silo (side 32 mm, planes) on a plate with a circular orifice of diameter D (a
48-gon in a mesh), gated until the loose fill has settled, then opened
(``warp_dem.scenes.equipment.silo_scene(round_orifice=True)``); 12,000 glass-like beads of diameter
d = 1.5 mm (E = 5 MPa, e = 0.5, mu = 0.5, mu_r = 0.05). The steady rate W is
the slope of the discharged mass between 20 % and 80 % of what leaves in the window; its constancy while
the fill drops (Janssen: the pressure at the orifice saturates) is the ratio of the rates over the first
and second halves of that range.

Beverloo (1961): W = C rho_b sqrt(g) (D - k d)^(5/2), with rho_b the bed's bulk density. W^(2/5) is then
linear in D: a straight-line fit over the orifices gives C and k. A square orifice of side L follows the
same law written with the orifice's area and hydraulic diameter, both reduced by the empty annulus k d
(Nedderman 1992, §10.3: W ~ rho_b sqrt(g) A' sqrt(D_h')): for a circle A' sqrt(D_h') = (pi/4)(D - k d)^(5/2),
for a square (L - k d)^(5/2), so W = (4/pi) C rho_b sqrt(g) (L - k d)^(5/2) with the same C and k.
The 32 mm silo is too narrow for that law at these sizes (Nedderman: the rate is independent of the
silo only where its width exceeds the orifice by 30 d; here by 14-16 d): its five square orifices fit
C = 0.42, k = 0.96. The 56 mm silo of ``square-wide`` (24,000 spheres, a 24 mm fill) meets the
condition, and its three orifices fit C = 0.567, k = 1.49. Its 9 mm orifice discharged for 1 s
(``steady-square``, four slices of 0.25 s) at 8.71 g/s in the first slice (the flow starting), then 11.45,
11.82 and 11.68 g/s (within +-1.6 %) while about a tenth of the fill's mass left. Published ranges
(Nedderman, *Statics and Kinematics of Granular Materials*, 1992, §10.3): C = 0.55 to 0.65, k = 1.2 to
3 (about 1.5 for spheres). With D/d of 5 to 8 these orifices sit where the law starts to hold.
"""

import json
from pathlib import Path

import numpy as np

from warp_dem import Simulation
from warp_dem.scenes.equipment import silo_scene

HALF, RADIUS, SPHERES = 0.016, 0.75e-3, 12000
SIDES = (0.0075, 0.009, 0.0105)  # m, orifice diameters: D/d = 5, 6, 7; the silo is 3 D wide or more
SQUARE_SIDES = (0.0075, 0.00825, 0.009, 0.00975, 0.0105)  # m, sides L: L/d = 5 to 7 in five steps


WIDE_HALF, WIDE_SPHERES = 0.028, 24000  # a 56 mm silo: (width - L) >= 30 d for every L, a 24 mm fill


def discharge(side: float, settle: float = 0.4, window: float = 0.3, round_orifice: bool = True, half: float = HALF,
              spheres: int = SPHERES) -> dict:
    s, gate = silo_scene(spheres=spheres, orifice=side, half=half, radius=RADIUS, round_orifice=round_orifice)
    sim = Simulation(s, check_every=200, max_wall_triangles=96)  # the gate is a fan of 48 triangles
    sim.step(int(settle / sim.dt) // 200 * 200)
    x, r = sim.get("positions"), sim.get("radii")
    height = float(np.percentile(x[:, 2] + r, 99))
    rho_b = float(np.sum(sim.model.mass_np[:sim.num_active])) / ((2 * half) ** 2 * height)  # bulk density
    sim.set_wall(gate, enabled=False)
    t0, times, masses = sim.time, [], []
    for _ in range(int(window / sim.dt) // 200):
        sim.step(200)
        times.append(sim.time - t0)
        masses.append(sim.stats()["removed_mass"])
    t, m = np.array(times), np.array(masses)
    lo, mid, hi = 0.2 * m[-1], 0.5 * m[-1], 0.8 * m[-1]
    fit = lambda a, b: float(np.polyfit(t[(m >= a) & (m <= b)], m[(m >= a) & (m <= b)], 1)[0])  # noqa: E731
    return {"side": side, "rate": fit(lo, hi), "first_half": fit(lo, mid), "second_half": fit(mid, hi),
            "bulk_density": rho_b, "fill_height": height, "discharged": int(sim.stats()["removed"])}


def main(round_orifice: bool = True, wide: bool = False):
    sides, window = (SIDES, 0.3) if round_orifice or wide else (SQUARE_SIDES, 0.4)
    half, spheres = (WIDE_HALF, WIDE_SPHERES) if wide else (HALF, SPHERES)
    runs = []
    for side in sides:
        runs.append(discharge(side, window=window, round_orifice=round_orifice, half=half, spheres=spheres))
        print(f"L = {1e3 * side:.2f} mm: W = {1e3 * runs[-1]['rate']:.2f} g/s", flush=True)
    d = 2 * RADIUS
    D = np.array([r["side"] for r in runs])
    W = np.array([r["rate"] for r in runs])
    rho_b = float(np.mean([r["bulk_density"] for r in runs]))
    slope, intercept = np.polyfit(D, W**0.4, 1)
    C = slope**2.5 / (rho_b * np.sqrt(9.81)) * (1.0 if round_orifice else np.pi / 4.0)  # see the docstring
    k = -intercept / (slope * d)
    out = {"runs": runs, "C": float(C), "k": float(k), "bulk_density": rho_b, "C_range": [0.55, 0.65],
           "k_range": [1.2, 3.0]}
    out["orifice"] = "round, diameter D" if round_orifice else "square, side L: W = (4/pi) C rho_b sqrt(g) (L - k d)^(5/2)"
    out["silo"] = {"width": 2 * half, "spheres": spheres}
    name = "beverloo.json" if round_orifice else ("beverloo_square_wide.json" if wide else "beverloo_square.json")
    Path(__file__).with_name(name).write_text(json.dumps(out, indent=1))
    for r in runs:
        print(f"D = {1e3 * r['side']:.1f} mm (D/d = {r['side'] / d:.1f}): W = {1e3 * r['rate']:.2f} g/s, first/second "
              f"half {r['first_half'] / r['second_half']:.3f}, {r['discharged']} discharged, fill {1e3 * r['fill_height']:.0f} mm")
    print(f"Beverloo fit: C = {C:.3f} (published 0.55-0.65), k = {k:.2f} (1.2-3), bulk density {rho_b:.0f} kg/m^3")


def steady(side: float = 0.0105, window: float = 1.2, parts: int = 4, round_orifice: bool = True, half: float = HALF,
           spheres: int = SPHERES, name: str = "beverloo_steady.json"):
    """The rate over ``parts`` equal slices of a long discharge, with the fill height at each slice's
    start: Janssen saturation means the rate does not follow the fill down."""
    s, gate = silo_scene(spheres=spheres, orifice=side, half=half, radius=RADIUS, round_orifice=round_orifice)
    sim = Simulation(s, check_every=200, max_wall_triangles=96)
    sim.step(int(0.4 / sim.dt) // 200 * 200)
    sim.set_wall(gate, enabled=False)
    rows = []
    per = int(window / parts / sim.dt) // 200 * 200
    for k in range(parts):
        x, r = sim.get("positions"), sim.get("radii")
        inside = x[:, 2] > 0
        height = float(np.percentile((x[:, 2] + r)[inside], 99))
        m0, t0 = sim.stats()["removed_mass"], sim.time
        sim.step(per)
        rows.append({"fill_height": height, "rate": (sim.stats()["removed_mass"] - m0) / (sim.time - t0)})
        print(f"slice {k}: fill {1e3 * height:.1f} mm, rate {1e3 * rows[-1]['rate']:.2f} g/s", flush=True)
    Path(__file__).with_name(name).write_text(json.dumps({"side": side, "round": round_orifice, "silo_width": 2 * half,
                                                          "spheres": spheres, "slices": rows}, indent=1))


if __name__ == "__main__":
    import sys

    {"steady": steady, "square": lambda: main(round_orifice=False),
     "square-wide": lambda: main(round_orifice=False, wide=True),
     "steady-square": lambda: steady(0.009, 1.0, 4, False, WIDE_HALF, WIDE_SPHERES, "beverloo_steady_square.json"),
     }.get(sys.argv[1] if sys.argv[1:] else "", main)()
