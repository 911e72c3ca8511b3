"""A piston compressing a column of spheres: force against displacement, as a PNG (or CSV).

    python examples/piston.py [--spheres 400] [--speed 0.02] [--out piston.png]

Spheres settle in a square box of planes (side 12 mm); a piston (a plane facing down) starts 5 mm above
the bed and moves down at ``speed`` until it has travelled 7 mm, then stops. The force on the piston
(``sim.wall_loads()``) against its travel is written as a PNG when matplotlib is installed (the ``plot``
extra), else as CSV. At rest at the end, the floor carries the column's weight plus the piston's force.
"""

import argparse

import numpy as np

import warp_dem as wd

BEADS = wd.Material(density=2500.0, youngs_modulus=5e6, poisson_ratio=0.3, restitution=0.5, friction=0.4)
HALF = 0.006


def run(spheres=400, speed=0.02, travel=0.007, gap=0.005, settle=0.2, rest=0.1):
    s = wd.Scene()
    floor = s.add_plane((0, 0, 0), (0, 0, 1), material=BEADS)
    for point, normal in [((-HALF, 0, 0), (1, 0, 0)), ((HALF, 0, 0), (-1, 0, 0)), ((0, -HALF, 0), (0, 1, 0)),
                          ((0, HALF, 0), (0, -1, 0))]:
        s.add_plane(point, normal, material=BEADS)
    height = spheres * 4.19e-9 / (0.2 * (2 * HALF) ** 2)
    s.add_box_fill((-HALF, -HALF, 0.0), (HALF, HALF, height), BEADS, radii=1e-3, count=spheres, seed=5)
    piston = s.add_plane((0, 0, 2 * height), (0, 0, -1), material=BEADS, motion=wd.Motion())  # parked high
    sim = wd.Simulation(s, check_every=100)
    sim.step(int(settle / sim.dt) // 100 * 100)
    top = float((sim.get("positions")[:, 2] + sim.get("radii")).max())
    start = top + gap
    # move the piston down to start, then press at speed for `travel`
    sim.set_wall(piston, motion=wd.Motion(linear_velocity=(0.0, 0.0, -1.0), start=sim.time,
                                          stop=sim.time + (2 * height - start)))
    sim.step(int((2 * height - start) / sim.dt) // 100 * 100 + 100)
    t0 = sim.time
    sim.set_wall(piston, motion=wd.Motion(linear_velocity=(0.0, 0.0, -speed), start=t0, stop=t0 + travel / speed))
    displacement, force = [], []
    for _ in range(int((travel / speed + rest) / sim.dt) // 100):
        sim.step(100)
        displacement.append(min(sim.time - t0, travel / speed) * speed)
        force.append(sim.wall_loads()[piston]["mean_force"][2])
    loads = sim.wall_loads()
    weight = float(np.sum(sim.model.mass_np[:sim.num_active])) * 9.81
    balance = (-loads[floor]["mean_force"][2], weight + loads[piston]["mean_force"][2],
               sum(-load["mean_force"][2] for load in loads[1:5]))
    return np.array(displacement), np.array(force), weight, balance


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--spheres", type=int, default=400)
    p.add_argument("--speed", type=float, default=0.02, help="piston speed [m/s]")
    p.add_argument("--out", default="piston.png", help="PNG (or .csv) to write")
    a = p.parse_args(argv)
    d, f, weight, (floor, expected, sides) = run(a.spheres, a.speed)
    out = a.out
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(1e3 * d, f)
        ax.set_xlabel("piston travel [mm]")
        ax.set_ylabel("force on the piston [N]")
        fig.tight_layout()
        fig.savefig(out, dpi=120)
    except ImportError:
        out = out.rsplit(".", 1)[0] + ".csv"
        np.savetxt(out, np.c_[d, f], delimiter=",", header="travel_m,force_N", comments="")
    print(f"piston: peak force {f.max():.4g} N at {1e3 * d[np.argmax(f)]:.2f} mm; at rest the floor carries "
          f"{floor:.4g} N = weight {weight:.4g} N + piston {expected - weight:.4g} N - side walls {sides:.4g} N "
          f"-> {out}")
    return d, f


if __name__ == "__main__":
    main()
