"""Pour spheres from an inlet into a box with an open drain, and record it as a USD animation.

    python examples/pour_inlet.py [--count 2000] [--duration 0.6] [--out pour_inlet.usdc]

Polydisperse glass beads (radii 1.5-2.5 mm, uniform) enter a 60 mm box from a slab near its top at
``count / 0.3 s`` for 0.3 s, fall onto the floor and pile up; a drain box below a hole in one corner
removes those that reach it. The viewer shows them appearing at the frame they enter and vanishing at
the frame they leave (the file's per-frame ids). Prints the bookkeeping: inserted, removed, active.
"""

import argparse

import warp_dem as wd
from warp_dem.record import record, summary_line

GLASS = wd.Material(density=2500.0, youngs_modulus=5e6, poisson_ratio=0.25, restitution=0.6, friction=0.4,
                    rolling_friction=0.02)
STEEL = wd.Material(density=7800.0, youngs_modulus=2e7, poisson_ratio=0.3, restitution=0.8, friction=0.3)
SIDE = 0.06  # m, the box's width
HEIGHT = 0.12  # m, the inlet's top


def scene(count: int = 2000, seed: int = 7) -> wd.Scene:
    s = wd.Scene(gravity=(0.0, 0.0, -9.81))
    s.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), material=STEEL)
    for point, normal in [((0, 0, 0), (1, 0, 0)), ((SIDE, 0, 0), (-1, 0, 0)), ((0, 0, 0), (0, 1, 0)),
                          ((0, SIDE, 0), (0, -1, 0))]:
        s.add_plane(point, normal, material=STEEL)
    s.add_inlet(lower=(0.005, 0.005, HEIGHT - 0.02), upper=(SIDE - 0.005, SIDE - 0.005, HEIGHT),
                radii=wd.Radii.uniform(1.5e-3, 2.5e-3), material=GLASS, count=count, start=0.0, stop=0.3,
                velocity=(0.0, 0.0, -0.3), velocity_spread=0.05, seed=seed)
    s.set_domain((-0.01, -0.01, -0.01), (SIDE + 0.01, SIDE + 0.01, HEIGHT + 0.01))
    # the drain: spheres whose centres come within 3 mm of the floor in one corner leave the run there
    s.add_outlet((0.0, 0.0, 0.0), (0.015, 0.015, 0.003))
    return s


def run(count=2000, duration=0.6, out="pour_inlet.usdc", fps=60.0):
    sim = wd.Simulation(scene(count), check_every=200)
    summary = record(sim, out, duration=duration, fps=fps)
    return sim, summary


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=2000, help="spheres the inlet inserts [2000]")
    p.add_argument("--duration", type=float, default=0.6, help="simulated seconds [0.6]")
    p.add_argument("--out", default="pour_inlet.usdc", help="USD file to write [pour_inlet.usdc]")
    a = p.parse_args(argv)
    sim, summary = run(a.count, a.duration, a.out)
    st = sim.stats()
    print(summary_line(summary))
    print(f"pour_inlet: {st['inserted']} inserted, {st['removed']} removed through the drain, {st['active']} in the "
          f"box at t = {sim.time:.3f} s ({st['active_mass'] * 1e3:.2f} g); shortfall {st['shortfall']}")
    return sim, summary


if __name__ == "__main__":
    main()
