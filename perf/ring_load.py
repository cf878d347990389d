"""Load time of one ring obstacle of n vertices through hexnav.make_map
(GEOS validation, CGAL clipping and triangulation), issue 14.

    PYTHONPATH=build/ci/bindings python3 perf/ring_load.py 2500 5000 10000

Prints vertices, seconds and vertices per second for each n.
"""

import math
import sys
import time

import numpy as np

import hexnav


def ring(n):
    t = np.arange(n) * 2 * math.pi / n
    r = 0.3 + 0.05 * np.sin(t * 7)  # a wavy circle: no collinear runs to simplify away
    return np.stack([0.5 + r * np.cos(t), 0.5 + r * np.sin(t)], 1)


if __name__ == "__main__":
    for n in [int(a) for a in sys.argv[1:]] or [2500, 5000, 10000]:
        points = ring(n)
        t0 = time.perf_counter()
        hexnav.make_map([points])
        dt = time.perf_counter() - t0
        print(f"{n} vertices: {dt:.2f} s ({n / dt:.0f} vertices/s)", flush=True)
