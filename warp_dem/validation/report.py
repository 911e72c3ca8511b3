"""The ``warp-dem validate --report DIR`` output: DIR/README.md and PNG plots (matplotlib, optional).

Markdown only needs the suite's result; plots are drawn by ``plots.py`` when matplotlib imports
(``pip install warp-dem[plot]``), otherwise the report says so and lists no figures.
"""

from __future__ import annotations

from pathlib import Path

from ..files import write_text
from .rows import error, is_hard
from .suite import fmt, result_text, table_cells, tolerance_text

FRICTION_CONVENTION = """\
**Friction cap.** The Coulomb limit is mu * max(F_n, 0), where F_n = max(k_n delta^(3/2) + c_n d(delta)/dt, 0)
is the clipped normal force: never attractive. With the restitution-corrected damping (beta solved for the
clipped contact, `restitution.py`), the normal impulse is exactly m* v (1 + e) with the *requested* e, so a
contact whose friction is saturated throughout receives the tangential impulse mu m* v (1 + e), and the
rigid-body sliding limits of tests 4-8 (physics-reference §1.4) hold with the requested e. A cap
mu |F_n| on a normal force allowed to turn tensile would add twice the tensile impulse fraction to the
friction impulse (+6.7 % at e = 0.5, physics-reference §3.4), and the uncorrected closed-form beta with
clipping would return a restitution different from the one requested. On slip the spring is rescaled to carry
the capped force alone (xi = -F_t/k_t), so the friction force stays at the cap and opposes the slip; folding
the dashpot into the spring as well (xi = -(F_t + c_t v_t)/k_t) flipped it at contact onset and cost test 6
12-16 % of its friction impulse on the sliding branch (beta off by up to 0.13 at t_c/100, more at smaller dt)."""

CONVENTIONS = """\
* Lever arms: R for a sphere on a wall, R - delta/2 (the mid-overlap contact point) between spheres; the
  measured contact-point velocities (tests 5-8) use the full radii, so test 8 differs from test 6 by O(delta/R).
* Time steps are fractions of the elastic Hertz contact time t_c at the impact's normal speed, stated in
  each row's note (Chung & Ooi); the kinematics, energy and objectivity cases use the package's automatic
  dt (min(0.2 t_R, t_H/20)) unless their note says otherwise.
* *checked* rows pass when |measured - reference| <= tolerance (x |reference| for `rel`); *report* rows
  have no reference solution in the physics sheet (micro-slip branches of tests 4-6) or are context.
* The `float32` column is the same case rerun in single precision: reported, never failing (float32
  positions resolve ~6e-8 of their magnitude, physics-reference §8).
* Contact-start phase: where a row says "worst of N phases" the first contact starts at N different
  points within a step; e errors depend strongly on it (physics-reference §7)."""


def _table(header, rows) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return out


def accuracy_rows(rows) -> list[tuple]:
    """Worst error of each checked quantity per case: (case, quantity, worst error, kind, tolerance,
    rows, all passed, note)."""
    groups: dict = {}
    for r in rows:
        if is_hard(r):
            groups.setdefault((r.get("case", ""), r["quantity"]), []).append(r)
    out = []
    for (case, q), rs in groups.items():
        errs = [error(r) for r in rs]
        worst = max((e for e in errs if e is not None), default=None)
        note = next((r.get("note") for r in rs if r.get("note")), "")
        ok = "yes" if all(r["passed"] for r in rs) else (
            "known deviation" if all(r["passed"] or r.get("known_issue") for r in rs) else "**no**")
        out.append((case, q, fmt(worst), rs[0]["kind"], f"{rs[0]['tolerance']:.2g}", len(rs), ok, note))
    return out


