"""Output files are replaced whole or not at all (warp_dem/files.py)."""

import pytest

from warp_dem.files import atomic_path, write_text


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "v.json"
    write_text(target, "old\n")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(target) as tmp:
            tmp.write_text("half of the ne")
            raise KeyboardInterrupt  # Ctrl-C in the middle of a write
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.json"]


def test_a_write_replaces_the_file_whole(tmp_path):
    target = tmp_path / "runs.csv"
    write_text(target, "a\n")
    write_text(target, "b\n")
    assert target.read_text() == "b\n" and sorted(p.name for p in tmp_path.iterdir()) == ["runs.csv"]
