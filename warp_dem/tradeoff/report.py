"""Tables and the written summary of a sweep: ``summary.md`` and ``restitution_error.csv``."""

from __future__ import annotations

import csv
import math
from collections import Counter, defaultdict

from ..files import atomic_path
from .plan import (ALL_METHODS, BASELINE, BENCHMARKS, ENERGY_GAIN_E, ENERGY_GAIN_GAS, PACKING_NOTE, TOLERANCES,
                   Method)

SHORT = {"restitution": "restitution (T3)", "duration": "duration (T1)", "rebound": "rebound angle (T4)",
         "packing": "packing (pour)", "energy": "energy (gas)"}


def method_of(r: dict) -> Method:
    return Method(r["integrator"], r["precision"], r["damping"], r["neighbours"], r.get("tangential", "incremental"))


def by_method(rows, benchmark) -> dict:
    """Method -> its rows of ``benchmark`` sorted by dt."""
    out = defaultdict(list)
    for r in rows:
        if r["benchmark"] == benchmark:
            out[method_of(r)].append(r)
    return {m: sorted(v, key=lambda r: r["dt_over_tR"]) for m, v in out.items()}


def largest_within(runs, level=None) -> float | None:
    """Largest dt/t_R such that it and every smaller dt of the grid are ok (error <= ``level`` and not
    failed, when ``level`` is given); None when even the smallest is not."""
    best = None
    for r in runs:
        good = r["classification"] == "ok" if level is None else (
            r["classification"] != "failed" and r["error"] <= level)
        if not good:
            break
        best = r["dt_over_tR"]
    return best


def first_failure(runs, detector_only: bool = False):
    """Smallest failing dt/t_R (only failures a run-time detector raised, with ``detector_only``)."""
    for r in runs:
        if r["classification"] == "failed" and not (detector_only and r["reason"].startswith("energy gained")):
            return r["dt_over_tR"]
    return None


def failure_kind_of(r) -> str:
    return r["reason"].split(":")[0]


def _cell(v, runs) -> str:
    if not runs:
        return ""
    if v is None:
        return f"< {runs[0]['dt_over_tR']:g}"
    return f"{v:g}" + ("+" if v == runs[-1]["dt_over_tR"] else "")


def _methods(rows):
    present = {method_of(r) for r in rows}
    return [m for m in ALL_METHODS if m in present]


def largest_ok_table(rows) -> tuple[list[str], list[list[str]]]:
    """Rows: methods; columns: benchmarks (largest ok dt/t_R) and the smallest over them."""
    header = ["method"] + [SHORT[b] for b in BENCHMARKS] + ["all benchmarks"]
    table = []
    per = {b: by_method(rows, b) for b in BENCHMARKS}
    for m in _methods(rows):
        cells, worst = [], []
        for b in BENCHMARKS:
            runs = per[b].get(m, [])
            v = largest_within(runs) if runs else None
            cells.append(_cell(v, runs))
            if runs:
                worst.append(0.0 if v is None else v)
        table.append([m.label] + cells + [f"{min(worst):g}" if worst and min(worst) > 0 else "—"])
    return header, table


def failure_table(rows) -> tuple[list[str], list[list[str]]]:
    """Smallest failing dt/t_R per method and benchmark, with the reason (energy gained, or the run-time
    detector that stopped it), and the smallest dt a detector stopped when that is larger."""
    header = ["method"] + [SHORT[b] for b in BENCHMARKS]
    per = {b: by_method(rows, b) for b in BENCHMARKS}
    table = []
    for m in _methods(rows):
        cells = []
        for b in BENCHMARKS:
            runs = per[b].get(m, [])
            first = next((r for r in runs if r["classification"] == "failed"), None)
            if not runs:
                cells.append("")
            elif first is None:
                cells.append("none")
            else:
                text = f"{first['dt_over_tR']:g} ({failure_kind_of(first)})"
                stop = next((r for r in runs if r["classification"] == "failed"
                             and not r["reason"].startswith("energy gained")), None)
                if stop is not None and stop is not first:
                    text += f"; {stop['dt_over_tR']:g} ({failure_kind_of(stop)})"
                cells.append(text)
        table.append([m.label] + cells)
    return header, table


def accuracy_table(rows, benchmark, levels) -> tuple[list[str], list[list[str]]]:
    """Largest dt/t_R reaching each accuracy level (skin-list methods; the neighbour policy does not
    change the error), with the cost at that dt."""
    header = ["method"] + [f"error <= {lv:g}" for lv in levels]
    table = []
    for m, runs in sorted(by_method(rows, benchmark).items()):
        if m.neighbours != "skin":
            continue
        table.append([m.label] + [_cell(largest_within(runs, lv), runs) for lv in levels])
    return header, table


