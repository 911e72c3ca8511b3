"""``warp-dem tradeoff --quick``: the sweep runs through the CLI, writes the documented files and CSV
schema, its failure detectors fire on runs known to fail (dt = 2 t_R; an elastic impact at 0.632 t_R
that gains energy) and stay quiet on runs known to be fine (verlet, float64, dt = 0.1 t_R)."""

import contextlib
import csv
import dataclasses
import io
import math

import pytest

import warp_dem as wd
from warp_dem import cli
from warp_dem.tradeoff import COLUMNS, TOLERANCES, charts, plan, read_csv, report, write_outputs
from warp_dem.tradeoff.benchmarks import _method, failure_kind
from warp_dem.tradeoff.sweep import CLASSES, references_from_rows

DETECTOR_KINDS = ("non-finite", "overlap", "wall", "energy runaway", "tunnelling")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    d = tmp_path_factory.mktemp("tradeoff")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = cli.main(["tradeoff", "--quick", "--quiet", "--out", str(d), "--jobs", "2"])
    return rc, out.getvalue(), d, read_csv(d / "runs.csv")


def _row(rows, benchmark, dt, method=plan.REFERENCE):
    hits = [r for r in rows if r["benchmark"] == benchmark and r["dt_over_tR"] == dt
            and (r["integrator"], r["precision"], r["damping"], r["neighbours"], r["tangential"]) == (
                method.integrator, method.precision, method.damping, method.neighbours, method.tangential)]
    assert len(hits) == 1, (benchmark, dt, hits)
    return hits[0]


def test_quick_writes_files_and_schema(quick):
    rc, text, d, rows = quick
    assert rc == 0
    for name in ("runs.csv", "restitution_error.csv", "summary.md"):
        assert (d / name).is_file(), name
    with open(d / "runs.csv", newline="") as fh:
        assert tuple(next(csv.reader(fh))) == COLUMNS
    assert len(rows) == len(plan.quick_sweep())
    assert {r["benchmark"] for r in rows} == set(plan.BENCHMARKS) | {"packing_reference"}
    for r in rows:
        assert r["classification"] in CLASSES, r
        assert r["integrator"] in plan.INTEGRATORS and r["precision"] in plan.PRECISIONS
        assert r["damping"] in plan.DAMPINGS and r["neighbours"] in plan.NEIGHBOURS
        assert r["tangential"] in plan.TANGENTIALS
        assert r["dt_s"] > 0 and r["dt_over_tR"] > 0
        if r["classification"] == "failed" and r["steps"] == 0:  # stopped when built (tunnelling at t = 0)
            assert "tunnelling" in r["reason"], r
        else:
            assert r["steps"] >= 1
            assert r["particle_steps_per_s"] > 0 and r["wall_s_per_sim_s"] > 0
        base = r["benchmark"].removesuffix("_reference")
        assert r["tolerance"] == TOLERANCES[base][0] and r["error_kind"] == TOLERANCES[base][1]
        if r["classification"] in ("ok", "inaccurate"):
            assert math.isfinite(r["error"]) and (r["error"] > r["tolerance"]) == (r["classification"] == "inaccurate")
        if r["classification"] != "ok":
            assert r["reason"], r
    summary = (d / "summary.md").read_text()
    assert "## Largest ok dt/t_R per method" in summary and "## Recommendation" in summary
    assert "| verlet/f64/rest/skin/incr |" in summary
    with open(d / "restitution_error.csv", newline="") as fh:
        res = list(csv.DictReader(fh))
    assert len(res) == sum(r["benchmark"] == "restitution" for r in rows)
    assert all(float(x["dt_over_tc"]) < float(x["dt_over_tR"]) for x in res)  # t_c > t_R
    if charts.have_matplotlib():
        assert (d / "error_vs_cost.png").stat().st_size > 1000 and (d / "error_vs_dt.png").stat().st_size > 1000
    assert "tradeoff: wrote" in text


@pytest.mark.parametrize("benchmark", ["packing", "energy", "duration", "restitution"])
def test_detectors_fire_at_two_rayleigh_times(quick, benchmark):
    """dt = 2 t_R: the run-time detectors of the Simulation stop the run; the reason names one."""
    r = _row(quick[3], benchmark, 2.0)
    assert r["classification"] == "failed"
    assert r["reason"].split(":")[0] in DETECTOR_KINDS, r["reason"]


