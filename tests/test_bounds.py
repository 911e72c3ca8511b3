"""Every feature combination indexes its arrays in bounds: the kernels run in Warp's debug mode, which
asserts on out-of-range indices (arrays of unused physics have length 1, so a stray access would show)."""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import warp as wp
    wp.config.mode = "debug"
    import numpy as np
    import warp_dem as wd
    rng = np.random.default_rng(0)
    A = wd.Material(2500., 1e7, 0.3, 0.5, 0.5, rolling_friction=0.05)
    B = wd.Material(2000., 2e7, 0.25, 0.7, 0.0)
    C = wd.Material(2000., 2e7, 0.25, 0.7, 0.3)
    cases = [((A,), True, "cdt", "verlet", "float32"), ((B,), True, "epsd2", "verlet", "float64"),
             ((A, C), True, "epsd2", "verlet_predicted", "float32"), ((A,), False, "epsd2", "euler", "float32"),
             ((B,), "mesh", "epsd2", "verlet", "float32"), ((C,), "mesh", "cdt", "verlet", "float64"),
             ((A, C), "moving mesh", "epsd2", "verlet_predicted", "float32")]
    floor = (np.array([[-0.01, -0.01, 0.0], [0.03, -0.01, 0.0], [0.03, 0.03, 0.0], [-0.01, 0.03, 0.0]]),
             np.array([[0, 1, 2], [0, 2, 3]]))
    for mats, walls, rolling, integrator, precision in cases:
        scene = wd.Scene()
        for k, m in enumerate(mats):
            g = np.indices((3, 3, 3)).reshape(3, -1).T * 3.2e-3 + 3e-3 + rng.uniform(-2e-4, 2e-4, (27, 3))
            g[:, 2] += 0.01 * k
            scene.add_spheres(g, rng.uniform(1e-3, 1.5e-3, 27), m, velocities=rng.normal(0, 0.3, (27, 3)))
        if walls in ("mesh", "moving mesh"):
            motion = wd.Motion(linear_velocity=(0.05, 0.0, 0.0)) if walls == "moving mesh" else None
            scene.add_mesh(*floor, motion=motion)
            scene.add_plane((0, 0, 0), (1, 0, 0), surface_velocity=(0.0, 0.1, 0.0) if motion else None)
            scene.add_inlet((0.0, 0.0, 0.03), (0.01, 0.01, 0.04), 1e-3, mats[0], rate=2e4, count=30)
            scene.add_outlet((0.005, 0.005, 0.01), (0.01, 0.01, 0.015))
        elif walls:
            scene.add_plane()
            scene.add_plane((0, 0, 0), (1, 0, 0))
            scene.add_plane((0.014, 0, 0), (-1, 0, 0))
        sim = wd.Simulation(scene, precision=precision, rolling=rolling, integrator=integrator, skin=2e-4,
                            check_every=100)
        sim.step(400)
        if walls in ("mesh", "moving mesh"):
            assert sim.stats()["inserted"] > 0 and sim.wall_loads()[0]["steps"] == 100
        assert sim.rebuilds > 1, sim.rebuilds
        print("ok", sim.model.features)
""")


def test_all_feature_combinations_stay_in_bounds():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0 and "Assertion failed" not in r.stderr, r.stdout + r.stderr
    assert r.stdout.count("ok Features") == 7, r.stdout
