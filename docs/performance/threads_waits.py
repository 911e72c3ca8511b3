"""Where two threads lose time in the pour (issue 14): each thread's time working and waiting between its
meetings, block by block, from a copy of this checkout's ``warp_dem`` whose barrier reads the cycle
counter on the way in and out.

    python docs/performance/threads_waits.py [--particles 10000] [--steps 15000] [--block 500] [--out F.json]

The copy goes to a temporary folder; ``threads.py`` there gets a barrier that adds, per thread and per
meeting, the cycles from the previous meeting's exit to this arrival (work) and from arrival to exit
(wait), and one meeting more after the list build. The patch matches this checkout's text and stops with
an ``AssertionError`` if ``threads.py`` no longer reads as it expects. Cycles are turned into
microseconds by the block's wall time, so the figures are a step's average over the block:

    kick      the kick-drift (to the first meeting)
    forces    the rebuild decision, pair pass and wall stage (to the step's last meeting)
    grid      thread 0's hash grid build, on rebuild steps
    sort      the cell sort, on rebuild steps
    build     the list build, on rebuild steps
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STAGES = ("kick", "forces", "grid", "sort", "build")

BARRIER = '''_BARRIER = """
    long long t0 = (long long)__builtin_readcyclecounter();
    int r = __atomic_add_fetch(&rounds.data[me], 1, __ATOMIC_SEQ_CST);
    __atomic_add_fetch(&arrivals.data[0], 1, __ATOMIC_SEQ_CST);
    while (__atomic_load_n(&arrivals.data[0], __ATOMIC_SEQ_CST) < threads * r) { }
    long long t1 = (long long)__builtin_readcyclecounter();
    waits.data[me * 8 + site] += (t1 - t0);
    if (waits.data[me * 8 + 7] == 0) waits.data[me * 8 + 7] = t1;
    else busy.data[me * 8 + site] += (t0 - waits.data[me * 8 + 6]);
    waits.data[me * 8 + 6] = t1;
    """


@wp.func_native(_BARRIER)
def meet(arrivals: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int,
         waits: wp.array(dtype=wp.int64), site: int, busy: wp.array(dtype=wp.int64)):
    ...


WAITS = wp.zeros(64, dtype=wp.int64)  # (8 threads x 8,) cycles waiting at each meeting; [6], [7]: last, first exit
BUSY = wp.zeros(64, dtype=wp.int64)  # (8 threads x 8,) cycles working before each meeting


@wp.kernel
def meet_kernel(arrivals: wp.array(dtype=wp.int32), rounds: wp.array(dtype=wp.int32), me: int, threads: int,
                waits: wp.array(dtype=wp.int64), site: int, busy: wp.array(dtype=wp.int64)):
    meet(arrivals, rounds, me, threads, waits, site, busy)


'''

# (old, new) replacements in threads.py: the meetings numbered by the stage they end
EDITS = [
    ("            meeting = launch(meet_kernel, [self.arrivals, self.rounds, t, T], 1)\n",
     "            meeting = launch(meet_kernel, [self.arrivals, self.rounds, t, T, WAITS, 0, BUSY], 1)\n"
     "            meets = [launch(meet_kernel, [self.arrivals, self.rounds, t, T, WAITS, k, BUSY], 1) for k in range(5)]\n"),
    ("def rebuild(t=t, cells=cells, lists=lists, meeting=meeting):",
     "def rebuild(t=t, cells=cells, lists=lists, meeting=meeting, meets=meets):"),
    ("                meeting.launch()\n                cells.launch()",
     "                meets[2].launch()\n                cells.launch()"),
    ("                meeting.launch()\n                for cmd in lists:  # over the build ranges: the pair pass "
     "reads lists another thread built\n                    cmd.launch()\n                meeting.launch()\n",
     "                meets[3].launch()\n                for cmd in lists:\n                    cmd.launch()\n"
     "                meets[4].launch()\n"),
    ("decide=decide, rebuild=rebuild):", "decide=decide, rebuild=rebuild, meets=meets):"),
    ("                kick_cmd.launch()\n                meeting.launch()",
     "                kick_cmd.launch()\n                meets[0].launch()"),
    ("                for cmd in forces:\n                    cmd.launch()\n                meeting.launch()",
     "                for cmd in forces:\n                    cmd.launch()\n                meets[1].launch()"),
]

CHILD = r'''
import json, sys, time
import warp as wp
wp.config.quiet = True
from warp_dem.bench import POUR_DT, benchmark_scene, pour_lattice
from warp_dem.simulation import Simulation
import warp_dem.threads as th
n, total, block = (int(v) for v in sys.argv[1:4])
sim = Simulation(benchmark_scene("pour", *pour_lattice(n)), dt=POUR_DT, threads=2)
rows = []
while sim.steps < total:
    th.WAITS.zero_(); th.BUSY.zero_(); r0 = sim.rebuilds
    t0 = time.perf_counter(); sim.step(block); seconds = time.perf_counter() - t0
    w, b = th.WAITS.numpy().reshape(8, 8)[:2], th.BUSY.numpy().reshape(8, 8)[:2]
    us = seconds / (w[0, 6] - w[0, 7]) / block * 1e6  # us a cycle, over a step
    rows.append(dict(step=sim.steps, rebuilds=sim.rebuilds - r0, step_us=seconds / block * 1e6,
                     ranges=sim._threaded.ranges, kicks=sim._threaded.kicks,
                     work=[[float(v * us) for v in b[t, :5]] for t in range(2)],
                     wait=[[float(v * us) for v in w[t, :5]] for t in range(2)]))
    print(json.dumps(rows[-1]), flush=True)
'''


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=15_000)
    p.add_argument("--block", type=int, default=500)
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(ROOT / "warp_dem", Path(tmp) / "warp_dem", ignore=shutil.ignore_patterns("__pycache__"))
        path = Path(tmp) / "warp_dem" / "threads.py"
        s = path.read_text()
        start, end = s.index('_BARRIER = """'), s.index("#: the pair and wall stages' cost of a slot")
        s = s[:start] + BARRIER + s[end:]
        for old, new in EDITS:
            assert s.count(old) == 1, f"threads.py no longer holds: {old!r}"
            s = s.replace(old, new)
        path.write_text(s)
        env = dict(os.environ, PYTHONPATH=tmp)
        env.pop("WARP_DEM_THREADS", None)
        proc = subprocess.run([sys.executable, "-c", CHILD, str(a.particles), str(a.steps), str(a.block)], env=env,
                              cwd=tmp, capture_output=True, text=True, check=True)
    rows = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    print("steps (end) | us a step | rebuilds | thread 0 work: " + " / ".join(STAGES) + " | waits | thread 1 work | waits")
    for r in rows:
        cells = [" / ".join(f"{v:.0f}" for v in r[k][t]) for t in range(2) for k in ("work", "wait")]
        print(f"{r['step']} | {r['step_us']:.0f} | {r['rebuilds']} | " + " | ".join(cells))
    if a.out is not None:
        a.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
