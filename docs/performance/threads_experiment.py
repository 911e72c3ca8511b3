"""Do Warp CPU launches issued from several Python threads run at the same time?

    python docs/performance/threads_experiment.py [--n 200000] [--iters 200] [--repeat 5]

A compute-bound kernel (``iters`` dependent sin/multiply-adds per element over ``n`` elements, no memory
traffic to speak of) is launched once per thread, each thread on its own array, T = 1 and 2 threads at a
time, and once more as two launches one after the other from one thread. If launches ran concurrently,
two threads would take about the time of one launch; if they are serialised (the interpreter lock held,
or a lock inside Warp), about twice. Then the price of a rendezvous: T threads each launching an empty
kernel and meeting at a ``threading.Barrier``, as a threaded step would at each stage. Best of ``repeat``.
"""

import argparse
import threading
import time

import numpy as np
import warp as wp

wp.config.quiet = True


@wp.kernel
def burn(x: wp.array(dtype=float), iters: int):
    i = wp.tid()
    v = x[i]
    for _ in range(iters):
        v = wp.sin(v) * 0.999 + 0.001
    x[i] = v


@wp.kernel
def empty(x: wp.array(dtype=float)):
    i = wp.tid()
    x[i] = x[i] + 1.0


def best(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def in_threads(t, work):
    threads = [threading.Thread(target=work, args=(k,)) for k in range(t)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=200_000)
    p.add_argument("--iters", type=int, default=200)
    p.add_argument("--repeat", type=int, default=5)
    a = p.parse_args()
    wp.init()
    xs = [wp.array(np.linspace(0.0, 1.0, a.n, dtype=np.float32), dtype=float, device="cpu") for _ in range(2)]
    wp.launch(burn, dim=a.n, inputs=[xs[0], a.iters], device="cpu")  # compile

    def launch(k):
        wp.launch(burn, dim=a.n, inputs=[xs[k], a.iters], device="cpu")

    one = best(lambda: launch(0), a.repeat)
    serial = best(lambda: (launch(0), launch(1)), a.repeat)
    two = best(lambda: in_threads(2, launch), a.repeat)
    print(f"one launch, one thread:          {one * 1e3:8.2f} ms")
    print(f"two launches, one after another: {serial * 1e3:8.2f} ms ({serial / one:.2f}x one)")
    print(f"two launches, two threads:       {two * 1e3:8.2f} ms ({two / one:.2f}x one; concurrent if about 1)")

    small = [wp.zeros(1000, dtype=float, device="cpu") for _ in range(2)]
    wp.launch(empty, dim=1000, inputs=[small[0]], device="cpu")
    rounds = 2000
    for t in (1, 2):
        barrier = threading.Barrier(t)

        def stage_loop(k):
            for _ in range(rounds):
                wp.launch(empty, dim=1000, inputs=[small[k]], device="cpu")
                barrier.wait()

        sec = best(lambda: in_threads(t, stage_loop), 3)
        print(f"{t} thread(s): launch + barrier      {sec / rounds * 1e6:8.1f} us a stage")


if __name__ == "__main__":
    main()
