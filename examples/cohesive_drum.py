"""A rotating drum of cohesive beads: the dynamic angle of repose against the SJKR cohesion energy density.

    python examples/cohesive_drum.py [--energy-densities 0 1e5 2e5 2.5e5 3e5] [--spheres 1500]
                                     [--duration 1.0] [--plot drum_cohesive.png] [--small]

The drum of examples/scenes/drum_cohesive.toml (radius 50 mm, 3 rad/s, beads of radius 1.5 mm, mu = 0.5,
mu_r = 0.05, dry walls), read from the scene file, its beads' cohesion energy density k set to each value in
turn (0: dry). After 0.5 s of settling into steady rolling, the dynamic angle of repose (``analysis.repose_angle``)
is averaged over blocks of 500 steps. Each k is stated with its cohesive Bond number, Bo = F_pull / (m g):
F_pull is the largest tension an SJKR contact of two beads holds when pulled apart slowly, the least of
F(delta) = K delta^(3/2) - 2 pi k R* delta (the small-overlap area A = 2 pi R* delta, K = 4/3 E* sqrt(R*)):
F_pull = 2 pi k R* delta* / 3 at delta* = (4 pi k R* / (3 K))^2, so Bo grows as k^3.

What it shows, with these soft beads (E = 5 MPa; 2026-12-22, 1500 beads, 1 s each): the dry bed rolls at
20.6 degrees; at k = 1e5 (Bo 4.4) it is within its block-to-block spread of that (22.2); by k = 2e5 (Bo 36)
it has caked: one clump that slides on the dry drum at a steady 7 to 9 degrees, its spread a fraction of
the rolling bed's. Cohesion changes little until it cakes because an SJKR contact's well (the energy that
parts it, pi k R* delta_e^2 / 5, delta_e = 9 pi^2 k^2 R* / (4 E*^2)) grows as k^5: at k = 1e5 it is a
tenth of a bead's kinetic energy at 0.1 m/s, at 2e5 four times it. The run-to-run scatter near the
caking point is large (a second sitting gave 16.5 degrees at k = 2.5e5 on two threads).

The check: the dry bed rolls (10 to 35 degrees, spread over blocks > 0.3 degrees), and the most cohesive one
has caked (its spread under a third of the dry bed's).

As every example here: ``run(**kwargs)`` returns a result dict, ``run(**SMALL)`` is the size the tests
run, and ``check(result)`` asserts what the example shows; run as a script, it runs (full size, or
``--small``), prints, plots and checks.
"""

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

import warp_dem as wd
from warp_dem import analysis as an
from warp_dem import scenefile

SCENE = Path(__file__).resolve().parent / "scenes" / "drum_cohesive.toml"
AXIS = (0.0, 1.0, 0.0)
BLOCK = 500
#: the tests' size: 400 beads, dry and caked, 0.3 s to settle and 0.25 s measured
SMALL = dict(energy_densities=(0.0, 3e5), spheres=400, duration=0.55, settle=0.3)


def bond_number(k: float, material: wd.Material, radius: float, g: float = 9.81) -> float:
    """The cohesive Bond number of two beads of ``radius`` [m] and ``material`` with SJKR's ``k`` [J/m^3]
    (module docstring)."""
    r_eff = 0.5 * radius
    e_star = 1.0 / (2.0 * (1.0 - material.poisson_ratio**2) / material.youngs_modulus)
    stiff = 4.0 / 3.0 * e_star * math.sqrt(r_eff)
    delta = (4.0 * math.pi * k * r_eff / (3.0 * stiff)) ** 2
    pull = 2.0 * math.pi * k * r_eff * delta / 3.0
    weight = 4.0 / 3.0 * math.pi * radius**3 * material.density * g
    return pull / weight