def neighbour_policy_check(rows) -> str:
    """How much the error changes between skin lists and a rebuild every step, same everything else
    (identical physics; many-particle scenes still differ through the order of floating-point sums)."""
    index = {(r["benchmark"], r["integrator"], r["precision"], r["damping"], r["dt_over_tR"]): r
             for r in rows if r["neighbours"] == "skin"}
    diffs = defaultdict(list)
    for r in rows:
        if r["neighbours"] != "every-step":
            continue
        s = index.get((r["benchmark"], r["integrator"], r["precision"], r["damping"], r["dt_over_tR"]))
        if s and math.isfinite(r["error"]) and math.isfinite(s["error"]):
            diffs[r["benchmark"]].append(abs(r["error"] - s["error"]))
    if not diffs:
        return ""
    parts = [f"{b}: largest |error difference| {max(v):.3g} over {len(v)} pairs" for b, v in sorted(diffs.items())]
    return "Skin lists vs rebuild every step, same method and dt: " + "; ".join(parts) + "."


def cost_table(rows, benchmark="packing", dt_target=0.2) -> tuple[list[str], list[list[str]]]:
    """Cost per method at the grid dt nearest ``dt_target``: particle-steps per CPU second and per wall
    second, CPU and wall seconds per simulated second, and the CPU-time speed relative to the package
    default (verlet/float32/restitution/skin). CPU time is what a run costs on an idle core; wall time
    on this shared machine also holds the waits for a core."""
    picked = {}
    for m, runs in by_method(rows, benchmark).items():
        ok = [r for r in runs if r["classification"] != "failed" and math.isfinite(r["cpu_particle_steps_per_s"])]
        if ok:
            picked[m] = min(ok, key=lambda r: abs(math.log(r["dt_over_tR"] / dt_target)))
    base = picked.get(BASELINE)
    header = ["method", "dt/t_R", "particle-steps per CPU s", "particle-steps per wall s", "CPU s per simulated s",
              "wall s per simulated s", "speed vs default (CPU)"]
    table = []
    for m in _methods(rows):
        if m not in picked:
            continue
        r = picked[m]
        ratio = r["cpu_particle_steps_per_s"] / base["cpu_particle_steps_per_s"] if base else float("nan")
        table.append([m.label, f"{r['dt_over_tR']:g}", f"{r['cpu_particle_steps_per_s']:.3g}",
                      f"{r['particle_steps_per_s']:.3g}", f"{r['cpu_s_per_sim_s']:.3g}",
                      f"{r['wall_s_per_sim_s']:.3g}", f"{ratio:.2f}"])
    return header, table


def factor_ratios(rows, benchmark="packing") -> list[str]:
    """Median CPU-time cost ratio of each choice against its alternative, over runs that differ only in
    that choice (same benchmark and dt, neither failed)."""
    index = {(method_of(r), r["dt_over_tR"]): r for r in rows if r["benchmark"] == benchmark
             and r["classification"] != "failed" and math.isfinite(r["cpu_particle_steps_per_s"])}
    out = []
    for field, pairs in (("neighbours", [("every-step", "skin")]), ("precision", [("float64", "float32")]),
                         ("damping", [("viscous", "restitution")]),
                         ("integrator", [("verlet_predicted", "verlet"), ("euler", "verlet")]),
                         ("tangential", [("total", "incremental")])):
        for a, b in pairs:
            ratios = []
            for (m, dt), r in index.items():
                if getattr(m, field) != a:
                    continue
                other = index.get((Method(**{**m.__dict__, field: b}), dt))
                if other:
                    ratios.append(other["cpu_particle_steps_per_s"] / r["cpu_particle_steps_per_s"])
            if ratios:
                ratios.sort()
                med = ratios[len(ratios) // 2]
                out.append(f"- {a} costs {med:.2f}x {b} (median over {len(ratios)} pairs, range "
                           f"{ratios[0]:.2f}-{ratios[-1]:.2f})")
    return out


def packing_scatter(rows, dt_max=0.0632) -> str:
    """Spread of the packing fraction over every non-failed pour at dt <= ``dt_max`` (where dt changes
    nothing measurable): an estimate of the chaotic scatter."""
    import re

    phi = []
    for r in rows:
        m = re.match(r"phi ([0-9.]+)", r["detail"]) if r["benchmark"].startswith("packing") else None
        if m and r["dt_over_tR"] <= dt_max and r["classification"] != "failed":
            phi.append(float(m[1]))
    if len(phi) < 3:
        return ""
    mean = sum(phi) / len(phi)
    std = math.sqrt(sum((p - mean) ** 2 for p in phi) / (len(phi) - 1))
    return (f"- all {len(phi)} pours at dt <= {dt_max:g} t_R (every method): phi = {mean:.4f}, std {std:.4f} "
            f"({100 * std / mean:.2f} %), range {min(phi):.4f}-{max(phi):.4f}")


def cheapest_ok(rows, benchmark):
    """The ok run with the smallest CPU seconds per simulated second."""
    ok = [r for r in rows if r["benchmark"] == benchmark and r["classification"] == "ok"
          and math.isfinite(r["cpu_s_per_sim_s"])]
    return min(ok, key=lambda r: r["cpu_s_per_sim_s"]) if ok else None


def markdown(header, table) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in table]
    return "\n".join(lines)


