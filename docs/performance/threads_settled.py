"""The settled 10,000-sphere pour's step cost on T threads (issue 14): 8,000 steps in, then the best and
mean of 20 blocks of 100 steps.

    python docs/performance/threads_settled.py --threads 2 [--particles 10000]

Prints microseconds a step, the list builds so far and the threads' pair ranges. Run it for 1 and 2
threads in turn, in one sitting: the ratio of the best blocks is the settled bed's speed-up.
"""

import argparse
import time

import warp as wp

from warp_dem.scenes.pour import POUR_DT, benchmark_scene, pour_lattice
from warp_dem.simulation import Simulation


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--particles", type=int, default=10_000)
    a = p.parse_args()
    wp.config.quiet = True
    sim = Simulation(benchmark_scene("pour", *pour_lattice(a.particles)), dt=POUR_DT, threads=a.threads)
    sim.step(8000)
    blocks = []
    for _ in range(20):
        t0 = time.perf_counter()
        sim.step(100)
        blocks.append((time.perf_counter() - t0) / 100)
    ranges = sim._threaded.ranges if sim._threaded is not None else [(0, sim.population.active)]
    print(f"threads {a.threads}: best {min(blocks) * 1e6:.0f} us a step, mean {sum(blocks) / 20 * 1e6:.0f}, "
          f"{sim.rebuilds} builds, pair ranges {ranges}")


if __name__ == "__main__":
    main()
