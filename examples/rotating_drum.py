"""A rotating drum in the rolling regime: the dynamic angle of repose and the driving torque.

    python examples/rotating_drum.py [--spheres 1500] [--omega 3] [--duration 1.0] [--out drum.usdc]

Glass beads (radius 1.5 mm) in a drum of radius 50 mm and length 20 mm (a 64-sided mesh shell turning
about y at ``omega`` rad/s, end plates at rest). After the bed has settled into steady rolling, the free
surface is flat and tilted by the dynamic angle of repose theta; the bed's centre of mass then lies on
the perpendicular from the axis to that surface, so theta = atan(x_com / -z_com). The motor's torque is
minus the torque the spheres exert on the shell about its axis (``sim.wall_loads()``).
"""

import argparse

import numpy as np

import warp_dem as wd
from warp_dem.record import record
from warp_dem.scenes.equipment import drum_scene


def repose_angle(sim) -> float:
    """The dynamic angle of repose [degrees] from the bed's centre of mass in the x-z plane."""
    x = sim.get("positions")
    m = 4.0 / 3.0 * np.pi * sim.get("radii") ** 3
    com = (m[:, None] * x).sum(0) / m.sum()
    return float(np.degrees(np.arctan2(abs(com[0]), -com[2])))


def run(spheres=1500, omega=3.0, duration=1.0, out=None, settle=0.5):
    sim = wd.Simulation(drum_scene(spheres=spheres, omega=omega), check_every=500)
    sim.step(int(settle / sim.dt) // 500 * 500)  # from the loose fill to steady rolling
    angles, torques = [], []
    steps = max(int((duration - settle) / sim.dt) // 500, 1)
    if out:
        record(sim, out, duration=duration - settle, fps=30.0)
    for _ in range(0 if out else steps):
        sim.step(500)
        angles.append(repose_angle(sim))
        torques.append(-sim.wall_loads()[0]["mean_torque"][1])
    if out:
        angles, torques = [repose_angle(sim)], [-sim.wall_loads()[0]["mean_torque"][1]]
    return sim, float(np.mean(angles)), float(np.mean(torques))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spheres", type=int, default=1500)
    p.add_argument("--omega", type=float, default=3.0, help="drum speed [rad/s]")
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds (the first 0.5 s settle)")
    p.add_argument("--out", default=None, help="also record the rolling part to this USD file")
    a = p.parse_args(argv)
    sim, theta, torque = run(a.spheres, a.omega, a.duration, a.out)
    froude = a.omega**2 * 0.05 / 9.81
    print(f"rotating_drum: {sim.num_active} spheres, omega = {a.omega:g} rad/s (Froude {froude:.3g}), t = {sim.time:.3f} s: "
          f"dynamic angle of repose {theta:.1f} deg, driving torque {1e3 * torque:.3f} mN m")
    return theta, torque


if __name__ == "__main__":
    main()
