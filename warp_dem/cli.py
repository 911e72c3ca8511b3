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


def _bench(args) -> int:
    import json

    from .bench import format_bench, run_bench

    options = {"use_graph": not args.no_graph}
    if args.skin is not None:
        options["skin"] = args.skin
    r = run_bench(args.particles, args.steps, args.precision, args.device, profile_steps=args.profile, **options)
    print(json.dumps(r) if args.json else format_bench(r))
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
    b = sub.add_parser("bench", help="time the pour benchmark (spheres settling into a box)",
                       description="Run the pour benchmark (radius 1 mm spheres from a jittered lattice settling "
                                   "into an open box, dt 2.4e-5 s) after a warm-up, and print particle-steps per "
                                   "second, contacts per second, rebuilds and memory.")
    b.add_argument("--particles", type=int, default=10_000,
                   help="1000, 10000, 50000, 100000 or 1000000 use the benchmark's lattices [10000]")
    b.add_argument("--steps", type=int, default=15_000, help="timed steps [15000, the full pour]")
    b.add_argument("--precision", choices=["float32", "float64"], default="float32", help="[float32]")
    b.add_argument("--device", default="cpu", help="Warp device, e.g. cpu or cuda:0 [cpu]")
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.add_argument("--profile", type=int, nargs="?", const=200, default=0, metavar="STEPS",
                   help="also time each kernel over STEPS eager steps after the timed run [200]")
    b.add_argument("--skin", type=float, default=None,
                   help="neighbour-list skin [m]; 0 rebuilds the list every step [0.2 x radius]")
    b.add_argument("--no-graph", action="store_true", help="launch kernels one by one instead of a captured graph")
    b.set_defaults(func=_bench)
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
