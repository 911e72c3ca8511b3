"""Spheres poured from an inlet into a hopper loaded from a mesh file (assets/hopper.stl), onto a floor.

    python examples/hopper.py [--count 400] [--duration 0.5] [--out hopper.usdc]

The hopper is an STL made by this project (``assets/make_hopper.py``: a square funnel, 40 mm across
at the top, 12 mm outlet, walls at 60 degrees); ``wd.load_mesh`` reads it (welding its corners) and the
scene uses it as a wall. Beads of 2.5 mm radius enter above it, run down its sloping walls, leave through
the outlet and heap on the floor 20 mm below it. Prints how many have passed through.
"""

import argparse
from pathlib import Path

import warp_dem as wd
from warp_dem.record import record

ASSET = Path(__file__).resolve().parents[1] / "assets" / "hopper.stl"
BEADS = wd.Material(density=2500.0, youngs_modulus=5e6, poisson_ratio=0.3, restitution=0.5, friction=0.3)


def scene(count=400):
    v, t = wd.load_mesh(ASSET)
    s = wd.Scene()
    s.add_mesh(v, t, material=BEADS, name="hopper")
    s.add_plane((0.0, 0.0, float(v[:, 2].min()) - 0.02), (0.0, 0.0, 1.0), material=BEADS)
    s.add_inlet((-0.015, -0.015, 0.062), (0.015, 0.015, 0.075), 0.0025, BEADS, count=count, stop=0.25,
                velocity=(0.0, 0.0, -0.3), seed=2)
    return s


def run(count=400, duration=0.5, out=None):
    sim = wd.Simulation(scene(count), check_every=200)
    if out:
        record(sim, out, duration=duration, fps=30.0)
    else:
        sim.step(int(duration / sim.dt) // 200 * 200)
    below = int((sim.get("positions")[:, 2] < wd.load_mesh(ASSET)[0][:, 2].min()).sum())
    return sim, below


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--count", type=int, default=400)
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--out", default="hopper.usdc")
    a = p.parse_args(argv)
    sim, below = run(a.count, a.duration, a.out)
    print(f"hopper: {sim.stats()['inserted']} inserted, {below} through the outlet onto the floor at t = "
          f"{sim.time:.3f} s -> {a.out}")
    return below


if __name__ == "__main__":
    main()
