"""The wall examples, run small (loaded with ``runpy.run_path``, checked by their own ``check``): a cohesive
drum whose bed cakes, a
drum's torque balance, a silo that discharges past its flow sensor, a piston's load path; their numbers come
from warp_dem.analysis (measures.py)."""

import runpy
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def example(name: str) -> dict:
    """The globals of examples/NAME.py, loaded as a script is (``__name__`` is not "__main__")."""
    return runpy.run_path(str(EXAMPLES / f"{name}.py"))


def test_drum_torques_balance_gravity_on_the_bed():
    """Steady rolling: the torques the spheres put on the shell and the end plates about the axis add up
    to the moment of the bed's weight, M g x_com (angular momentum balance), averaged over 10 blocks."""
    ex = example("rotating_drum")
    result = ex["run"](**ex["SMALL"])
    assert len(result["walls"]) == 34  # 24 blocks to steady rolling, then the 10 the balance is taken over
    ex["check"](result)
    with pytest.raises(AssertionError):  # the check can fail: without the end plates' share, say
        ex["check"](dict(result, walls=result["walls"] * 1.06))


def test_silo_discharges_through_its_orifice():
    ex = example("silo_discharge")
    result = ex["run"](**ex["SMALL"])
    ex["check"](result)  # > 5 % discharged (> 30), mass through the orifice monotonic, mass conserved to 1e-12 kg
    st = result["sim"].stats()
    assert st["initial"] == 600 and st["removed"] > 30
    # the PlaneFlow sensor saw every bead the outlet removed: less than that through the orifice fails the check
    assert result["masses"][-1] >= st["removed_mass"] > 0 and result["rate"] > 0
    with pytest.raises(AssertionError):
        ex["check"](dict(result, masses=result["masses"] * 0.9))


def test_piston_load_path_balances():
    ex = example("piston")
    result = ex["run"](**ex["SMALL"])
    ex["check"](result)  # peak > 5 x weight; floor = weight + piston - side walls, to 1e-3, at rest
    assert np.all(np.diff(result["travel"]) >= 0.0) and result["travel"][-1] == pytest.approx(0.004)


def test_a_cohesive_bed_stands_steeper_in_the_drum(tmp_path):
    ex = example("cohesive_drum")
    result = ex["run"](**ex["SMALL"])
    ex["check"](result)  # the dry bed rolls, the most cohesive (Bo ~ 120) has caked
    assert result["bond"][0] == 0.0 and result["bond"][-1] > 100.0
    with pytest.raises(AssertionError):  # the check can fail: beds alike
        ex["check"](dict(result, theta_std=np.full(2, result["theta_std"][0])))
    ex["plot"](result, tmp_path / "angle.png")
    assert (tmp_path / "angle.png").stat().st_size > 1000