def test_elastic_impact_gaining_energy_fails(quick):
    """Test 1 (e = 1) at 0.632 t_R rebounds faster than it came in (e_out = 1.019): the run-time energy
    detector (1 % of the energy scale) stops it, or the post-run check calls it failed."""
    r = _row(quick[3], "duration", 0.632)
    assert r["classification"] == "failed", r["reason"]
    assert r["reason"].startswith(("energy gained", "energy runaway")), r["reason"]


@pytest.mark.parametrize("benchmark", ["duration", "rebound", "energy", "packing"])
def test_quiet_on_fine_runs(quick, benchmark):
    r = _row(quick[3], benchmark, 0.1)
    assert r["classification"] == "ok", r["reason"]


@pytest.mark.parametrize("benchmark", ["rebound", "packing"])
def test_the_total_tangential_form_is_a_method_of_the_study(quick, benchmark):
    """The tangential form is a method choice on the benchmarks it can change: both forms run and are
    classified; the rebound angle is within tolerance in both (the quick 216-sphere pour's packing
    scatters by about 2 % between any two pours, so only "not failed" is asserted there)."""
    total = dataclasses.replace(plan.REFERENCE, tangential="total")
    a, b = _row(quick[3], benchmark, 0.1), _row(quick[3], benchmark, 0.1, total)
    if benchmark == "rebound":
        assert a["classification"] == b["classification"] == "ok", (a["reason"], b["reason"])
    else:
        assert "failed" not in (a["classification"], b["classification"]), (a["reason"], b["reason"])


def test_inaccurate_is_not_failed(quick):
    """The half-step dashpot misses e = 0.5 by more than 2e-3 at 0.1 t_R: inaccurate, no detector."""
    r = _row(quick[3], "restitution", 0.1)
    assert r["classification"] == "inaccurate" and r["reason"].startswith("error ")


def test_outputs_without_matplotlib(quick, tmp_path):
    """Without matplotlib the CSV and tables are still written and the summary says how to get plots."""
    _, _, d, rows = quick
    meta = {"command": "test", "date": "", "runs": len(rows), "seconds": 0.0, "jobs": 1, "platform": "",
            "cpus": 1, "load_start": "", "load_end": "", "warp": ""}
    files = write_outputs(rows, references_from_rows(rows), meta, str(tmp_path), plots=False)
    assert not any(f.endswith(".png") for f in files)
    assert "pip install 'warp-dem[plot]'" in (tmp_path / "summary.md").read_text()
    again = read_csv(tmp_path / "runs.csv")
    assert [(r["benchmark"], r["classification"], r["reason"]) for r in again] == [
        (r["benchmark"], r["classification"], r["reason"]) for r in rows]


def test_failure_kinds_from_messages():
    cases = {"particle 3 has a non-finite position, velocity or spin at step 9; likely cause": "non-finite",
             "particle 3 overlaps a neighbour by more than 0.25 of the smaller radius at step 2": "overlap",
             "particle 1 passed through a wall at step 4; likely cause": "wall",
             "energy runaway: kinetic + gravitational energy exceeds its initial bound": "energy runaway",
             "neighbour capacity exceeded: particle 0 has 20 candidate": "neighbour overflow",
             "at step 0: particles 1 and 2 approach each other by more than 0.25 of the smaller radius in one step":
                 "tunnelling",
             "at step 3: particle 4 moves more than its own radius in one step": "tunnelling"}
    for msg, kind in cases.items():
        assert failure_kind(wd.SimulationError(msg)) == kind
    assert failure_kind(RuntimeError("contact did not end within 10 steps")) == "contact did not end"


def test_method_patch_is_restored():
    original = wd.Simulation
    with pytest.raises(KeyError):
        with _method({"integrator": "euler"}, []):
            assert wd.Simulation is not original
            raise KeyError
    assert wd.Simulation is original


def test_tables_and_pareto_front():
    def row(dt, cls, err, cost=1.0):
        return {"benchmark": "restitution", "integrator": "verlet", "precision": "float64", "damping": "restitution",
                "neighbours": "skin", "dt_over_tR": dt, "classification": cls, "error": err,
                "wall_s_per_sim_s": cost}

    runs = [row(0.02, "ok", 1e-4), row(0.05, "ok", 1e-3), row(0.1, "inaccurate", 5e-3), row(0.2, "ok", 1e-3),
            row(2.0, "failed", math.nan)]
    assert report.largest_within(runs) == 0.05  # the ok at 0.2 beyond an inaccurate 0.1 does not count
    assert report.largest_within(runs, 1e-2) == 0.2
    assert report.first_failure(runs) == 2.0
    assert charts.pareto_front([(1, 5), (2, 3), (3, 4), (4, 1)]) == [(1, 5), (2, 3), (4, 1)]
