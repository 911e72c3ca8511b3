"""``warp-dem bench``: the pour benchmark, timed.

A throw-away simulation first compiles the kernels (the warm-up); the timed run is a fresh one,
built after it, so the warm-up does not advance it. The timed window is split into ten chunks; the
number of touching contacts is counted between chunks, outside the timed region.
"""

import resource
import sys
import time

import numpy as np
import warp as wp

from .scenes.pour import POUR_DT, POUR_STEPS, pour_lattice, pour_scene
from .simulation import Simulation


def count_contacts(sim: Simulation) -> int:
    """Touching sphere-sphere pairs plus sphere-wall contacts at the current positions (host side)."""
    c, m = sim.contacts, sim.model
    x = sim.state.positions.numpy().astype(np.float64)
    r = m.radius_np
    k = c.capacity
    count = np.minimum(c.neighbor_count.numpy(), k)
    slot = np.arange(k)[None, :] < count[:, None]
    i = np.repeat(np.arange(m.num_particles), k).reshape(-1, k)[slot]
    j = c.neighbor_partner.numpy().reshape(-1, k)[slot]
    pairs = int(np.sum(np.linalg.norm(x[i] - x[j], axis=1) < r[i] + r[j]))
    walls = 0
    for p in sim.scene.planes:
        walls += int(np.sum((x - p.point) @ p.normal < r))
    return pairs + walls


def _peak_rss_bytes() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024  # Linux reports KiB


def profile(sim: Simulation, steps: int) -> dict:
    """Seconds per call of each phase over ``steps`` eager steps (no graph), device-synchronised."""
    times = {"integrate": 0.0, "rebuild": 0.0, "forces": 0.0}
    calls = {"integrate": 0, "rebuild": 0, "forces": 0}
    n, dev = sim.model.num_particles, sim.device

    def timed(name, fn):
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        fn()
        wp.synchronize_device(dev)
        times[name] += time.perf_counter() - t0
        calls[name] += 1

    from . import diagnostics as dg
    for _ in range(steps):
        timed("integrate", lambda: wp.launch(sim._integrate, dim=n, inputs=sim._mid_args, device=dev))
        if sim.status.numpy()[dg.REBUILD]:
            timed("rebuild", sim._rebuild)
        timed("forces", sim._launch_forces)
    return {k: {"calls": calls[k], "seconds_per_call": times[k] / max(calls[k], 1), "seconds": times[k]}
            for k in times}


def run_bench(particles: int, steps: int = POUR_STEPS, precision: str = "float32", device: str = "cpu",
              profile_steps: int = 0, **sim_options) -> dict:
    lattice = pour_lattice(particles)
    scene = pour_scene(*lattice)
    warm = Simulation(pour_scene(2, 2, 2), dt=POUR_DT, precision=precision, device=device, **sim_options)
    warm.step(2)  # compiles every kernel of this feature set (cached for the timed run)
    sim = Simulation(scene, dt=POUR_DT, precision=precision, device=device, **sim_options)
    n = sim.model.num_particles
    chunks = [steps // 10 + (1 if k < steps % 10 else 0) for k in range(10)]
    seconds, contacts = 0.0, []
    for k in chunks:
        if k == 0:
            continue
        wp.synchronize_device(sim.device)
        t0 = time.perf_counter()
        sim.step(k)
        wp.synchronize_device(sim.device)
        seconds += time.perf_counter() - t0
        contacts.append(count_contacts(sim))
    mean_contacts = float(np.mean(contacts)) if contacts else 0.0
    out = {
        "particles": n, "lattice": list(lattice), "steps": steps, "seconds": seconds,
        "particle_steps_per_second": n * steps / seconds if seconds > 0 else float("nan"),
        "contacts_per_second": mean_contacts * steps / seconds if seconds > 0 else float("nan"),
        "mean_contacts_per_particle": 2.0 * mean_contacts / n,
        "rebuilds": sim.rebuilds, "peak_memory_bytes": _peak_rss_bytes(),
        "simulation_bytes_per_particle": sim.memory_bytes() / n,
        "device": str(sim.device), "precision": precision,
    }
    if profile_steps:
        out["profile"] = profile(sim, profile_steps)
    return out


def format_bench(r: dict) -> str:
    lines = [
        f"pour benchmark: {r['particles']} particles (lattice {'x'.join(map(str, r['lattice']))}), {r['steps']} steps, "
        f"{r['precision']} on {r['device']}",
        f"  wall seconds            {r['seconds']:.3f}",
        f"  particle-steps/s        {r['particle_steps_per_second']:.4g}",
        f"  contacts/s              {r['contacts_per_second']:.4g}",
        f"  mean contacts/particle  {r['mean_contacts_per_particle']:.3f} (sphere-sphere counted twice, walls once)",
        f"  neighbour rebuilds      {r['rebuilds']}",
        f"  peak memory (RSS)       {r['peak_memory_bytes'] / 2**20:.1f} MiB; simulation arrays "
        f"{r['simulation_bytes_per_particle']:.0f} B/particle",
    ]
    for name, p in r.get("profile", {}).items():
        lines.append(f"  profile {name:<10} {p['calls']:6d} calls  {1e3 * p['seconds_per_call']:.4f} ms/call")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_bench(run_bench(int(sys.argv[1]), int(sys.argv[2]))))
