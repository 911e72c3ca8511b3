"""examples/hopper.py, run small: beads from an inlet run through the STL hopper onto the floor."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import hopper  # noqa: E402


def test_beads_pass_through_the_loaded_hopper(tmp_path):
    sim, below = hopper.run(count=60, duration=0.35, out=str(tmp_path / "hopper.usdc"))
    assert sim.stats()["inserted"] == 60 and below > 0
    from warp_dem.usd import read_usd

    d = read_usd(tmp_path / "hopper.usdc")
    assert d["varying"] and len(d["ids"][-1]) == 60
