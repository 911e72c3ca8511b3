"""The demo scene: a few hundred spheres dropped in layers into an open box, written as USD.

    python examples/drop_pile.py [--out drop.usdc] [--nx 6] [--layers 8] [--duration 1.5]

Same as ``warp-dem demo``. Prints the summary and the final kinetic energy and pile height.
"""

import argparse

import numpy as np

import warp_dem as wd
from warp_dem.record import record, summary_line
from warp_dem.scenes import drop_scene


def run(out="drop.usdc", nx=6, layers=8, duration=1.5, fps=60.0, progress=True):
    scene = drop_scene(nx=nx, layers=layers)
    sim = wd.Simulation(scene)
    summary = record(sim, out, duration, fps, progress=progress)
    return sim, summary


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="drop.usdc")
    p.add_argument("--nx", type=int, default=6)
    p.add_argument("--layers", type=int, default=8)
    p.add_argument("--duration", type=float, default=1.5)
    a = p.parse_args(argv)
    sim, summary = run(a.out, a.nx, a.layers, a.duration)
    print(summary_line(summary))
    z = sim.get("positions")[:, 2]
    print(f"kinetic energy {sim.kinetic_energy():.3e} J, pile top {z.max():.4f} m, lowest centre {z.min():.4f} m")
    return sim, summary


if __name__ == "__main__":
    main()
