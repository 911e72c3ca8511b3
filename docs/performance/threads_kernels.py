"""The threaded stage kernels against the plain ones, on one thread, at the settled 10,000-sphere pour
(issue 14): the pair pass and the wall stage, each launched over every slot, thread 0's range being all
of them, median and best of 30 replays of a recorded launch.

    PYTHONPATH=TREE python docs/performance/threads_kernels.py [--particles 10000] [--settle 12000]

TREE is this checkout, or another tree of warp_dem (``git archive REV warp_dem``) whose ``Span`` has the
same fields, to time its kernels the same way. The threaded kernels' reactions on slots beyond the range
would go to the span's buffers; with the range covering every slot there are none.
"""

import argparse
import time

import numpy as np
import warp as wp

from warp_dem.bench import POUR_DT, benchmark_scene, pour_lattice
from warp_dem.physics.forces import make_force_kernel
from warp_dem.physics.wall_contacts import make_wall_pass_kernel
from warp_dem.simulation import Simulation
from warp_dem.threads import make_span


def replay(cmd, reps=30):
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        cmd.launch()
        times.append(time.perf_counter() - t0)
    return np.median(times) * 1e6, min(times) * 1e6


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--settle", type=int, default=12_000, help="steps of the pour before timing")
    a = p.parse_args()
    wp.config.quiet = True
    sim = Simulation(benchmark_scene("pour", *pour_lattice(a.particles)), dt=POUR_DT, threads=1)
    sim.step(a.settle)
    f, n = sim.model.features, sim.model.capacity
    span = make_span(f.vec3)()
    span.thread, span.slots = 0, n
    span.ranges = wp.array([0, n, n, n], dtype=wp.int32)
    span.kick_ranges = wp.array([0, n, n, n], dtype=wp.int32)
    span.reaction_force = wp.zeros(2 * n, dtype=f.vec3)
    span.reaction_torque = wp.zeros(2 * n, dtype=f.vec3)
    if hasattr(span, "threads"):
        span.threads = 2
    word = wp.clone(sim.status)
    threaded = [wp.launch(make_force_kernel(f, False, threaded=True), dim=n, inputs=sim._force_args[:-2] + [word, span],
                          record_cmd=True),
                wp.launch(make_wall_pass_kernel(f, False, threaded=True), dim=n,
                          inputs=sim._wall_args[:-2] + [word, span], record_cmd=True)]
    print(f"{sim.num_active} spheres after {sim.steps} steps; us a launch, median / best of 30")
    for r in range(3):
        row = []
        for name, plain, thr in zip(("pair pass", "wall stage"), sim._force_cmds, threaded):
            (pm, pb), (tm, tb) = replay(plain), replay(thr)
            row.append(f"{name}: plain {pm:.0f} / {pb:.0f}, threaded {tm:.0f} / {tb:.0f}")
        print(f"round {r + 1}: " + "; ".join(row))


if __name__ == "__main__":
    main()
