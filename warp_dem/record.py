"""Run a simulation and record it as a USD animation, frame by frame."""

import sys
import time

import numpy as np

from .simulation import Simulation
from .usd import UsdWriter


def _frame(sim: Simulation):
    st = sim.state
    return tuple(st.numpy(name) for name in ("positions", "orientations", "velocities", "angular_velocities"))


def record(sim: Simulation, path, duration: float, fps: float = 60.0, progress: bool = False) -> dict:
    """Advance ``sim`` by ``duration`` seconds, writing a frame every 1/fps s (and at the start) to
    ``path``; returns a summary with particles, steps, simulated and wall seconds, particle-steps/s."""
    scene = sim.scene
    lo, hi = scene.bounds()
    planes = [(p.point, p.normal) for p in scene.planes]
    frames = max(1, int(round(duration * fps)))
    steps_per_frame = max(1, int(round(1.0 / (fps * sim.dt))))
    wall = 0.0
    steps0 = sim.steps
    with UsdWriter(path, scene.radii, planes=planes, fps=fps, bounds=(lo, hi)) as writer:
        writer.write_frame(*_frame(sim))
        for k in range(frames):
            t0 = time.perf_counter()
            sim.step(steps_per_frame)
            wall += time.perf_counter() - t0
            writer.write_frame(*_frame(sim))
            if progress:
                done = (k + 1) / frames
                bar = "#" * int(30 * done)
                sys.stderr.write(f"\r[{bar:<30}] {100 * done:5.1f}%  t={sim.time:.3f} s")
                sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    steps = sim.steps - steps0
    n = sim.model.num_particles
    return {"particles": n, "steps": steps, "simulated_seconds": steps * sim.dt, "wall_seconds": wall,
            "particle_steps_per_second": n * steps / wall if wall > 0 else float("nan"),
            "frames": frames + 1, "path": str(path), "dt": sim.dt}


def summary_line(s: dict) -> str:
    return (f"{s['particles']} particles, {s['steps']} steps, {s['simulated_seconds']:.3f} s simulated, "
            f"{s['wall_seconds']:.2f} s wall, {s['particle_steps_per_second']:.3g} particle-steps/s, "
            f"{s['frames']} frames -> {s['path']}")
