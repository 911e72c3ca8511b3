"""A piston compressing a column of spheres: force against displacement, as a PNG (or CSV).

    python examples/piston.py [--spheres 400] [--speed 0.02] [--out piston.png]

Spheres settle in a square box of planes (side 12 mm); a piston (a plane facing down) starts 5 mm above
the bed and moves down at ``speed`` until it has travelled 7 mm, then stops. The force on the piston
(``sim.wall_loads()``) against its travel is written as a PNG when matplotlib is installed (the ``plot``
extra), else as CSV. At rest at the end, the floor carries the column's weight plus the piston's force.
"""

import argparse

import numpy as np

from warp_dem.scenes.equipment import piston_press as run


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spheres", type=int, default=400)
    p.add_argument("--speed", type=float, default=0.02, help="piston speed [m/s]")
    p.add_argument("--out", default="piston.png", help="PNG (or .csv) to write")
    a = p.parse_args(argv)
    d, f, weight, (floor, expected, sides) = run(a.spheres, a.speed)
    out = a.out
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(1e3 * d, f)
        ax.set_xlabel("piston travel [mm]")
        ax.set_ylabel("force on the piston [N]")
        fig.tight_layout()
        fig.savefig(out, dpi=120)
    except ImportError:
        out = out.rsplit(".", 1)[0] + ".csv"
        np.savetxt(out, np.c_[d, f], delimiter=",", header="travel_m,force_N", comments="")
    print(f"piston: peak force {f.max():.4g} N at {1e3 * d[np.argmax(f)]:.2f} mm; at rest the floor carries "
          f"{floor:.4g} N = weight {weight:.4g} N + piston {expected - weight:.4g} N - side walls {sides:.4g} N "
          f"-> {out}")
    return d, f


if __name__ == "__main__":
    main()
