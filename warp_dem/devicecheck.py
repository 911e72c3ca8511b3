"""``warp-dem device-check``: on a machine with a GPU, the test suite and the pour benchmark on it.

    warp-dem device-check --device cuda:0 [--out device-check] [--particles 10000 100000 1000000]

Runs ``python -m pytest -q`` from the repository with WARP_DEM_DEVICE set to the device (every
simulation of the suite, and the pair-law kernels, then run there), then ``warp-dem bench`` at each size
in float32 for the full pour, writing ``OUT/bench_N.json`` and ``OUT/summary.json`` (device, pytest's
closing line and exit status, each size's particle-steps/s). Nothing in CI depends on it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the checkout (the package is installed from it in place)


def run(device: str, out, particles=(10_000, 100_000, 1_000_000), steps: int = 15_000, tests=None,
        log=print) -> dict:
    """The check; returns the summary that it also writes to ``out``/summary.json."""
    from .bench import format_bench, run_bench
    from .files import write_text
    from .options import device_default

    out = Path(out)
    out.mkdir(exist_ok=True)
    started = time.perf_counter()
    summary = {"device": device, "tests": None, "bench": []}
    if tests is not None:
        if not (ROOT / "tests").is_dir():
            summary["tests"] = {"status": None, "line": f"no tests directory under {ROOT}: install from a checkout"}
        else:
            log(f"device-check: python -m pytest -q {' '.join(tests)} on {device} ...")
            env = dict(os.environ, WARP_DEM_DEVICE=device)
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", *tests], cwd=ROOT, env=env,
                               capture_output=True, text=True)
            lines = [line for line in r.stdout.splitlines() if line.strip()]
            summary["tests"] = {"status": r.returncode, "line": lines[-1] if lines else r.stderr.strip()[-300:],
                                "seconds": time.perf_counter() - t0}
            write_text(out / "pytest.txt", r.stdout + r.stderr)
            log(f"device-check: {summary['tests']['line']} (exit {r.returncode})")
    with device_default(device):
        for n in particles:
            r = run_bench(n, steps, "float32", device)
            write_text(out / f"bench_{n}.json", json.dumps(r, indent=1) + "\n")
            summary["device_name"] = r["device_name"]
            summary["bench"].append({k: r[k] for k in ("particles", "steps", "seconds", "particle_steps_per_second",
                                                         "contacts_per_second", "settled", "timer")})
            log(format_bench(r))
    summary["seconds"] = time.perf_counter() - started
    write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    return summary
