"""The examples and the CLI, run small: apex heights, the demo's USD file against the state."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import drop_pile  # noqa: E402
import drop_single  # noqa: E402

from warp_dem.cli import main  # noqa: E402
from warp_dem.usd import read_usd  # noqa: E402


def test_drop_single_apex_heights_follow_e_to_the_2n():
    measured, expected, sim = drop_single.run(restitution=0.8, height=0.05, bounces=3)
    # dt = t_c/100: restitution error ~1e-3 per impact (first order, physics-reference §7), so the
    # n-th apex (e^(2n)) may be off by ~2n x 1e-3 relative; gravity during contact adds ~g t_c / v.
    rel = measured / expected - 1.0
    assert np.all(np.abs(rel) < 2.5e-3 * np.arange(1, 4)), rel
    # and the decay is really e^2 per bounce, not a coincidence of the first apex
    ratios = measured[1:] / measured[:-1]
    assert np.allclose(ratios, 0.64, rtol=5e-3), ratios


def test_drop_pile_writes_usd_matching_the_state(tmp_path):
    out = tmp_path / "pile.usdc"
    sim, summary = drop_pile.run(out=str(out), nx=3, layers=2, duration=0.25, fps=40.0, progress=False)
    data = read_usd(out)
    assert data["frames"] == summary["frames"] == 11
    assert data["positions"].shape == (11, 18, 3)
    np.testing.assert_allclose(data["positions"][-1], sim.get("positions"), rtol=0, atol=1e-7)
    np.testing.assert_allclose(data["velocities"][-1], sim.get("velocities"), rtol=1e-6, atol=1e-7)
    q_sim = sim.get("orientations")
    q_usd = data["orientations"][-1]
    sign = np.sign(np.sum(q_sim * q_usd, axis=1))[:, None]  # q and -q are the same rotation
    assert np.max(np.abs(q_usd * sign - q_sim)) < 2e-3
    np.testing.assert_allclose(data["radii"], sim.scene.radii, rtol=1e-6)
    np.testing.assert_array_equal(data["materials"], sim.get("material"))  # per-instance primvars
    opened = Usd.Stage.Open(str(out))  # held: a prim of a freed stage is invalid
    pv = UsdGeom.PrimvarsAPI(opened.GetPrimAtPath("/World/Particles")).GetPrimvar("radius")
    assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
    np.testing.assert_allclose(np.asarray(pv.Get()), sim.get("radii"), rtol=1e-6)
    # the spheres fell and came to rest on the floor, inside the box
    z = sim.get("positions")[:, 2]
    assert np.all(z > 0.5 * sim.scene.radii) and z.max() < 0.06
    # instance transforms from USD itself
    stage = Usd.Stage.Open(str(out))
    pi = UsdGeom.PointInstancer(stage.GetPrimAtPath("/World/Particles"))
    xf = pi.ComputeInstanceTransformsAtTime(Usd.TimeCode(10), Usd.TimeCode(10))
    t = np.array([[m[3][0], m[3][1], m[3][2]] for m in xf])
    np.testing.assert_allclose(t, sim.get("positions"), atol=1e-7)


def test_cli_demo_runs_and_prints_summary(tmp_path, capsys):
    out = tmp_path / "d.usda"
    assert main(["demo", "--out", str(out), "--nx", "2", "--layers", "2", "--duration", "0.05", "--quiet"]) == 0
    line = capsys.readouterr().out
    assert "8 particles" in line and "particle-steps/s" in line and out.exists()
    assert read_usd(out)["frames"] == 4


def test_cli_bad_input_is_a_clear_error(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "x.obj"), "--duration", "0.01", "--quiet"]) == 2
    assert "path" in capsys.readouterr().err


def test_cli_help_documents_every_command():
    out = subprocess.run([sys.executable, "-m", "warp_dem.cli", "--help"], capture_output=True, text=True, check=True)
    for command in ("demo",):
        assert command in out.stdout
