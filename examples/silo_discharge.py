"""A flat-bottomed silo: fill it, open the orifice, measure the discharge rate, record a USD.

    python examples/silo_discharge.py [--spheres 3000] [--orifice 0.012] [--out silo.usdc]

A square silo (side 40 mm, planes) stands on a floor plate with a square orifice (a mesh), closed by a
gate (a second mesh over the hole). A box fill settles with the gate shut; then ``set_wall(gate,
enabled=False)`` opens it, and an outlet box 30 mm below the floor removes what falls through. The
discharged mass against time (``sim.stats()``) gives the rate, fitted over the middle of the discharge.
"""

import argparse

import numpy as np

import warp_dem as wd
from warp_dem.record import record
from warp_dem.scenes.equipment import silo_scene


def run(spheres=3000, orifice=0.012, settle=0.3, discharge=0.5, out=None):
    s, gate = silo_scene(spheres=spheres, orifice=orifice)
    sim = wd.Simulation(s, check_every=250)
    sim.step(int(settle / sim.dt) // 250 * 250)
    sim.set_wall(gate, enabled=False)
    t0, times, masses = sim.time, [], []
    if out:
        record(sim, out, duration=discharge, fps=30.0)
    else:
        for _ in range(int(discharge / sim.dt) // 250):
            sim.step(250)
            times.append(sim.time - t0)
            masses.append(sim.stats()["removed_mass"])
    return sim, np.array(times), np.array(masses)


def rate(times, masses) -> float:
    """Discharge rate [kg/s]: a straight line through the removed mass between 20 % and 80 % of it."""
    lo, hi = 0.2 * masses[-1], 0.8 * masses[-1]
    sel = (masses >= lo) & (masses <= hi)
    return float(np.polyfit(times[sel], masses[sel], 1)[0]) if sel.sum() > 2 else float("nan")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spheres", type=int, default=3000)
    p.add_argument("--orifice", type=float, default=0.012, help="orifice side [m]")
    p.add_argument("--out", default=None, help="record the discharge to this USD file instead of timing it")
    a = p.parse_args(argv)
    sim, times, masses = run(a.spheres, a.orifice, out=a.out)
    st = sim.stats()
    if a.out:
        print(f"silo_discharge: {st['removed']} of {st['initial']} spheres discharged -> {a.out}")
        return st
    w = rate(times, masses)
    print(f"silo_discharge: {a.spheres} spheres, orifice {1e3 * a.orifice:.0f} mm: {st['removed']} discharged in "
          f"{times[-1]:.2f} s, steady rate {1e3 * w:.2f} g/s")
    return w


if __name__ == "__main__":
    main()
