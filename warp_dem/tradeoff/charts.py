"""PNG charts of a sweep. matplotlib is optional (``pip install warp-dem[plot]``) and imported here only."""

from __future__ import annotations

import math
import os

from ..files import atomic_path
from .plan import BENCHMARKS, TOLERANCES
from .report import SHORT, by_method

PLOT_NOTE = "Charts were not drawn: matplotlib is not installed (pip install 'warp-dem[plot]')."
COLORS = {"verlet": "tab:blue", "verlet_predicted": "tab:green", "euler": "tab:orange"}
MARKERS = {("float64", "restitution"): "o", ("float32", "restitution"): "s", ("float64", "viscous"): "^",
           ("float32", "viscous"): "D"}
FLOOR = 1e-9  # errors below this are drawn at it (log axes)


def have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _axes(n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 3
    rows = math.ceil((n + 1) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.0 * rows), squeeze=False)
    return plt, fig, axes.ravel()


def _legend(ax, plt):
    from matplotlib.lines import Line2D

    h = [Line2D([], [], color=c, ls=LINES[i][0], lw=LINES[i][1], label=i) for i, c in COLORS.items()]
    h += [Line2D([], [], color="k", marker=mk, ls="", label=f"{p}, {d}") for (p, d), mk in MARKERS.items()]
    h += [Line2D([], [], color="k", marker="o", ls="", mfc="none", label="rebuild every step (hollow)"),
          Line2D([], [], color="k", ls=":", label="tolerance")]
    ax.legend(handles=h, loc="center", frameon=False)
    ax.axis("off")


LINES = {"verlet": ("-", 2.4), "verlet_predicted": ("-", 1.2), "euler": ("--", 1.0)}  # identical curves stay visible


def _finish_figure(plt, fig, axes, used, title, path) -> None:
    """The legend in the first free panel, the rest blanked, the title, and the file written."""
    _legend(axes[used], plt)
    for ax in axes[used + 1:]:
        ax.axis("off")
    fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def _style(m, line=True):
    filled = m.neighbours == "skin"
    c = COLORS[m.integrator]
    ls, lw = LINES[m.integrator]
    return dict(color=c, marker=MARKERS[m.precision, m.damping], mfc=c if filled else "none", mec=c, ms=5,
                alpha=0.9 if filled else 0.6, ls=ls if line else "", lw=(lw if filled else 0.6 * lw) if line else 0)


def _finish(ax, rows, b):
    """Tolerance line, log axes without crowded minor labels, and for the pour the band of its chaotic
    scatter (2 standard deviations of the packing fraction over every pour at dt <= 0.0632 t_R)."""
    from matplotlib.ticker import NullFormatter

    ax.axhline(TOLERANCES[b][0], color="k", ls=":", lw=1)
    ax.set(xscale="log", yscale="log")
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="major", alpha=0.3)
    if b == "packing":
        rel = packing_scatter_rel(rows)
        if rel:
            lo, hi = ax.get_ylim()
            ax.axhspan(lo, 2 * rel, color="0.5", alpha=0.15, lw=0, label="chaotic scatter (2 std)")
            ax.set_ylim(lo, hi)


def packing_scatter_rel(rows, dt_max=0.0632):
    import re

    phi = [float(m[1]) for r in rows if r["benchmark"].startswith("packing") and r["dt_over_tR"] <= dt_max
           and r["classification"] != "failed" and (m := re.match(r"phi ([0-9.]+)", r["detail"]))]
    if len(phi) < 3:
        return None
    mean = sum(phi) / len(phi)
    return math.sqrt(sum((p - mean) ** 2 for p in phi) / (len(phi) - 1)) / mean


def _present(rows):
    return [b for b in BENCHMARKS if any(r["benchmark"] == b for r in rows)]


def pareto_front(points):
    """Points (cost, error) not dominated by a cheaper and more accurate one, sorted by cost."""
    front, best = [], math.inf
    for c, e in sorted(points):
        if e < best:
            front.append((c, e))
            best = e
    return front


