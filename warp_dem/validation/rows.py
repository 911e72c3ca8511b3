"""Result rows of ``warp-dem validate``: one figure each, checked (hard) or reported.

A row is a plain dict (JSON-ready):
    test, quantity, measured, reference, tolerance, kind, passed [, note]
kind "rel": passed iff |measured - reference| <= tolerance |reference|; "abs": iff |measured - reference|
<= tolerance (NaN never passes). kind "report": a figure with no pass/fail (tolerance and passed are None,
reference may be None). The suite adds ``case`` and ``float32`` (the same figure from a float32 rerun).
"""

from __future__ import annotations

import math

HARD_KINDS = ("rel", "abs")


def _num(x):
    return None if x is None else float(x)


def check(test: str, quantity: str, measured, reference, tolerance: float, kind: str = "rel",
          note: str = "") -> dict:
    """A hard row (fails the suite when it does not pass)."""
    if kind not in HARD_KINDS:
        raise ValueError(f"kind={kind!r}; allowed: 'rel', 'abs'")
    m, r, tol = float(measured), float(reference), float(tolerance)
    err = abs(m - r)
    limit = tol * abs(r) if kind == "rel" else tol
    row = {"test": test, "quantity": quantity, "measured": m, "reference": r, "tolerance": tol, "kind": kind,
           "passed": bool(math.isfinite(err) and err <= limit)}
    if note:
        row["note"] = note
    return row


def report(test: str, quantity: str, measured, reference=None, note: str = "") -> dict:
    """A report-only row: shown and written, never failing."""
    row = {"test": test, "quantity": quantity, "measured": _num(measured), "reference": _num(reference),
           "tolerance": None, "kind": "report", "passed": None}
    if note:
        row["note"] = note
    return row


def is_hard(row: dict) -> bool:
    return row.get("kind") in HARD_KINDS


def error(row: dict) -> float | None:
    """|measured - reference|, relative for kind "rel" (None when either is missing)."""
    m, r = row.get("measured"), row.get("reference")
    if m is None or r is None:
        return None
    d = abs(m - r)
    return d / abs(r) if row.get("kind") == "rel" and r != 0 else d
