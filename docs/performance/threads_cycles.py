"""Where the pair and wall stages spend their time, slot by slot (issue 14): the fit behind the pair
ranges' work estimate (``warp_dem/threads.py``, ``WORK_*``).

    python docs/performance/threads_cycles.py [--particles 10000] [--steps 9000] [--threads 1 2] [--out F.json]

A copy of this checkout's ``warp_dem`` goes to a temporary folder, where the pair pass and the wall stage
add each slot's cycles (the cycle counter, read as the slot starts and ends) to a spare array, and the
pour runs on each thread count given. Every 100 steps the script records each slot's state (listed
pairs, pairs and planes in contact, contacts at the Coulomb limit by the estimate's test, spinning or
not) and its cycles since. The fit is by least squares: each slot's cycles over the next 500 steps
(the length of a block between the host's checks, over which the ranges stay fixed) against its state
at the start of those steps. It prints the weights, in cycles and relative to a slot's, and for the
weights in threads.py and the earlier estimate (a slot 1, a listed pair 1/8, a pair or plane in
contact 1) the mean imbalance of a split into two halves of equal estimated work: |t1 - t0| / (t0 + t1)
in the cycles measured.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FEATURES = ("slot", "listed", "pair", "plane", "sliding", "spinning")
WINDOW, BLOCK = 100, 5  # steps a record; records a block (500 steps)

CYCLES = '''@wp.func_native("return (long long)__builtin_readcyclecounter();")
def cycles() -> wp.int64:
    ...


'''

# (file, old, new): the slot's cycles into velocities_predicted[i] (x: pair pass, y: wall stage), an array
# that only the "verlet_predicted" integrator reads, here sized N for every integrator
EDITS = [
    ("state.py", "npred = n if predicted else 1", "npred = n"),
    ("physics/forces.py", "@functools.cache\ndef make_particle_motion", CYCLES + "@functools.cache\ndef make_particle_motion"),
    ("physics/forces.py", "        zero = scalar(0.0)\n        xi_zero = vec3(zero, zero, zero)\n        x = positions[i]",
     "        c0 = cycles()\n        zero = scalar(0.0)\n        xi_zero = vec3(zero, zero, zero)\n        x = positions[i]"),
    ("physics/forces.py", "        wp.atomic_add(forces, i, f_i)\n        if wp.static(friction or rolling):\n"
     "            wp.atomic_add(torques, i, t_i)",
     "        wp.atomic_add(forces, i, f_i)\n        if wp.static(friction or rolling):\n"
     "            wp.atomic_add(torques, i, t_i)\n"
     "        velocities_predicted[i] = velocities_predicted[i] + vec3(scalar(float(cycles() - c0)), zero, zero)"),
    ("physics/wall_contacts.py", "import warp as wp\n", "import warp as wp\nfrom .forces import cycles\n"),
    ("physics/wall_contacts.py", "        if i >= status[dg.ACTIVE]:\n            return\n        x = positions[i]",
     "        if i >= status[dg.ACTIVE]:\n            return\n        c0 = cycles()\n        x = positions[i]"),
    ("physics/wall_contacts.py", "                wp.atomic_add(torques, i, t_i)\n\n    return wall_pass",
     "                wp.atomic_add(torques, i, t_i)\n        velocities_predicted[i] = velocities_predicted[i] + "
     "vec3(zero, scalar(float(cycles() - c0)), zero)\n\n    return wall_pass"),
]

CHILD = r'''
import sys
import numpy as np
import warp as wp
wp.config.quiet = True
from warp_dem.bench import POUR_DT, benchmark_scene, pour_lattice
from warp_dem.simulation import Simulation
n, total, threads, window, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
sim = Simulation(benchmark_scene("pour", *pour_lattice(n)), dt=POUR_DT, threads=threads, check_every=window)
assert sim.integrator != "verlet_predicted"
m, wl, c, st = sim.model, sim.walls, sim.contacts, sim.state
K = c.capacity
pc = m.pair_constants.numpy()[0]  # the pour's one material
def state():
    a = sim.population.active
    listed = np.minimum(c.neighbor_count.numpy()[:a], K)
    used = np.arange(K)[None, :] < listed[:, None]
    j = np.where(used, c.neighbor_partner.numpy().reshape(-1, K)[:a], 0)
    x = st.positions.numpy()[:a].astype(np.float64); r = m.particle_radius.numpy()[:a].astype(np.float64)
    overlap = r[:, None] + r[j] - np.linalg.norm(x[j] - x[:, None], axis=2)
    touching = used & (overlap > 0)
    spring = np.linalg.norm(c.contact_history.numpy().reshape(-1, K, 3)[:a].astype(np.float64), axis=2)
    sliding = touching & (6.0 * pc["shear"] * spring >= 0.99 * pc["friction"] * pc["youngs"] * overlap)
    planes = sum((((x - p) @ q) < r) for p, q in zip(wl.plane_point.numpy()[:m.num_planes], wl.plane_normal.numpy()[:m.num_planes]))
    spinning = np.any(st.angular_velocities.numpy()[:a] != 0, axis=1)
    return np.stack([np.ones(a), listed, touching.sum(1), planes, sliding.sum(1), spinning], 1).astype(np.float32)
feats, cyc, steps = [], [], []
while sim.steps < total:
    st.velocities_predicted.zero_()
    feats.append(state())
    sim.step(window)
    cyc.append(st.velocities_predicted.numpy()[:sim.population.active, :2].sum(1))
    steps.append(sim.steps - window)
np.savez(out, feats=np.array(feats), cycles=np.array(cyc), steps=np.array(steps))
'''


def collect(particles: int, steps: int, threads: int, tmp: Path) -> dict:
    out = tmp / f"cycles_{threads}.npz"
    env = dict(os.environ, PYTHONPATH=str(tmp))
    env.pop("WARP_DEM_THREADS", None)
    subprocess.run([sys.executable, "-c", CHILD, str(particles), str(steps), str(threads), str(WINDOW), str(out)],
                   env=env, cwd=tmp, check=True, capture_output=True, text=True)
    return dict(np.load(out))


def samples(d: dict) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(first step, state (a, F) at its start, cycles (a,) over the next BLOCK records), record by record."""
    f, c, s = d["feats"], d["cycles"], d["steps"]
    return [(int(s[k]), f[k], c[k:k + BLOCK].sum(0)) for k in range(len(s) - BLOCK + 1) if f[k].shape == f[k + BLOCK - 1].shape]


