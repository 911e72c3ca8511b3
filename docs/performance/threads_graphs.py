"""Stand-in for the threads' design (issue 14): T Python threads each replay their own CPU graph of
kernels over their own range of elements, meeting at a spin barrier kernel between the stages.

    python docs/performance/threads_graphs.py

Each round: a compute kernel (20 dependent sin/multiply-adds an element) over the thread's range, the
barrier, a kernel that reads an element another thread wrote, the barrier. A graph holds 16 rounds;
each thread replays its graph 10 times. Prints the best of 20 per round, for one thread over all
10,000 elements, and two threads with launches of N/2, 0.6 N and N elements (the unused tasks return
at once).
"""

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from warp_dem.threads import meet_kernel as barrier  # the spin barrier the threads meet at


@wp.kernel
def work(ranges: wp.array(dtype=wp.int32), me: int, a: wp.array(dtype=float), b: wp.array(dtype=float)):
    i = ranges[2 * me] + wp.tid()
    if i >= ranges[2 * me + 1]:
        return
    x = a[i]
    for _ in range(20):
        x = wp.sin(x) * 0.9 + 0.1
    b[i] = x


@wp.kernel
def shift(ranges: wp.array(dtype=wp.int32), me: int, a: wp.array(dtype=float), b: wp.array(dtype=float)):
    i = ranges[2 * me] + wp.tid()
    if i >= ranges[2 * me + 1]:
        return
    a[i] = b[(i + 1) % a.shape[0]]  # written by the other thread at the boundary: needs the barrier


def main():
    wp.config.quiet = True
    wp.init()
    n = 10_000
    a = wp.array(np.random.default_rng(0).random(n).astype(np.float32))
    b = wp.zeros(n, dtype=float)
    arrivals, rounds = wp.zeros(1, dtype=wp.int32), wp.zeros(2, dtype=wp.int32)
    pool = ThreadPoolExecutor(2)
    for threads, dim in [(1, n), (2, n // 2), (2, int(0.6 * n)), (2, n)]:
        ranges = wp.array(np.array([[t * n // threads, (t + 1) * n // threads] for t in range(threads)],
                                   dtype=np.int32).ravel())
        graphs = []
        for t in range(threads):
            with wp.ScopedCapture(device="cpu") as cap:
                for _ in range(16):
                    wp.launch(work, dim=dim, inputs=[ranges, t, a, b])
                    wp.launch(barrier, dim=1, inputs=[arrivals, rounds, t, threads])
                    wp.launch(shift, dim=dim, inputs=[ranges, t, a, b])
                    wp.launch(barrier, dim=1, inputs=[arrivals, rounds, t, threads])
            graphs.append(cap.graph)
        best = float("inf")
        for _ in range(20):
            arrivals.zero_()
            rounds.zero_()
            t0 = time.perf_counter()
            jobs = [pool.submit(lambda g=g: [wp.capture_launch(g) for _ in range(10)]) for g in graphs]
            for job in jobs:
                job.result()
            best = min(best, (time.perf_counter() - t0) / 160)
        print(f"{threads} thread(s), launches of {dim:>6} elements: {best * 1e6:7.1f} us a round")


if __name__ == "__main__":
    main()
