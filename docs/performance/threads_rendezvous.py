"""The price of a rendezvous between two Python threads that each launch a Warp CPU kernel.

    python docs/performance/threads_rendezvous.py

Each of T threads launches a packed (``record_cmd``) empty kernel over 1,000 elements, 3,000 rounds,
meeting the other after each: at a ``threading.Barrier``, or by polling a shared counter with
``time.sleep(0)``, at the interpreter's default switch interval and at 1e-5 s. Prints microseconds a round
(docs/performance.md, "Several CPU cores").
"""
import sys, threading, time
import numpy as np, warp as wp
wp.config.quiet=True
wp.init()
@wp.kernel
def empty(x: wp.array(dtype=float)):
    i = wp.tid(); x[i] = x[i] + 1.0
small=[wp.zeros(1000, dtype=float, device='cpu') for _ in range(2)]
wp.launch(empty, dim=1000, inputs=[small[0]], device='cpu')
cmds=[wp.launch(empty, dim=1000, inputs=[small[k]], device='cpu', record_cmd=True) for k in range(2)]
rounds=3000
def run(t, waiter, si):
    sys.setswitchinterval(si)
    def loop(k):
        for r in range(rounds):
            cmds[k].launch()
            waiter(k, r)
    th=[threading.Thread(target=loop, args=(k,)) for k in range(t)]
    t0=time.perf_counter(); [x.start() for x in th]; [x.join() for x in th]
    return (time.perf_counter()-t0)/rounds*1e6
for si in (0.005, 1e-5):
    b=threading.Barrier(2)
    print('barrier si', si, run(2, lambda k,r: b.wait(), si))
    counts=[0,0]
    def spin(k, r):
        counts[k]=r+1
        o=1-k
        while counts[o] < r+1:
            time.sleep(0)
    print('spin sleep0 si', si, run(2, spin, si))
print('one thread no wait', run(1, lambda k,r: None, 0.005))
