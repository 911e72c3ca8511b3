"""What cohesion and frozen spheres cost: the pour as it is against the same pour with the feature on, in
one sitting.

    python benchmarks/feature_cost.py [--particles 10000] [--steps 3000] [--rounds 3]
                                      [--feature cohesion|jkr|bridge|frozen|periodic] [--threads 1]
                                      [--out cost.json]

``cohesion``: the pour's material (and so its walls, rigid) with ``cohesion=wd.SJKR(k)``, k = 1e3 J/m^3,
weak enough that the pour runs as the dry one does while every contact pays for the pull's area and the
net normal force. ``jkr``: ``wd.JKR(w)``, w = 1e-4 J/m^2 (every contact solves for JKR's contact radius,
twice with friction, and the list carries a bond flag per pair). ``bridge``: ``wd.LiquidBridge``, 1e-4 of a
sphere's volume, gamma = 1e-4 N/m, mu = 1e-6 Pa s (the capillary and lubrication forces, the bond flags,
pairs held apart). ``periodic``: the pour's four side walls taken away and x and y made periodic over the
lattice (nearest images in the list and the pair pass, the walks across the boundaries, the wraps), so
it measures a periodic cell against the walled box. ``frozen``: the pour's first
sphere (a corner of the lattice's bottom layer) frozen, so the integrator and the pair pass carry the
frozen checks for every sphere. Both copies are built and stepped 30 steps (lists built, graphs captured),
then each round times ``--steps`` steps of one, then of the other (ABBA order). Prints each run's
particle-steps/s, each configuration's mean and the ratio of the means (feature / as it is; 1 is free).
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import warp_dem as wd
from warp_dem.scenes.pour import POUR_DT, POUR_RADIUS, POUR_SPACING, benchmark_scene, pour_lattice


#: each cohesion model, weak (the module docstring)
MODELS = {"cohesion": lambda: wd.SJKR(1e3), "jkr": lambda: wd.JKR(1e-4),
          "bridge": lambda: wd.LiquidBridge(1e-4 * 4.0 / 3.0 * np.pi * POUR_RADIUS**3, 1e-4, viscosity=1e-6)}


def scene(lattice, feature: str | None):
    s = benchmark_scene("pour", *lattice)
    if feature in MODELS:
        sticky = {id(m): dataclasses.replace(m, cohesion=MODELS[feature]()) for m in s.materials}
        s.materials = [sticky[id(m)] for m in s.materials]
        s.planes = [dataclasses.replace(p, material=sticky[id(p.material)]) if p.material is not None else p
                    for p in s.planes]
    elif feature == "periodic":
        lx, ly = lattice[0] * POUR_SPACING, lattice[1] * POUR_SPACING
        s.planes = s.planes[:1]  # the floor (the side walls go)
        s.wall_refs = [("plane", 0)]
        s.set_periodic(x=(0.0, lx), y=(0.0, ly))
    elif feature == "frozen":
        fixed = np.zeros(s.num_spheres, dtype=bool)
        fixed[0] = True
        s.fixed = fixed
        s.velocities[0] = 0.0
    return s


def build(lattice, threads: int, feature: str | None):
    sim = wd.Simulation(scene(lattice, feature), dt=POUR_DT, threads=threads)
    sim.step(30)
    return sim


def timed(sim, steps: int) -> dict:
    t0 = time.perf_counter()
    sim.step(steps)
    seconds = time.perf_counter() - t0
    return {"steps": steps, "seconds": seconds, "particles": sim.num_active,
            "particle_steps_per_second": sim.num_active * steps / seconds}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=3000, help="steps a timed run")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--feature", choices=["cohesion", "jkr", "bridge", "frozen", "periodic"], default="cohesion")
    p.add_argument("--threads", type=int, default=1, help="threads of both runs [1]: a named count is kept")
    p.add_argument("--out", type=Path, default=None, help="write every run as JSON")
    a = p.parse_args()
    lattice = pour_lattice(a.particles)
    names = {None: "as it is", a.feature: f"with {a.feature}"}
    sims = {name: build(lattice, a.threads, kind) for kind, name in names.items()}
    compiled = sims[names[a.feature]].model.features
    kinds = {"cohesion": "sjkr", "jkr": "jkr", "bridge": "bridge"}
    assert ((compiled.cohesion == kinds[a.feature]) if a.feature in kinds
            else getattr(compiled, a.feature)), compiled
    runs = {name: [] for name in sims}
    for r in range(a.rounds):
        order = list(sims) if r % 2 == 0 else list(sims)[::-1]  # ABBA: neither always goes first
        for name in order:
            out = timed(sims[name], a.steps)
            runs[name].append(out)
            print(f"round {r + 1}  {name:<15} {out['particle_steps_per_second']:.4g} particle-steps/s", flush=True)
    print()
    means = {}
    for name, outs in runs.items():
        rates = [o["particle_steps_per_second"] for o in outs]
        means[name] = sum(rates) / len(rates)
        print(f"{name:<15} {', '.join(f'{x:.4g}' for x in rates)}  mean {means[name]:.4g}")
    feature = names[a.feature]
    print(f"{feature} / as it is: {means[feature] / means['as it is']:.3f} ({sims[feature].num_active} particles, "
          f"{a.threads} thread{'s' if a.threads > 1 else ''})")
    if a.out is not None:
        a.out.write_text(json.dumps({"feature": a.feature, "threads": a.threads, "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
