"""The hash grid with spare slots: Warp's grouped build against parking the spare slots (issue 10, §2).

    python docs/performance/grid_groups.py

20,000 slots, 10,000 of them active (the pour lattice's first 10,000 centres), the rest either parked in
the grid's last cell (what warp_dem does: one ungrouped build, the stable sort puts them last) or left in
place and given group 1 (``HashGrid.build(points, cell, groups=...)``: composite (cell, group) keys). Also
the 10,000 active points alone, the floor. Prints ms per build, best of 5 rounds of 200 builds.
"""

import time

import numpy as np
import warp as wp

from warp_dem.scenes.pour import pour_lattice, pour_scene

wp.init()
x = pour_scene(*pour_lattice(20_000)).positions[:20_000]
cell = 2.4e-3 + 0.4e-3
dims = tuple(int(d) for d in np.clip(np.ceil((x.max(0) - x.min(0) + cell) / cell), 1, 128))
parked = x.copy()
parked[10_000:] = (np.asarray(dims) - 0.5) * cell
groups = np.zeros(20_000, dtype=np.int32)
groups[10_000:] = 1
cases = {"active alone (10,000 points)": (x[:10_000], None), "parked (20,000 points, warp_dem)": (parked, None),
         "grouped (20,000 points, groups=)": (x, groups)}
for name, (pts, grp) in cases.items():
    grid = wp.HashGrid(*dims, device="cpu")
    p = wp.array(pts.astype(np.float32), dtype=wp.vec3, device="cpu")
    g = None if grp is None else wp.array(grp, dtype=wp.int32, device="cpu")
    grid.build(p, cell, groups=g) if g is not None else grid.build(p, cell)
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(200):
            grid.build(p, cell, groups=g) if g is not None else grid.build(p, cell)
        best = min(best, (time.perf_counter() - t0) / 200)
    print(f"{name:36s} {1e3 * best:.3f} ms per build")
