"""A persistent kernel per thread: one launch that runs many rounds of (a stage over its own range, then a
spin barrier in native code), so that the interpreter is not entered between stages.

    python docs/performance/threads_persistent.py [--n 10000] [--work 20] [--rounds 2000]

Each of T threads launches one kernel (dim 1) that, ``rounds`` times, updates its half (T = 2) or all
(T = 1) of ``n`` elements with ``work`` dependent sin/multiply-adds each, then meets the other thread at a
spin barrier (GCC atomics in ``wp.func_native``). Prints microseconds a round for T = 1 and 2 and the
speed-up; the barrier's own cost is the round time with work = 0.
"""

import argparse
import threading
import time

import numpy as np
import warp as wp

wp.config.quiet = True

SNIPPET = """
    int r = __atomic_add_fetch(&rounds.data[me], 1, __ATOMIC_SEQ_CST);
    __atomic_add_fetch(&counter.data[0], 1, __ATOMIC_SEQ_CST);
    while (__atomic_load_n(&counter.data[0], __ATOMIC_SEQ_CST) < threads * r) { }
    """


@wp.func_native(SNIPPET)
def spin_barrier(counter: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int):
    ...


@wp.kernel
def persistent(x: wp.array(dtype=float), first: int, last: int, work: int, rounds_to_run: int,
               counter: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int):
    for _ in range(rounds_to_run):
        for i in range(first, last):
            v = x[i]
            for _k in range(work):
                v = wp.sin(v) * 0.999 + 0.001
            x[i] = v
        spin_barrier(counter, rounds, me, threads)


def run(t, n, work, rounds_to_run):
    x = wp.array(np.linspace(0.0, 1.0, n, dtype=np.float32), dtype=float, device="cpu")
    counter = wp.zeros(1, dtype=wp.int32, device="cpu")
    rounds = wp.zeros(t, dtype=wp.int32, device="cpu")
    edges = np.linspace(0, n, t + 1).astype(int)
    cmds = [wp.launch(persistent, dim=1, inputs=[x, int(edges[k]), int(edges[k + 1]), work, rounds_to_run, counter,
                                                 rounds, k, t], device="cpu", record_cmd=True) for k in range(t)]
    threads = [threading.Thread(target=c.launch) for c in cmds]
    t0 = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return (time.perf_counter() - t0) / rounds_to_run


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=10_000)
    p.add_argument("--work", type=int, default=20)
    p.add_argument("--rounds", type=int, default=2000)
    a = p.parse_args()
    wp.init()
    run(1, 16, 1, 2)  # compile
    for work in (0, a.work):
        one, two = run(1, a.n, work, a.rounds), run(2, a.n, work, a.rounds)
        print(f"work {work:3d}: one thread {one * 1e6:8.1f} us a round, two threads {two * 1e6:8.1f} us "
              f"({one / two:.2f}x)")


if __name__ == "__main__":
    main()
