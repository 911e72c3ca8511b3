"""Memory-locality probe: cost of one neighbour-list rebuild and one force pass per particle, on a
dense simple cubic lattice (spacing 1.99 mm, so every sphere touches its 6 neighbours) of 10,000 and
1,000,000 spheres, with the scene given in lattice order (z fastest) and in random order.

    python docs/performance/locality_probe.py

Eager launches, device-synchronised, mean of 10 calls; one CPU core. Prints ns per particle.
"""

import time

import numpy as np
import warp as wp

from warp_dem.scene import Scene
from warp_dem.scenes.pour import POUR_DT, POUR_MATERIAL
from warp_dem.simulation import Simulation

wp.config.quiet = True


def probe(nx, ny, nz, shuffle, calls=10, spacing=1.99e-3):
    idx = np.indices((nx, ny, nz)).reshape(3, -1).T
    rng = np.random.default_rng(1)
    pos = (idx + 0.5) * spacing + rng.uniform(-2e-5, 2e-5, idx.shape)
    if shuffle:
        rng.shuffle(pos)
    scene = Scene(gravity=(0.0, 0.0, -9.81))
    scene.add_spheres(pos, 1.0e-3, POUR_MATERIAL)
    scene.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), POUR_MATERIAL)
    sim = Simulation(scene, dt=POUR_DT, use_graph=False)
    n = sim.model.num_particles
    rebuild = forces = 0.0
    for _ in range(calls):
        wp.synchronize()
        t0 = time.perf_counter()
        sim._rebuild()
        wp.synchronize()
        t1 = time.perf_counter()
        sim._launch_forces()
        wp.synchronize()
        rebuild += t1 - t0
        forces += time.perf_counter() - t1
    return 1e9 * rebuild / (calls * n), 1e9 * forces / (calls * n)


if __name__ == "__main__":
    for lattice in [(20, 20, 25), (100, 100, 100)]:
        for shuffle in (False, True):
            r, f = probe(*lattice, shuffle)
            print(f"{np.prod(lattice):>8} spheres, scene in {'random' if shuffle else 'lattice'} order: "
                  f"rebuild {r:6.1f} ns/particle, force pass {f:6.1f} ns/particle")