def scene_with(k: float, spheres: int):
    """The scene file's drum with the beads' k (0: dry; the walls stay dry) and the first ``spheres`` beads
    of its fill."""
    scene, _ = scenefile.read(SCENE)
    beads = scene.materials[0]
    scene.materials[0] = dataclasses.replace(beads, cohesion=wd.SJKR(k) if k > 0 else None)
    keep = np.arange(min(spheres, scene.num_spheres))
    return scene.reordered(keep)


def run(energy_densities=(0.0, 1e5, 2e5, 2.5e5, 3e5), spheres=1500, duration=1.0, settle=0.5) -> dict:
    """For each k: settle for ``settle`` s, then average the dynamic angle over blocks of 500 steps until
    ``duration``. Returns {"k" [J/m^3], "bond", "theta" [deg] (mean), "theta_std" [deg] (block to block),
    "spheres", "time" [s]}."""
    thetas, spread, bonds = [], [], []
    for k in energy_densities:
        scene = scene_with(k, spheres)
        sim = wd.Simulation(scene, check_every=BLOCK)
        sim.step(int(settle / sim.dt) // BLOCK * BLOCK)
        angles = []
        for _ in range(max(int((duration - settle) / sim.dt) // BLOCK, 1)):
            sim.step(BLOCK)
            angles.append(an.repose_angle(sim, AXIS))
        thetas.append(float(np.mean(angles)))
        spread.append(float(np.std(angles)))
        bonds.append(bond_number(k, scene.materials[0], float(scene.radii.max())))
    return {"k": np.asarray(energy_densities, dtype=float), "bond": np.asarray(bonds), "theta": np.asarray(thetas),
            "theta_std": np.asarray(spread), "spheres": spheres, "time": duration}


def check(result: dict) -> None:
    """The dry bed rolls (10 < theta < 35 degrees, its block-to-block spread > 0.3 degree); the most cohesive
    bed has caked (its spread under a third of the dry bed's)."""
    theta, spread, k = result["theta"], result["theta_std"], result["k"]
    dry, sticky = int(np.argmin(k)), int(np.argmax(k))
    assert k[dry] == 0.0 and 10.0 < theta[dry] < 35.0 and spread[dry] > 0.3, (theta, spread)
    assert spread[sticky] < spread[dry] / 3.0, (k, theta, spread)


def plot(result: dict, path) -> None:
    """The dynamic angle against k (error bars: the block-to-block spread), the Bond number on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, a = plt.subplots(figsize=(5.2, 3.6))
    a.errorbar(result["k"] / 1e3, result["theta"], yerr=result["theta_std"], fmt="C3o-", capsize=3)
    for k, bo, th in zip(result["k"], result["bond"], result["theta"]):
        a.annotate(f"Bo = {bo:.2g}", (k / 1e3, th), textcoords="offset points", xytext=(4, -12), fontsize=7)
    a.set(xlabel="SJKR cohesion energy density k [kJ/m^3]", ylabel="dynamic angle of repose [deg]",
          title=f"cohesive drum: {result['spheres']} beads of 1.5 mm, 3 rad/s")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--energy-densities", type=float, nargs="+", default=[0.0, 1e5, 2e5, 2.5e5, 3e5])
    p.add_argument("--spheres", type=int, default=1500)
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds of each run (0.5 s settle)")
    p.add_argument("--plot", default=None, help="write the angle against k to this PNG")
    p.add_argument("--small", action="store_true", help="the tests' size")
    a = p.parse_args(argv)
    kwargs = SMALL if a.small else dict(energy_densities=tuple(a.energy_densities), spheres=a.spheres,
                                        duration=a.duration)
    result = run(**kwargs)
    for k, bo, th, sd in zip(result["k"], result["bond"], result["theta"], result["theta_std"]):
        print(f"cohesive_drum: k = {k:9.4g} J/m^3  Bo = {bo:8.3g}  dynamic angle {th:5.1f} deg (+- {sd:.1f})")
    if a.plot:
        plot(result, a.plot)
    check(result)
    return result


if __name__ == "__main__":
    main()
