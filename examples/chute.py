"""A chute flow: a periodic layer of beads running down a rough incline, its velocity profile against Bagnold's.

    python examples/chute.py [--angles 24 25 26] [--spheres 2000] [--duration 1.5] [--plot chute.png]
                             [--write-scene examples/scenes/chute.toml] [--small]

The cell is periodic in x (the flow, 20 d) and y (10 d), d = 2 mm; its base is a layer of frozen beads (a
square lattice of pitch 1.2 d, each raised by a random fraction of d/2, seed 1) on a plane, so the flow
meets a rough floor; gravity is tilted by theta about y (g sin theta along x). ``spheres`` beads (mu = 0.5,
e = 0.5, no rolling friction, as in Silbert et al. 2001's chute flows) start as a random fill and, for
theta between the two angles of steady flow, reach a steady state. After ``settle`` s, the x velocity is
averaged over the last blocks in layers of d/2 in z (the unwrapped positions are not needed for that), and
Bagnold's profile v(z) = A (h^1.5 - (h - z)^1.5), z measured from the base's top, is fitted (A and the
flow's height h by least squares; the fit quality is the RMS residual over the mean speed). The mean speed
is plotted against theta.

The check: at each angle the beads flow down the slope (mean v_x > 0) steadily (the mean speed at the end
within 15 % of that at ``settle``), the profile rises with height, the Bagnold fit's RMS residual is under
15 % of the mean speed, and the flow is faster on a steeper chute. (At 22 degrees the flow stops: that is
below this base's angle of arrest.)

What it gave (2026-12-22, this 2-core machine, 2 min 21 s for the three): mean v_x 0.112, 0.179 and 0.224
m/s at 24, 25 and 26 degrees (0.104, 0.169 and 0.211 at the start of the measurement), Bagnold RMS
residuals 8.5, 3.5 and 2.6 % of the mean speed; at 22 degrees (another sitting) 0.024 falling to 0.008
m/s, a residual of 34 %.

As every example here: ``run(**kwargs)`` returns a result dict, ``run(**SMALL)`` is the size the tests
run, and ``check(result)`` asserts what the example shows; run as a script, it runs (full size, or
``--small``), prints, plots and checks.
"""

import argparse
import math

import numpy as np

import warp_dem as wd
from warp_dem import scenefile

D = 2e-3  # m, bead diameter
LX, LY = 20 * D, 10 * D
BEAD = wd.Material(2500.0, 5e6, 0.3, 0.5, 0.5)
BLOCK = 500
#: the tests' size: 1000 beads at 30 degrees, 0.6 s, on one thread (the same bits every time)
SMALL = dict(angles=(30.0,), spheres=1000, duration=0.6, settle=0.45, threads=1)  # (a thinner layer stops steeper)


def scene(theta: float, spheres: int, seed: int = 1) -> wd.Scene:
    """The periodic chute at ``theta`` degrees: the rough base of frozen beads and ``spheres`` beads above it."""
    g = 9.81
    t = math.radians(theta)
    s = wd.Scene(gravity=(g * math.sin(t), 0.0, -g * math.cos(t)))
    s.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    rng = np.random.default_rng(seed)
    nx, ny = int(LX / (1.2 * D)), int(LY / (1.2 * D))  # a pitch of about 1.2 d that tiles the periods
    xs, ys = (np.arange(nx) + 0.5) * LX / nx, (np.arange(ny) + 0.5) * LY / ny
    base = np.array([[x, y, 0.5 * D] for x in xs for y in ys])
    base[:, 2] += rng.uniform(0.0, 0.5 * D, len(base))
    s.add_spheres(base, 0.5 * D, BEAD, fixed=True)
    s.add_box_fill((0.0, 0.0, 2.2 * D), (LX, LY, 2.2 * D + spheres * D**3 / (0.25 * LX * LY)), BEAD, radii=0.5 * D,
                   count=spheres, seed=seed)
    s.set_periodic(x=(0.0, LX), y=(0.0, LY))
    return s


