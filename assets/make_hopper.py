"""Writes assets/hopper.stl: a square hopper (funnel) made by this project, for the mesh-loading example.

    python assets/make_hopper.py

A 40 mm square opening at the top (z = 60 mm), walls sloping at 60 degrees from the horizontal down to a
12 mm square outlet at z = 60 - 14 tan(60) mm, open at both ends: 4 trapezoids as 8 triangles, normals
inwards. Binary STL (every triangle's corners stored apart, as STL does).
"""

import struct
from pathlib import Path

import numpy as np

TOP, BOTTOM = 0.020, 0.006  # half-widths [m]
Z_TOP = 0.060
Z_BOTTOM = Z_TOP - (TOP - BOTTOM) * np.tan(np.radians(60.0))


def hopper():
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
    top = [np.array([TOP * a, TOP * b, Z_TOP]) for a, b in corners]
    bottom = [np.array([BOTTOM * a, BOTTOM * b, Z_BOTTOM]) for a, b in corners]
    tris = []
    for k in range(4):
        j = (k + 1) % 4
        tris += [(bottom[k], top[j], top[k]), (bottom[k], bottom[j], top[j])]
    return tris


def write_stl(path, tris):
    with open(path, "wb") as f:
        f.write(b"warp_dem hopper".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        for a, b, c in tris:
            n = np.cross(b - a, c - a)
            n /= np.linalg.norm(n)
            f.write(struct.pack("<12fH", *n, *a, *b, *c, 0))


if __name__ == "__main__":
    write_stl(Path(__file__).with_name("hopper.stl"), hopper())
