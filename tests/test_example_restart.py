"""examples/restart.py, run small: the resumed run equals the uninterrupted one bit for bit."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import restart  # noqa: E402


def test_restart_example_is_bit_for_bit(tmp_path):
    dx, dv, t, contacts = restart.run(steps=5000, out=str(tmp_path / "run.npz"), nx=3, layers=2)
    assert contacts > 0  # saved mid-pile: springs live in the checkpoint
    assert dx == 0.0 and dv == 0.0 and t > 0
