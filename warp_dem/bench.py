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

from .files import atomic_path
from .scenes.pour import POUR_DT, POUR_STEPS, benchmark_scene, pour_lattice
from .simulation import Simulation


def count_contacts(sim: Simulation) -> int:
    """Touching sphere-sphere pairs plus sphere-wall contacts at the current positions (host side)."""
    x, r = sim.get("positions"), sim.get("radii")
    pairs = len(sim.touching_pairs())
    walls = 0
    for p in sim.scene.planes:
        walls += int(np.sum((x - p.point) @ p.normal < r))
    return pairs + walls


def _cap_volume(r: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Volume of a sphere of radius r below a plane at height h above its bottom (0 <= h <= 2r)."""
    h = np.clip(h, 0.0, 2.0 * r)
    return np.pi * h * h * (3.0 * r - h) / 3.0


def bed_statistics(sim: Simulation, z_range=(4e-3, 8e-3), margin: float = 2.4e-3) -> dict:
    """Packing fraction and mean coordination number of the bed in the slab ``z_range`` [m], away from
    the side walls by ``margin`` [m]. Sphere volume is cut exactly by the slab's planes; the
    coordination counts sphere-sphere contacts of the spheres whose centres lie in the region;
    ``coordination_sem`` is its standard error treating those spheres as independent (a lower bound:
    each contact counts for two spheres)."""
    x, r = sim.get("positions"), sim.get("radii")
    lo, hi = x.min(0), x.max(0)
    if sim.scene.planes:  # the box: the extent of the side planes
        pts = np.array([p.point for p in sim.scene.planes])
        lo[:2], hi[:2] = pts[:, :2].min(0), np.maximum(pts[:, :2].max(0), lo[:2])
    x0, x1 = lo[:2] + margin, hi[:2] - margin
    inside = np.all((x[:, :2] >= x0) & (x[:, :2] <= x1), axis=1)
    z0, z1 = z_range
    bottom = x[:, 2] - r
    vol = _cap_volume(r, z1 - bottom) - _cap_volume(r, z0 - bottom)
    area = float(np.prod(np.clip(x1 - x0, 0.0, None)))
    phi = float(np.sum(vol[inside]) / (area * (z1 - z0))) if area > 0 else float("nan")
    i, j = sim.touching_pairs().T
    z_per = np.bincount(i, minlength=len(r)) + np.bincount(j, minlength=len(r))
    region = inside & (x[:, 2] >= z0) & (x[:, 2] <= z1)
    zr = z_per[region]
    return {"packing_fraction": phi, "coordination": float(zr.mean()) if region.any() else float("nan"),
            "coordination_sem": float(zr.std() / np.sqrt(len(zr))) if len(zr) > 1 else float("nan"),
            "region_particles": int(region.sum())}


def bed_interior(sim: Simulation, margin: float = 4e-3) -> tuple[float, float]:
    """The bed's interior heights [m]: from ``margin`` above the floor to ``margin`` below the surface
    (the 99th percentile of the centre heights). Larger than the z 4-8 mm slab, so the sampling error
    of its statistics is smaller (the pour is chaotic: round-off alone moves the slab's coordination
    by about 1 %)."""
    z = sim.get("positions")[:, 2]
    return margin, max(float(np.percentile(z, 99.0)) - margin, 2.0 * margin)


def _peak_rss_bytes() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024  # Linux reports KiB


def profile(sim: Simulation, steps: int) -> dict:
    """Seconds per call of each stage over ``steps`` eager steps (no graph), device-synchronised."""
    return sim.timed_steps(steps)


def run_bench(particles: int, steps: int = POUR_STEPS, precision: str = "float32", device: str | None = None,
              profile_steps: int = 0, scene: str = "pour", **sim_options) -> dict:
    lattice = pour_lattice(particles)
    name, scene = scene, benchmark_scene(scene, *lattice)
    warm = Simulation(benchmark_scene(name, 2, 2, 2), dt=POUR_DT, precision=precision, device=device, **sim_options)
    warm.step(2)  # compiles every kernel of this feature set (cached for the timed run)
    sim = Simulation(scene, dt=POUR_DT, precision=precision, device=device, **sim_options)
    n = sim.num_active
    chunks = [steps // 10 + (1 if k < steps % 10 else 0) for k in range(10)]
    seconds, contacts = 0.0, []
    events = sim.device.is_cuda  # on a GPU, the device's own clock: events around each chunk
    for k in chunks:
        if k == 0:
            continue
        wp.synchronize_device(sim.device)
        if events:
            start, end = (wp.Event(sim.device, enable_timing=True) for _ in range(2))
            wp.record_event(start)
        t0 = time.perf_counter()
        sim.step(k)
        if events:
            wp.record_event(end)
            seconds += wp.get_event_elapsed_time(start, end) / 1e3  # ms; synchronises on end
        else:
            wp.synchronize_device(sim.device)
            seconds += time.perf_counter() - t0
        contacts.append(count_contacts(sim))
    mean_contacts = float(np.mean(contacts)) if contacts else 0.0
    out = {
        "particles": n, "requested_particles": particles, "lattice": list(lattice), "steps": steps,
        "seconds": seconds,
        "particle_steps_per_second": n * steps / seconds if seconds > 0 else float("nan"),
        "contacts_per_second": mean_contacts * steps / seconds if seconds > 0 else float("nan"),
        "mean_contacts_per_particle": 2.0 * mean_contacts / n,
        "rebuilds": sim.rebuilds, "peak_memory_bytes": _peak_rss_bytes(),
        "simulation_bytes_per_particle": sim.memory_bytes() / n,
        "device": str(sim.device), "device_name": sim.device.name, "threads": sim.threads,
        "timer": "cuda events" if events else "perf_counter after synchronize", "precision": precision, "scene": name,
        "specialized": sim_options.get("specialize", True),
    }
    out.update(bed_statistics(sim))
    # Settled: at rest, the spheres' rms speed below 1 % of sqrt(g d), the speed of a fall through one
    # diameter (the full pour ends near 1e-4 m/s, 0.07 %; 1000 steps in, the lattice falls at 0.14 m/s),
    # and resting on each other, at least 2 contacts a sphere at the end (the lattice starts at rest in
    # the air with none; the settled bed has about 5).
    v = sim.get("velocities")
    out["rms_speed"] = float(np.sqrt((v.astype(np.float64) ** 2).sum(1).mean())) if n else 0.0
    out["settle_speed"] = 0.01 * float(np.sqrt(9.81 * 2.0 * sim.get("radii").max())) if n else 0.0
    out["final_contacts_per_particle"] = 2.0 * contacts[-1] / n if contacts else 0.0
    out["settled"] = out["rms_speed"] < out["settle_speed"] and out["final_contacts_per_particle"] >= 2.0
    interior = bed_interior(sim)
    out["interior"] = dict(bed_statistics(sim, z_range=interior), z_range=list(interior))
    if profile_steps:
        out["profile"] = profile(sim, profile_steps)
    return out


def format_bench(r: dict) -> str:
    lines = [
        f"{r['scene']} benchmark{'' if r['specialized'] else ' (general kernels)'}: {r['particles']} particles "
        f"(lattice {'x'.join(map(str, r['lattice']))}"
        + (f", rounded up from the {r['requested_particles']} asked for to fill it"
           if r.get("requested_particles", r["particles"]) != r["particles"] else "")
        + f"), {r['steps']} steps, {r['precision']} on {r['device']}" + (f", {r['threads']} threads" if r.get('threads', 1) > 1 else "")
        + (f" ({r['device_name']})" if r.get("device_name") not in (None, "CPU") else ""),
        f"  wall seconds            {r['seconds']:.3f}",
        f"  particle-steps/s        {r['particle_steps_per_second']:.4g}",
        f"  contacts/s              {r['contacts_per_second']:.4g}",
        f"  mean contacts/particle  {r['mean_contacts_per_particle']:.3f} (sphere-sphere counted twice, walls once)",
        f"  neighbour rebuilds      {r['rebuilds']}",
        f"  peak memory (RSS)       {r['peak_memory_bytes'] / 2**20:.1f} MiB; simulation arrays "
        f"{r['simulation_bytes_per_particle']:.0f} B/particle",
        f"  bed at z 4-8 mm         packing fraction {r['packing_fraction']:.4f}, coordination "
        f"{r['coordination']:.3f} ({r['region_particles']} spheres)",
    ]
    if not r.get("settled", True):
        lines.append(f"  NOT SETTLED             rms speed {r['rms_speed']:.3g} m/s (settled: < {r['settle_speed']:.3g} m/s, "
                     f"1 % of sqrt(g d)), {r['final_contacts_per_particle']:.2f} contacts a sphere (settled: >= 2): "
                     "the bed statistics are not those of a settled bed; the full pour (--steps 15000) settles")
    if "interior" in r:
        b = r["interior"]
        lines.append(f"  bed interior z {1e3 * b['z_range'][0]:.0f}-{1e3 * b['z_range'][1]:.0f} mm  packing fraction "
                     f"{b['packing_fraction']:.4f}, coordination {b['coordination']:.3f} +- {b['coordination_sem']:.3f} ({b['region_particles']} spheres)")
    for name, p in r.get("profile", {}).items():
        lines.append(f"  profile {name:<10} {p['calls']:6d} calls  {1e3 * p['seconds_per_call']:.4f} ms/call")
    return "\n".join(lines)


def scaling_report(json_paths, png_path=None) -> str:
    """A markdown table of ``warp-dem bench --json`` results, and optionally a PNG of the cost per
    particle-step against N (matplotlib, the ``plot`` extra)."""
    import json

    rows = sorted((json.loads(open(p).read()) for p in json_paths), key=lambda r: (r["precision"], r["particles"]))
    lines = ["| particles | precision | steps | wall s | particle-steps/s | ns per particle-step | contacts/s | "
             "contacts/particle | rebuilds | arrays B/particle | peak RSS MiB | packing fraction | coordination |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['particles']} | {r['precision']} | {r['steps']} | {r['seconds']:.1f} | "
                     f"{r['particle_steps_per_second']:.3g} | {1e9 / r['particle_steps_per_second']:.0f} | "
                     f"{r['contacts_per_second']:.3g} | {r['mean_contacts_per_particle']:.2f} | {r['rebuilds']} | "
                     f"{r['simulation_bytes_per_particle']:.0f} | {r['peak_memory_bytes'] / 2**20:.0f} | "
                     f"{r['packing_fraction']:.4f} | {r['coordination']:.3f} |")
    if png_path:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4), dpi=90)
        for prec in sorted({r["precision"] for r in rows}):
            sel = [r for r in rows if r["precision"] == prec]
            ax.loglog([r["particles"] for r in sel], [1e9 / r["particle_steps_per_second"] for r in sel], "o-",
                      label=prec)
        ax.set_xlabel("particles N")
        ax.set_ylabel("wall ns per particle-step")
        ax.set_title("pour benchmark, one CPU core")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        with atomic_path(png_path) as tmp:
            fig.savefig(tmp)
    return "\n".join(lines)


if __name__ == "__main__":  # python -m warp_dem.bench table.png run1.json run2.json ...
    print(scaling_report(sys.argv[2:], sys.argv[1]))