def error_vs_cost(rows, path) -> None:
    bench = _present(rows)
    plt, fig, axes = _axes(len(bench))
    for ax, b in zip(axes, bench):
        pts = []
        for m, runs in by_method(rows, b).items():
            good = [r for r in runs if r["classification"] != "failed" and math.isfinite(r["cpu_s_per_sim_s"])]
            if not good:
                continue
            x = [r["cpu_s_per_sim_s"] for r in good]
            y = [max(r["error"], FLOOR) for r in good]
            ax.plot(x, y, **_style(m, line=False))
            pts += list(zip(x, y))
        front = pareto_front(pts)
        if front:
            fx, fy = zip(*front)
            ax.step(fx, fy, where="post", color="k", lw=1.5, zorder=5)
            ax.plot(fx, fy, "o", ms=9, mfc="none", mec="k", zorder=6, label="Pareto front")
        _finish(ax, rows, b)
        ax.set(title=SHORT[b], xlabel="CPU s per simulated s (cost)", ylabel="error")
        ax.legend(loc="best", fontsize=8)
    _finish_figure(plt, fig, axes, len(bench), "Error against cost per method (failed runs left out); "
                   "black: Pareto front", path)


def error_vs_dt(rows, path) -> None:
    bench = _present(rows)
    plt, fig, axes = _axes(len(bench))
    for ax, b in zip(axes, bench):
        per = by_method(rows, b)
        grid = sorted({r["dt_over_tR"] for runs in per.values() for r in runs})
        edges = [grid[0] / 1.1] + [math.sqrt(a * c) for a, c in zip(grid, grid[1:])] + [grid[-1] * 1.1]
        for k, f in enumerate(grid):  # shade by the fraction of methods that failed at this dt
            at = [r for runs in per.values() for r in runs if r["dt_over_tR"] == f]
            frac = sum(r["classification"] == "failed" for r in at) / max(len(at), 1)
            if frac > 0:
                ax.axvspan(edges[k], edges[k + 1], color="tab:red", alpha=0.08 + 0.3 * frac, lw=0)
        top = 1.0
        for m, runs in per.items():
            good = [r for r in runs if r["classification"] != "failed" and math.isfinite(r["error"])]
            ax.plot([r["dt_over_tR"] for r in good], [max(r["error"], FLOOR) for r in good], **_style(m))
            if good:
                top = max(top, max(r["error"] for r in good))
        failed = [r["dt_over_tR"] for runs in per.values() for r in runs if r["classification"] == "failed"]
        ax.plot(failed, [top * 3] * len(failed), "x", color="tab:red", ms=6, label="failed")
        _finish(ax, rows, b)
        ax.set(title=SHORT[b], xlabel="dt / t_R", ylabel="error")
        if failed or b == "packing":
            ax.legend(loc="lower right", fontsize=8)
    _finish_figure(plt, fig, axes, len(bench), "Error against dt/t_R per method; red: failure region "
                   "(darker: more methods failed)", path)


def cost_bars(rows, path, benchmark="packing", dt_target=0.2) -> bool:
    from .report import cost_table

    _, table = cost_table(rows, benchmark, dt_target)
    if not table:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.32 * len(table) + 1.2))
    labels = [t[0] for t in table]
    vals = [float(t[2]) for t in table]
    ax.barh(range(len(vals)), vals, color=[COLORS[lbl.split("/")[0]] for lbl in labels])
    ax.set_yticks(range(len(vals)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set(xlabel="particle-steps per CPU second", title=f"Cost of the {SHORT[benchmark]} near dt = {dt_target} t_R")
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return True


def draw_all(rows, out_dir) -> list[str]:
    """Write the charts into ``out_dir``; returns their file names (empty without matplotlib)."""
    if not have_matplotlib():
        return []
    names = ["error_vs_cost.png", "error_vs_dt.png"]
    error_vs_cost(rows, os.path.join(out_dir, names[0]))
    error_vs_dt(rows, os.path.join(out_dir, names[1]))
    if cost_bars(rows, os.path.join(out_dir, "cost_packing.png")):
        names.append("cost_packing.png")
    return names


__all__ = ["draw_all", "have_matplotlib", "pareto_front", "PLOT_NOTE"]