def bagnold_fit(z: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
    """(A, h, RMS residual / mean v) of v = A (h^1.5 - (h - z)^1.5) over the layers z < h (a grid over h,
    A by least squares for each)."""
    best = None
    for h in np.linspace(z.max() * 0.8, z.max() * 1.5, 141):
        basis = h**1.5 - np.clip(h - z, 0.0, None) ** 1.5
        a = float(basis @ v / (basis @ basis))
        rms = float(np.sqrt(np.mean((a * basis - v) ** 2)))
        if best is None or rms < best[2]:
            best = (a, float(h), rms)
    return best[0], best[1], best[2] / float(np.mean(v))


def run(angles=(24.0, 25.0, 26.0), spheres=2000, duration=1.5, settle=1.0, threads=None) -> dict:
    """For each angle: settle for ``settle`` s, then average v_x in layers of d/2 over the blocks until
    ``duration``. Returns {"angles", "speed" (mean v_x [m/s] at the end), "speed_start" (at ``settle``),
    "profiles" [(z, v)], "fits" [(A, h, rms)], "spheres"}. ``threads``: as ``Simulation`` takes it."""
    speeds, profiles, fits, starts = [], [], [], []
    for theta in angles:
        sim = wd.Simulation(scene(theta, spheres), check_every=BLOCK, threads=threads)
        base_top = float(sim.get("positions")[sim.get("fixed"), 2].max() + 0.5 * D)
        sim.step(int(settle / sim.dt) // BLOCK * BLOCK)
        moving = ~sim.get("fixed")
        starts.append(float(sim.get("velocities")[moving, 0].mean()))
        edges = np.arange(base_top, base_top + 40 * D, 0.5 * D)
        total, count = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1)
        for _ in range(max(int((duration - settle) / sim.dt) // BLOCK, 1)):
            sim.step(BLOCK)
            z, v = sim.get("positions")[moving, 2], sim.get("velocities")[moving, 0]
            k = np.digitize(z, edges) - 1
            ok = (k >= 0) & (k < len(total))
            np.add.at(total, k[ok], v[ok])
            np.add.at(count, k[ok], 1)
        full = count >= 0.5 * count.max()  # the layers inside the flow (the surface's thin ones left out)
        zc = 0.5 * (edges[1:] + edges[:-1])[full] - base_top
        vz = total[full] / count[full]
        speeds.append(float(sim.get("velocities")[moving, 0].mean()))
        profiles.append((zc, vz))
        fits.append(bagnold_fit(zc, vz))
    return {"angles": np.asarray(angles), "speed": np.asarray(speeds), "speed_start": np.asarray(starts),
            "profiles": profiles, "fits": fits, "spheres": spheres}


def check(result: dict) -> None:
    """Steady downhill flow, a profile that rises with height, a Bagnold fit within 15 % RMS of the mean
    speed, faster on a steeper chute."""
    for theta, speed, start, (z, v), fit in zip(result["angles"], result["speed"], result["speed_start"],
                                                result["profiles"], result["fits"]):
        assert speed > 0.0 and abs(speed - start) < 0.15 * speed, (theta, start, speed)
        assert v[-1] > v[0], (theta, v)
        assert fit[2] < 0.15, (theta, fit)
    assert (np.diff(result["speed"]) > 0).all(), (result["angles"], result["speed"])


def plot(result: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(8.4, 3.6))
    for k, (theta, (z, v), (amp, h, rms)) in enumerate(zip(result["angles"], result["profiles"], result["fits"])):
        a.plot(v, z / D, f"C{k}o", ms=3, label=f"{theta:g} deg")
        zz = np.linspace(0.0, z.max(), 100)
        a.plot(amp * (h**1.5 - np.clip(h - zz, 0, None) ** 1.5), zz / D, f"C{k}-", lw=1,
               label=f"Bagnold, rms {100 * rms:.0f} %")
    a.set(xlabel="v_x [m/s]", ylabel="height above the base / d", title="velocity profiles")
    a.legend(fontsize=7)
    b.plot(result["angles"], result["speed"], "C3o-")
    b.set(xlabel="incline theta [deg]", ylabel="mean v_x [m/s]", title=f"{result['spheres']} beads, d = 2 mm")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--angles", type=float, nargs="+", default=[24.0, 25.0, 26.0])
    p.add_argument("--spheres", type=int, default=2000)
    p.add_argument("--duration", type=float, default=1.5, help="simulated seconds of each run (1 s settle)")
    p.add_argument("--plot", default=None, help="write the profiles and the speeds to this PNG")
    p.add_argument("--write-scene", default=None, help="write the chute at the first angle as a scene file")
    p.add_argument("--small", action="store_true", help="the tests' size")
    a = p.parse_args(argv)
    if a.write_scene:
        scenefile.write(scene(a.angles[0], a.spheres), a.write_scene)
    result = run(**(SMALL if a.small else dict(angles=tuple(a.angles), spheres=a.spheres, duration=a.duration)))
    for theta, speed, (amp, h, rms) in zip(result["angles"], result["speed"], result["fits"]):
        print(f"chute: theta = {theta:g} deg: mean v_x {speed:.3f} m/s; Bagnold fit h = {h / D:.1f} d, "
              f"RMS residual {100 * rms:.1f} % of the mean speed")
    print("chute: mean v_x at the start of the measurement, m/s:", ", ".join(f"{v:.3f}" for v in result["speed_start"]))
    if a.plot:
        plot(result, a.plot)
    check(result)
    return result


if __name__ == "__main__":
    main()
