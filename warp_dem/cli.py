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

    options = {"use_graph": not args.no_graph, "specialize": not args.general}
    if args.skin is not None:
        options["skin"] = args.skin
    r = run_bench(args.particles, args.steps, args.precision, args.device, profile_steps=args.profile,
                  scene=args.scene, **options)
    print(json.dumps(r) if args.json else format_bench(r))
    return 0


def _validate(args) -> int:
    from .validation import suite

    flags = [("--quick", args.quick), ("--no-float32", args.no_float32)]
    command = " ".join(["warp-dem validate"] + [f for f, on in flags if on]
                       + [f"{f} {p}" for f, p in (("--report", args.report), ("--json", args.json)) if p])
    progress = None if args.quiet else (lambda text: print(f"  {text}", file=sys.stderr, flush=True))
    result = suite.run_suite(quick=args.quick, with_float32=not args.no_float32, progress=progress,
                             command=command)
    print(suite.format_table(result["rows"]))
    print(suite.summary_line(result["summary"]))
    if args.json:
        suite.write_json(result, args.json)
        print(f"validate: wrote {args.json}")
    if args.report:
        from .validation.report import write_report

        for line in write_report(result, args.report):
            print(f"validate: {line}")
    return 0 if result["summary"]["passed"] else 1


def _tradeoff(args) -> int:
    from .tradeoff import run_tradeoff

    if args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs} is out of range; allowed: >= 1")
    command = f"warp-dem tradeoff{' --quick' if args.quick else ''} --out {args.out} --jobs {args.jobs}"
    progress = None if args.quiet else (lambda text: print(f"  {text}", file=sys.stderr, flush=True))
    r = run_tradeoff(args.out, quick=args.quick, jobs=args.jobs, progress=progress, command=command)
    from .tradeoff.report import stats_for_print

    print(f"tradeoff: {len(r['rows'])} runs in {r['seconds']:.0f} s ({stats_for_print(r['rows'])})")
    for name in r["files"]:
        print(f"tradeoff: wrote {args.out}/{name}")
    if not any(n.endswith(".png") for n in r["files"]):
        print("tradeoff: no charts (matplotlib missing): pip install 'warp-dem[plot]'")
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
                   help="neighbour-list skin [m]; 0 rebuilds the list every step [0.4 x radius]")
    b.add_argument("--no-graph", action="store_true", help="launch kernels one by one instead of a captured graph")
    b.add_argument("--scene", choices=["pour", "gas", "cluster"], default="pour",
                   help="pour: the benchmark; gas: elastic frictionless spheres in a closed box, no gravity; "
                        "cluster: frictional spheres colliding, no walls, no gravity [pour]")
    b.add_argument("--general", action="store_true",
                   help="compile the general kernels instead of the ones specialised to the scene")
    b.set_defaults(func=_bench)
    v = sub.add_parser("validate", help="run the validation suite (Chung & Ooi tests 1-8, kinematics, energy, "
                                        "objectivity) and print measured vs reference",
                       description="Run every validation case in float64 (and again in float32, reported beside "
                                   "it, never failing), print the table of measured vs reference values, and exit "
                                   "non-zero if any checked row fails.")
    v.add_argument("--quick", action="store_true", help="smaller variants of every case (under a minute)")
    v.add_argument("--json", metavar="PATH", help="write the rows and a summary as JSON")
    v.add_argument("--report", metavar="DIR", help="write DIR/README.md and PNG plots (plots need matplotlib: "
                                                   "pip install warp-dem[plot])")
    v.add_argument("--no-float32", action="store_true", help="skip the float32 rerun")
    v.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    v.set_defaults(func=_validate)
    t = sub.add_parser("tradeoff", help="speed vs accuracy of the method choices (integrator, precision, damping, "
                                        "neighbour policy) over dt/t_R = 0.02-2",
                       description="Run single-contact (Chung & Ooi tests 1, 3, 4) and many-particle (pour, elastic "
                                   "gas) benchmarks for every method and dt, classify each run ok / inaccurate / "
                                   "failed (by the run-time detectors), and write runs.csv, restitution_error.csv, "
                                   "summary.md and PNG charts (charts need matplotlib: pip install warp-dem[plot]).")
    t.add_argument("--quick", action="store_true", help="a handful of runs (under a minute)")
    t.add_argument("--out", default="tradeoff", help="output directory [tradeoff]")
    t.add_argument("--jobs", type=int, default=2, help="worker processes [2]")
    t.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    t.set_defaults(func=_tradeoff)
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
