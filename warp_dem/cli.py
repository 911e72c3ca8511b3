"""The ``warp-dem`` command line."""

import argparse
import sys


def _demo(args) -> int:
    from .record import record, summary_line
    from .scenes import drop_scene
    from .simulation import Simulation

    scene = drop_scene(nx=args.nx, layers=args.layers)
    sim = Simulation(scene, precision=args.precision)
    s = record(sim, args.out, args.duration, args.fps, progress=not args.quiet)
    print("demo: " + summary_line(s))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="warp-dem", description="Hertz-Mindlin DEM for spheres on NVIDIA Warp.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("demo", help="drop a few hundred spheres into a box and write a USD animation",
                       description="Run the built-in drop test (nx*nx*layers spheres falling in layers into "
                                   "an open box) and write it as a UsdGeom.PointInstancer animation.")
    d.add_argument("--out", default="drop.usdc", help="output file, .usdc (binary) or .usda (text) [drop.usdc]")
    d.add_argument("--duration", type=float, default=1.5, help="simulated seconds [1.5]")
    d.add_argument("--fps", type=float, default=60.0, help="frames per simulated second [60]")
    d.add_argument("--nx", type=int, default=6, help="spheres per side of each layer [6]")
    d.add_argument("--layers", type=int, default=8, help="number of layers [8]")
    d.add_argument("--precision", choices=["float32", "float64"], default="float32", help="[float32]")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_demo)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:  # bad input: a clear message, no traceback
        print(f"warp-dem {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