def markdown(result: dict, figures: list[tuple[str, str]], plot_note: str = "") -> str:
    s, rows = result["summary"], result["rows"]
    lines = ["# warp_dem validation report", ""]
    lines += [f"Made by `{s.get('command') or 'warp-dem validate'}` on {s['date']}, "
              f"{s['platform']}; warp_dem {s['versions'].get('warp_dem')}, warp {s['versions'].get('warp')}, "
              f"numpy {s['versions'].get('numpy')}.", ""]
    verdict = "no unexpected failure" if s["passed"] else f"**{s['hard_failed']} checked rows FAILED**"
    known = f", {s['known_failed']} failing rows are known deviations (below)" if s.get("known_failed") else ""
    lines += [f"**Result:** {verdict}: {s['hard_passed']}/{s['hard_rows']} checked rows passed{known}, "
              f"{s['report_rows']} report rows; {'quick' if s['quick'] else 'full'} run, {s['precision']}"
              f"{' with a float32 rerun' if s['float32_rerun'] else ''}, {s['seconds']:.1f} s wall.", ""]
    for title, sel, text in (
            ("Failing rows", lambda r: not r["passed"] and not r.get("known_issue"), "note"),
            ("Known deviations of the package (failing, not failing the suite)",
             lambda r: r.get("known_issue"), "known_issue"),
            ("Stale known deviations (these rows now pass: remove their entry in suite.KNOWN_ROWS)",
             lambda r: r.get("known_issue_stale"), "known_issue_stale")):
        sel_rows = [r for r in rows if is_hard(r) and sel(r)]
        if sel_rows:
            texts = list(dict.fromkeys(r.get(text, "") for r in sel_rows if r.get(text)))
            lines += [f"## {title}", ""] + [f"* {t}" for t in texts if text != "note"] + [""]
            lines += _table(("test", "quantity", "measured", "reference", "tolerance", "float32", "note"),
                            [(r["test"], r["quantity"], fmt(r["measured"]), fmt(r["reference"]), tolerance_text(r),
                              fmt(r.get("float32")), r.get("note", "")) for r in sel_rows])
            lines.append("")
    lines += ["## Conventions", "", FRICTION_CONVENTION, "", CONVENTIONS, ""]
    lines += ["## Accuracy at the stated time step", "",
              "Worst error of each checked quantity over the case's rows (relative for `rel`, absolute for `abs`).",
              ""]
    lines += _table(("case", "quantity", "worst error", "kind", "tolerance", "rows", "all pass", "dt / note"),
                    accuracy_rows(rows))
    lines += ["", "## Plots", ""]
    if plot_note:
        lines += [plot_note, ""]
    for name, caption in figures:
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    lines += ["## Cases", ""]
    lines += _table(("case", "what", "rows", "failed", "known dev.", "s (float64)", "s (float32)", "error"),
                    [(c["case"], c.get("title", ""), c["rows"], c["hard_failed"], c.get("known_failed", 0),
                      c["seconds"], "-" if c["seconds_float32"] is None else c["seconds_float32"], c["error"] or "")
                     for c in s["cases"]])
    lines += ["", "## All rows", ""]
    for c in s["cases"]:
        rs = [r for r in rows if r.get("case") == c["case"]]
        lines += [f"### {c['case']}", ""]
        lines += _table(("test", "quantity", "measured", "reference", "tolerance", "result", "float32"),
                        [table_cells(r)[:5] + (f"**{result_text(r)}**" if result_text(r) == "FAIL" else result_text(r),
                                               table_cells(r)[6]) for r in rs])
        lines.append("")
    return "\n".join(lines)


def write_report(result: dict, directory) -> list[str]:
    """Write DIR/README.md and the PNG plots; returns one line per file written (or skipped)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    messages, figures, note = [], [], ""
    try:
        from . import plots
    except ModuleNotFoundError as e:  # matplotlib missing (an optional dependency)
        if not (e.name or "").startswith("matplotlib"):
            raise
        note = "Plots need matplotlib: `pip install warp-dem[plot]` (or `pip install matplotlib`), then rerun."
        messages.append("no plots: " + note)
    else:
        drawn, failures = plots.draw_all(result, d)
        for name, caption in drawn:
            figures.append((name, caption))
            messages.append(f"wrote {d / name}")
        messages += failures
        note = "\n".join(f"* {f}" for f in failures)
    write_text(d / "README.md", markdown(result, figures, note) + "\n")
    messages.append(f"wrote {d / 'README.md'}")
    return messages
