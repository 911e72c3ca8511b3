"""``warp-dem tradeoff``: the speed-vs-accuracy study of the method choices.

Methods (``plan.ALL_METHODS``): integrator (verlet, verlet_predicted, euler = symplectic Euler) x
precision (float64, float32) x damping form (restitution, viscous) x neighbour policy (skin lists, or
a rebuild every step = skin 0) x tangential spring (incremental, total: the latter on the two
benchmarks it can change, rebound and packing), each run at dt/t_R from 0.02 to 2 on five benchmarks:

* single contacts (Chung & Ooi, ``validation/chung_ooi.py``), dt as a fraction of the Rayleigh time of
  the case's material, six contact-start phases each: restitution error (test 3, e = 0.5), contact
  duration error (test 1, elastic), rebound-angle error (test 4 at 45 deg, against the rigid-body
  sliding formula);
* the pour (1000 spheres): settled packing fraction against reference pours at the smallest dt;
* an elastic frictionless gas in a closed box: drift of kinetic + Hertz elastic energy.

Each run is classified ok / inaccurate (error above ``plan.TOLERANCES``) / failed (stopped by a
run-time detector of the Simulation, or a contact that gained energy), and timed (particle-steps per
second, wall seconds per simulated second). Output: ``runs.csv``, ``restitution_error.csv``,
``summary.md`` and, with matplotlib, PNG charts.
"""

from __future__ import annotations

import datetime
import os
import platform
import sys
import time

from ..files import write_text
from .plan import ALL_METHODS, BENCHMARKS, TOLERANCES, Method, RunSpec, full_sweep, quick_sweep
from .sweep import COLUMNS, build_rows, execute, read_csv, write_csv

__all__ = ["run_tradeoff", "write_outputs", "ALL_METHODS", "BENCHMARKS", "TOLERANCES", "COLUMNS", "Method", "RunSpec",
           "full_sweep", "quick_sweep", "read_csv"]


def _load() -> str:
    try:
        return "/".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def run_tradeoff(out: str, quick: bool = False, jobs: int = 2, progress=None, command: str = "") -> dict:
    """Run the sweep into directory ``out``; returns a summary dict (rows, references, files, seconds)."""
    import warp

    os.makedirs(out, exist_ok=True)
    specs = quick_sweep() if quick else full_sweep()
    meta = {"command": command or f"warp-dem tradeoff{' --quick' if quick else ''} --out {out} --jobs {jobs}",
            "date": datetime.datetime.now().isoformat(timespec="seconds"), "quick": quick, "jobs": jobs,
            "platform": f"{platform.system()} {platform.machine()}, Python {sys.version.split()[0]}",
            "cpus": os.cpu_count(), "load_start": _load(), "warp": warp.__version__, "runs": len(specs)}
    t0 = time.perf_counter()
    results = execute(specs, jobs=jobs, progress=progress)
    rows, refs = build_rows(results)
    meta.update(seconds=time.perf_counter() - t0, load_end=_load())
    files = write_outputs(rows, refs, meta, out)
    return {"rows": rows, "references": refs, "files": files, "seconds": meta["seconds"], "meta": meta}


def write_outputs(rows, refs, meta, out, plots: bool = True) -> list[str]:
    """Write runs.csv, restitution_error.csv, the charts (when matplotlib is there and ``plots``) and
    summary.md into ``out``; returns the file names."""
    from . import charts, report

    os.makedirs(out, exist_ok=True)
    files = ["runs.csv", "restitution_error.csv"]
    write_csv(rows, os.path.join(out, files[0]))
    report.write_restitution_csv(rows, os.path.join(out, files[1]))
    names = charts.draw_all(rows, out) if plots else []
    meta = dict(meta, plots=names)
    if not names:
        meta["plot_note"] = charts.PLOT_NOTE
    files += names
    write_text(os.path.join(out, "summary.md"), report.summary_markdown(rows, refs, meta))
    files.append("summary.md")
    return files
