"""Ctrl-C and SIGTERM during `warp-dem demo`: a clean exit (130, 143) that says what the file holds, the
file readable with every frame recorded, no temporary left; and the leftovers of a SIGKILLed run removed."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from warp_dem.usd import UsdWriter, read_usd

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT = 300.0  # s: the first run of a fresh checkout compiles the kernels


def _start_demo(out):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # A shell starts background jobs with SIGINT ignored, and Python keeps an inherited SIG_IGN:
    # give the child the default action, so that its Python turns SIGINT into KeyboardInterrupt.
    return subprocess.Popen(
        [sys.executable, "-m", "warp_dem.cli", "demo", "--out", str(out), "--nx", "2", "--layers", "2",
         "--duration", "1000", "--quiet"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _wait_for(path, proc):
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"demo exited with {proc.returncode} before writing: {proc.communicate()[1]}")
        if time.monotonic() - t0 > START_TIMEOUT:
            proc.kill()
            pytest.fail(f"{path} did not appear within {START_TIMEOUT} s")
        time.sleep(0.05)
    time.sleep(0.5)  # some frames past the first save


@pytest.mark.parametrize("signum, status, said", [(signal.SIGINT, 130, "interrupted (SIGINT)"),
                                                  (signal.SIGTERM, 143, "terminated (SIGTERM)")])
def test_signal_during_demo_saves_the_frames(tmp_path, signum, status, said):
    out = tmp_path / "drop.usdc"
    proc = _start_demo(out)
    try:
        _wait_for(out, proc)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("warp-dem")]
    assert len(lines) == 1 and lines[0].startswith(f"warp-dem demo: {said}; saved "), err
    assert str(out) in lines[0]
    m = re.search(r"saved (\d+) frames \(simulated t = 0 to ([0-9.e+-]+) s", lines[0])
    d = read_usd(out)
    # Every frame recorded is in the file, not only those up to the last periodic save (every 10th).
    assert d["frames"] >= 2 and d["frames"] == int(m.group(1))
    assert (d["frames"] - 1) / d["fps"] == pytest.approx(float(m.group(2)), rel=1e-3)
    assert sorted(os.listdir(tmp_path)) == ["drop.usdc", "drop.usdc.clips"] and not any(".tmp" in p.name for p in tmp_path.rglob("*"))  # no temporary left


def _frame(i, n=4):
    z, q = np.zeros((n, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return z + i, q, z, z


def test_leftover_temporaries_of_a_killed_run_are_removed(tmp_path):
    """A SIGKILL while saving leaves our temporary (.NAME.tmp.SUFFIX) or the one USD's Export writes first
    (its stem + 6 characters); the next writer for that target removes both, and nothing else."""
    out = tmp_path / "run.usdc"
    ours, usds = tmp_path / ".run.usdc.tmp.usdc", tmp_path / ".run.usdc.tmp.Xy12Zq"
    unrelated = [tmp_path / ".other.usdc.tmp.usdc", tmp_path / "notes.txt", tmp_path / ".run.usdc.tmp.longer123"]
    clips = tmp_path / "run.usdc.clips"  # and an earlier run's clips, which this run replaces
    clips.mkdir()
    old = [clips / "000000.usdc", clips / "000007.usdc", clips / ".000008.usdc.tmp.usdc", clips / "manifest.usda"]
    kept = clips / "readme.txt"
    for p in [ours, usds, *unrelated, *old, kept]:
        p.write_bytes(b"half a file")
    with UsdWriter(out, np.ones(4)) as w:
        assert not ours.exists() and not usds.exists() and not any(p.exists() for p in old)
        w.write_frame(*_frame(0))
    assert sorted(os.listdir(tmp_path)) == sorted(p.name for p in [out, clips, *unrelated])
    assert sorted(os.listdir(clips)) == ["000000.usdc", "manifest.usda", "readme.txt"]
    assert read_usd(out)["frames"] == 1


def test_temporary_name_matches_a_killed_save(tmp_path, monkeypatch):
    """The name the leftover test uses is the one a writer really saves through (so the test above
    covers what a SIGKILL mid-save leaves): catch the temporary at the moment of the rename."""
    seen, real_replace = [], os.replace

    def spy(src, dst):
        seen.append(Path(src).name)
        real_replace(src, dst)

    monkeypatch.setattr("warp_dem.usd.os.replace", spy)
    with UsdWriter(tmp_path / "run.usdc", np.ones(4)) as w:
        w.write_frame(*_frame(0))
    assert seen == [".000000.usdc.tmp.usdc", ".manifest.usda.tmp.usda", ".run.usdc.tmp.usdc"]  # clip first, root last