def _num(v) -> str:
    return "" if math.isnan(v) else f"{v:.6g}"


def write_restitution_csv(rows, path) -> int:
    """The restitution benchmark per method and dt, with dt also as a fraction of the elastic Hertz
    contact time t_c (the numbers ``Simulation(accuracy=...)`` can be built from): the largest, mean
    absolute and mean signed e_out - e_in over the contact-start phases."""
    cols = ["integrator", "precision", "damping", "neighbours", "dt_over_tR", "dt_over_tc", "max_abs_error",
            "mean_abs_error", "mean_signed_error", "classification", "reason"]
    sel = sorted((r for r in rows if r["benchmark"] == "restitution"),
                 key=lambda r: (method_of(r), r["dt_over_tR"]))
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in sel:
            w.writerow([r["integrator"], r["precision"], r["damping"], r["neighbours"], f"{r['dt_over_tR']:g}",
                        f"{r['dt_over_tc']:.6g}", _num(r["error"]), _num(r["mean_abs_error"]),
                        _num(r["mean_signed_error"]),
                        r["classification"], r["reason"]])
    return len(sel)


def recommendation(rows) -> list[str]:
    """Plain statements drawn from the table (the narrative lives in docs/tradeoff.md)."""
    out = []
    header, table = largest_ok_table(rows)
    overall = {row[0]: row[-1] for row in table}
    base = overall.get(BASELINE.label)
    if base:
        out.append(f"- The package default ({BASELINE.label}) is ok on every benchmark up to dt = {base} t_R.")
    best = max(((lbl, float(v)) for lbl, v in overall.items() if v not in ("—", "")), key=lambda t: t[1],
               default=None)
    if best:
        out.append(f"- The largest dt that is ok on every benchmark is {best[1]:g} t_R ({best[0]}).")
    for b in BENCHMARKS:
        r = cheapest_ok(rows, b)
        if r:
            out.append(f"- Cheapest ok {SHORT[b]} run: {method_of(r).label} at dt = {r['dt_over_tR']:g} t_R "
                       f"(error {r['error']:.3g}, {r['cpu_s_per_sim_s']:.3g} CPU s per simulated s).")
    levels = [1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4]
    h, t = accuracy_table(rows, "restitution", levels)
    tc = {r["dt_over_tR"]: r["dt_over_tc"] / r["dt_over_tR"] for r in rows if r["benchmark"] == "restitution"}
    if t:
        out.append("- Restitution accuracy needed -> largest dt (skin lists; full table above):")
        for k, lv in enumerate(levels):
            cand = [(row[0], float(row[k + 1].rstrip("+"))) for row in t
                    if row[k + 1] and not row[k + 1].startswith("<")]
            if not cand:
                out.append(f"  - |e_out - e_in| <= {lv:g}: no method reaches it on this grid")
                continue
            best = max(v for _, v in cand)
            who = sorted((lbl for lbl, v in cand if v == best), key=_preference)
            out.append(f"  - |e_out - e_in| <= {lv:g}: dt <= {best:g} t_R (= {best * tc.get(best, math.nan):.3g} "
                       f"t_c) with {who[0]}" + (f" (also: {', '.join(who[1:])})" if len(who) > 1 else ""))
    return out


def _preference(label: str) -> tuple:
    """Ties go to the package default's choices first (verlet, float32, restitution, skin lists)."""
    parts = label.split("/")
    order = (("verlet", "verlet_predicted", "euler"), ("f32", "f64"), ("rest", "visc"), ("skin", "rebuild"))
    return tuple(o.index(p) if p in o else 9 for o, p in zip(order, parts))


