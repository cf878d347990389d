"""Load time of large maps through hexnav.make_map (GEOS validation, CGAL
clipping, union and triangulation), by shape and vertex count: issue 14's
quadratic loading. perf/RESULTS.md records its figures.

    PYTHONPATH=build/ci/bindings python3 perf/map_load.py [N ...] [--shapes a,b] [--file PATH]

Shapes, each with about N vertices in all:
  ring      one wavy circle (perf/ring_load.py's)
  star      one star of N/2 spikes (long thin slivers between them)
  holed     a square with a wavy round hole (the Boolean-operation path)
  clipped   a wavy circle that crosses the border of D (clipped to D)
  overlap   two overlapping wavy circles (united)
  starhole  a square with a star-shaped hole of N/2 spikes
  badstar   the star with its last spike bent back across five others (invalid:
            the time to find and name the crossing)
  many      N/100 disjoint rings of 100 vertices (one CDT of all of them)
  chain     N/100 rings of 100 vertices, each overlapping the next (one union)
With --file PATH the ring of the largest N is also written as a map file
of at most 64 MiB (the loader's limit: numbers padded with zeros) and timed
through hexnav.load_map.

Prints vertices, seconds and vertices per second, one line per case.
"""

import argparse
import json
import math
import time

import numpy as np

import hexnav


def wavy(n, cx=0.5, cy=0.5, r0=0.3, amp=0.05, waves=7):
    t = np.arange(n) * 2 * math.pi / n
    r = r0 + amp * np.sin(t * waves)  # no collinear runs to simplify away
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1)


def shapes(n):
    t = np.arange(n) * 2 * math.pi / n
    star_r = np.where(np.arange(n) % 2 == 0, 0.4, 0.1)
    star = np.stack([0.5 + star_r * np.cos(t), 0.5 + star_r * np.sin(t)], 1)
    bad = star.copy()
    bad[-1] = star[-11]
    bad[-1] *= 1.0 + 1e-9  # not on the spike it crosses
    square = [[0.05, 0.05], [0.95, 0.05], [0.95, 0.95], [0.05, 0.95]]
    k = max(n // 100, 1)
    side = math.ceil(math.sqrt(k))
    cell = 1.0 / side
    many = [wavy(100, (i % side + 0.5) * cell, (i // side + 0.5) * cell, 0.3 * cell, 0.05 * cell, 3) for i in range(k)]
    chain = [wavy(100, 0.1 + 0.8 * i / max(k - 1, 1), 0.5 + 0.3 * math.sin(i), 0.05, 0.005, 3) for i in range(k)]
    return {
        "ring": [wavy(n)],
        "star": [star],
        "holed": [{"outer": square, "holes": [wavy(n - 4)[::-1]]}],
        "clipped": [wavy(n, 0.2, 0.5, 0.3)],
        "overlap": [wavy(n // 2, 0.4), wavy(n // 2, 0.6)],
        "starhole": [{"outer": square, "holes": [star[:n - 4][::-1]]}],
        "badstar": [bad],
        "many": many,
        "chain": chain,
    }


def write_padded(points, path, limit=64 << 20):
    """The ring as a hexnav-map/1 file just under `limit` bytes."""
    digits = max(17, (limit - 200) // (2 * len(points)) - 4)
    def number(v):
        text = repr(float(v))
        if "e" in text:
            text = f"{v:.17f}"
        if "." not in text:
            text += ".0"
        return text + "0" * max(0, digits - len(text))
    while True:
        body = ",".join(f"[{number(x)},{number(y)}]" for x, y in points)
        text = '{"format": "hexnav-map/1", "obstacles": [{"outer": [' + body + ']}], "meta": {}}'
        if len(text) <= limit:
            break
        digits -= 1
    with open(path, "w") as f:
        f.write(text)
    return len(text)


def timed(what, n, fn):
    t0 = time.perf_counter()
    try:
        m = fn()
    except hexnav.Error as e:
        dt = time.perf_counter() - t0
        print(f"{what:8s} {n:7d} vertices: {dt:6.2f} s ({n / dt:8.0f} vertices/s), rejected: {str(e)[:100]}", flush=True)
        return
    dt = time.perf_counter() - t0
    print(f"{what:8s} {n:7d} vertices: {dt:6.2f} s ({n / dt:8.0f} vertices/s), "
          f"{len(m.obstacle_triangles)} obstacle + {len(m.free_triangles)} free triangles", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("n", nargs="*", type=int, default=[10000, 50000, 200000])
    ap.add_argument("--shapes", default="ring,star,holed,clipped,overlap,starhole,badstar,many,chain")
    ap.add_argument("--file")
    args = ap.parse_args()
    for n in args.n:
        cases = shapes(n)
        for name in args.shapes.split(","):
            obstacles = cases[name]
            count = sum(len(o["outer"]) + sum(len(h) for h in o["holes"]) if isinstance(o, dict) else len(o)
                        for o in obstacles)
            timed(name, count, lambda: hexnav.make_map(obstacles))
    if args.file:
        n = max(args.n)
        size = write_padded(wavy(n), args.file)
        print(f"file {args.file}: {size} bytes", flush=True)
        timed("file", n, lambda: hexnav.load_map(args.file))
