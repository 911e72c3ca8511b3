"""The wall examples, run small: a drum's torque balance, a silo that discharges, a piston's load path."""

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

import piston  # noqa: E402
import rotating_drum  # noqa: E402
import silo_discharge  # noqa: E402


def test_drum_torques_balance_gravity_on_the_bed():
    """Steady rolling: the torques the spheres put on the shell and the end plates about the axis add up
    to the moment of the bed's weight, M g x_com (angular momentum balance), averaged over 10 blocks
    (the bed's angular momentum fluctuates from block to block; its mean rate of change is zero)."""
    sim, theta, torque = rotating_drum.run(spheres=400, omega=3.0, duration=0.5, settle=0.3)
    assert 5.0 < theta < 45.0 and torque > 0.0
    m = sim.model.mass_np[:sim.num_active]
    walls, moments = [], []
    for _ in range(10):
        sim.step(500)
        walls.append(sum(load["mean_torque"][1] for load in sim.wall_loads()))
        moments.append(float(np.sum(m * sim.get("positions")[:, 0])) * 9.81)
    assert abs(np.mean(walls) - np.mean(moments)) < 0.05 * abs(np.mean(moments))


def test_silo_discharges_through_its_orifice():
    sim, times, masses = silo_discharge.run(spheres=600, orifice=0.012, settle=0.15, discharge=0.2)
    st = sim.stats()
    assert st["removed"] > 30 and np.all(np.diff(masses) >= 0)
    assert abs(st["initial_mass"] - st["removed_mass"] - st["active_mass"]) < 1e-12
    assert (sim.get("positions")[:, 2] > -0.03).all()  # nothing below the outlet's top survives a check


def test_piston_load_path_balances():
    d, f, weight, (floor, expected, sides) = piston.run(spheres=150, speed=0.02, travel=0.004, gap=0.002,
                                                         settle=0.15, rest=0.05)
    assert f.max() > 5 * weight  # the piston presses harder than the column weighs
    assert abs(floor - (expected - sides)) < 1e-3 * floor  # floor = weight + piston - side walls, at rest
