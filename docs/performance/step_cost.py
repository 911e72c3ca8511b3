"""Per-step cost of the pour at 10,000 spheres: the step's own launches (integrate, pair forces, wall pass),
best of 20 blocks of 20 steps after 3,000 steps, no rebuild, no check. PYTHONPATH=<tree> python
docs/performance/step_cost.py LABEL [incremental|total] (see docs/performance.md)."""
import sys, time
from warp_dem.bench import benchmark_scene, pour_lattice, POUR_DT
from warp_dem.simulation import Simulation
import warp as wp
wp.config.quiet = True
tang = sys.argv[2] if len(sys.argv) > 2 else None
kw = {"tangential": tang} if tang else {}
sim = Simulation(benchmark_scene("pour", *pour_lattice(10000)), dt=POUR_DT, **kw)
sim.step(3000)
dim = sim.model.capacity if hasattr(sim.model, "capacity") else sim.model.num_particles
if hasattr(sim, "_integrate_mid"):  # this tree's step: packed launches
    def step():
        sim._integrate_mid.launch(); sim._launch_forces()
else:  # the base's step: wp.launch with the argument lists
    def step():
        wp.launch(sim._integrate, dim=dim, inputs=sim._mid_args, device=sim.device); sim._launch_forces()
# the integrate pass moves the spheres: work on a copy of the state each repetition is not needed for timing
best = 1e9
for r in range(20):
    t0 = time.perf_counter()
    for _ in range(20): step()
    best = min(best, (time.perf_counter() - t0) / 20)
print(sys.argv[1], tang or "", "per-step integrate + forces: %.1f us" % (best * 1e6))