def summary_markdown(rows, refs, meta) -> str:
    counts = Counter((r["benchmark"], r["classification"]) for r in rows)
    reasons = Counter(r["reason"].split(":")[0] for r in rows if r["classification"] == "failed")
    lines = [f"# Speed vs accuracy sweep{' (quick)' if meta.get('quick') else ''}", "",
             f"`{meta['command']}` — {meta['date']}, {meta['runs']} runs in {meta['seconds']:.0f} s with "
             f"{meta['jobs']} worker processes on {meta['platform']} ({meta['cpus']} CPUs, load average "
             f"{meta['load_start']} at start, {meta['load_end']} at end), warp {meta['warp']}.", "",
             "Timings: wall-clock and CPU time of `Simulation.step` on a shared machine; the CSV has both. "
             "Compare methods by ratios of CPU time, not by absolute rates.", "",
             "## Benchmarks and tolerances", "",
             markdown(["benchmark", "tolerance", "error"],
                      [[SHORT[b], f"{t:g}", k] for b, (t, k) in TOLERANCES.items()]),
             "", "A run is *failed* when a run-time detector of the Simulation stops it (non-finite values, overlap "
             "beyond max_overlap of the radius, a sphere through a wall, tunnelling: a pair closing too fast for the step, "
             "energy runaway) or when a contact "
             f"gains energy (rebound energy restitution > {1 + ENERGY_GAIN_E:g}; gas E_end/E_0 - 1 > "
             f"{ENERGY_GAIN_GAS:g}); *inaccurate* when its error exceeds the tolerance; *ok* otherwise.", ""]
    if refs:
        lines += [PACKING_NOTE, ""]
        for d, ref in sorted(refs.items()):
            lines.append(f"- reference ({d} damping): phi = {ref['phi']:.4f} +- {ref['phi_std']:.4f} (std over "
                         f"{ref['realizations']} realizations at dt = {ref['dt_over_tR']:g} t_R), coordination "
                         f"{ref['coordination']:.3f}")
        scatter = packing_scatter(rows)
        if scatter:
            lines.append(scatter)
        lines.append("")
    lines += ["## Outcomes", "",
              markdown(["benchmark", "ok", "inaccurate", "failed"],
                       [[SHORT[b], str(counts[b, "ok"]), str(counts[b, "inaccurate"]), str(counts[b, "failed"])]
                        for b in BENCHMARKS if any(r["benchmark"] == b for r in rows)]), "",
              "Failure reasons: " + (", ".join(f"{k} ({v})" for k, v in reasons.most_common()) or "none") + ".", "",
              "## Largest ok dt/t_R per method", "",
              "The largest dt/t_R of the grid such that it and every smaller dt are ok (`+`: the largest dt "
              "tried; `< x`: not ok even at the smallest dt tried, x).", "",
              markdown(*largest_ok_table(rows)), "", "## Smallest dt/t_R that failed", "",
              "With the reason; when the first failure is an energy gain, the smallest dt at which a run-time "
              "detector stopped the run follows it.", "", markdown(*failure_table(rows)), ""]
    check = neighbour_policy_check(rows)
    if check:
        lines += [check, ""]
    lines += ["## Accuracy -> largest dt/t_R", ""]
    for b in BENCHMARKS:
        tol = TOLERANCES[b][0]
        levels = [5 * tol, 2 * tol, tol, tol / 2, tol / 5]
        h, t = accuracy_table(rows, b, levels)
        if t:
            lines += [f"### {SHORT[b]}", "", markdown(h, t), ""]
    for b in ("packing", "energy"):
        h, t = cost_table(rows, b)
        if t:
            lines += [f"## Cost: {SHORT[b]} near dt = 0.2 t_R", "", markdown(h, t), ""]
            ratios = factor_ratios(rows, b)
            if ratios:
                lines += ["Cost of one choice against its alternative, everything else equal (CPU time per "
                          "particle-step):", ""] + ratios + [""]
    lines += ["## Recommendation", ""] + recommendation(rows) + [""]
    if meta.get("plots"):
        lines += ["## Charts", ""] + [f"![{p}]({p})" for p in meta["plots"]] + [""]
    elif meta.get("plot_note"):
        lines += ["## Charts", "", meta["plot_note"], ""]
    return "\n".join(lines)


def stats_for_print(rows) -> str:
    c = Counter(r["classification"] for r in rows)
    return ", ".join(f"{k} {c[k]}" for k in ("ok", "inaccurate", "failed", "reference") if c[k])


__all__ = ["largest_ok_table", "failure_table", "accuracy_table", "cost_table", "summary_markdown",
           "write_restitution_csv", "markdown", "stats_for_print"]
