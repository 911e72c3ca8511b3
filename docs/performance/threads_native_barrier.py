"""A rendezvous that never enters the interpreter: a spin barrier in a Warp kernel (``wp.func_native``, GCC
atomics), after an empty kernel, on T threads, 5,000 rounds; prints microseconds a round.

    python docs/performance/threads_native_barrier.py 2

(docs/performance.md, "Several CPU cores": even this costs 39 us a round on 2 threads here, against 4.4 us
on one: the hand-off of the interpreter lock after each launch returns.)
"""
import sys, threading, time
import numpy as np, warp as wp
wp.config.quiet = True
wp.init()

snippet = """
    int r = __atomic_add_fetch(&rounds.data[me], 1, __ATOMIC_SEQ_CST);
    __atomic_add_fetch(&counter.data[0], 1, __ATOMIC_SEQ_CST);
    while (__atomic_load_n(&counter.data[0], __ATOMIC_SEQ_CST) < threads * r) { }
    """

@wp.func_native(snippet)
def spin_barrier(counter: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int):
    ...

@wp.kernel
def barrier(counter: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int):
    spin_barrier(counter, rounds, me, threads)

@wp.kernel
def empty(x: wp.array(dtype=float)):
    i = wp.tid(); x[i] = x[i] + 1.0

T = int(sys.argv[1]) if len(sys.argv) > 1 else 2
small = [wp.zeros(1000, dtype=float, device='cpu') for _ in range(2)]
counter = wp.zeros(1, dtype=wp.int32, device='cpu')
rounds = wp.zeros(2, dtype=wp.int32, device='cpu')
wp.launch(empty, dim=1000, inputs=[small[0]], device='cpu')
work = [wp.launch(empty, dim=1000, inputs=[small[k]], device='cpu', record_cmd=True) for k in range(2)]
bars = [wp.launch(barrier, dim=1, inputs=[counter, rounds, k, T], device='cpu', record_cmd=True) for k in range(2)]
R = 5000
def loop(k):
    for r in range(R):
        work[k].launch()
        bars[k].launch()
th = [threading.Thread(target=loop, args=(k,)) for k in range(T)]
t0 = time.perf_counter(); [x.start() for x in th]; [x.join() for x in th]
dt = (time.perf_counter() - t0) / R
print(f"T={T}: launch + native spin barrier {dt*1e6:.1f} us a round; counter {counter.numpy()[0]} rounds {rounds.numpy()}")