def imbalance(rows, weights: np.ndarray) -> dict:
    e = []
    for step, x, y in rows:
        cost = np.cumsum(x @ weights)
        k = int(np.searchsorted(cost, cost[-1] / 2))
        e.append((step, abs(y[k:].sum() - y[:k].sum()) / y.sum()))
    s, v = np.array(e).T
    return {"all": float(v.mean()), "steps < 3000": float(v[s < 3000].mean()),
            "3000-6000": float(v[(s >= 3000) & (s < 6000)].mean()), ">= 6000": float(v[s >= 6000].mean())}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=9_000)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        shutil.copytree(ROOT / "warp_dem", tmp / "warp_dem", ignore=shutil.ignore_patterns("__pycache__"))
        for name, old, new in EDITS:
            path = tmp / "warp_dem" / name
            s = path.read_text()
            assert s.count(old) == 1, f"{name} no longer holds: {old!r}"
            path.write_text(s.replace(old, new))
        runs = {t: samples(collect(a.particles, a.steps, t, tmp)) for t in a.threads}
    rows = [r for t in a.threads for r in runs[t]]
    x = np.concatenate([r[1] for r in rows]).astype(np.float64)
    y = np.concatenate([r[2] for r in rows]).astype(np.float64) / (WINDOW * BLOCK)  # cycles a step
    fit, *_ = np.linalg.lstsq(x, y, rcond=None)
    sys.path.insert(0, str(ROOT))
    from warp_dem import threads as th

    now = np.array([1.0, th.WORK_LISTED, th.WORK_PAIR, th.WORK_PLANE, th.WORK_SLIDING, th.WORK_SPINNING])
    before = np.array([1.0, 1 / 8, 1.0, 1.0, 0.0, 0.0])
    report = {"cycles a step": dict(zip(FEATURES, fit.round(1).tolist())),
              "relative": dict(zip(FEATURES, (fit / fit[0]).round(3).tolist())),
              "imbalance": {f"{name}, {t} thread{'s' * (t > 1)}": imbalance(runs[t], w)
                            for name, w in (("threads.py", now), ("before", before), ("this fit", fit)) for t in a.threads}}
    print(json.dumps(report, indent=1))
    if a.out is not None:
        a.out.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
