#!/usr/bin/env python3
"""Writes the initial particles of the grain box (cases/scale/grain-box*.toml) as the CSV file
its `particles.file` names, deterministically (a fixed-seed generator: the same bytes on every
machine with Python 3):

    python3 cases/scale/make-grain-box.py 100000 --out cases/scale/grain-box-1e5.csv
    python3 cases/scale/make-grain-box.py 10000 --out cases/scale/grain-box-1e4.csv
    python3 cases/scale/make-grain-box.py 1000 --out cases/scale/grain-box-1e3.csv

The box: 800 x 800 um across (x, y), periodic on all sides, with four solid soil grains
(cylinders along z, radius 120 um, axes on a square lattice of 400 um), and N * 92 nm long in
z, so that every size holds the same suspension: N particles of d = 20 um (the paper's Table
3) at 9.9 % of the pore volume (the pore area across is 4.590e-7 m^2). The particles are
placed one after another at uniform random places, each kept only if it is at least 1.05 d
from every particle placed before (nearest periodic image) and its surface at least 0.05 d from
every grain. The scene's [domain] must give max_m = [800e-6, 800e-6, N * 92e-9] (printed on
stderr). Standard library only.
"""
import argparse
import math
import os
import random
import sys

D = 20e-6                       # particle diameter, m (the paper's Table 3)
SIDE = 800e-6                   # box width in x and y, m
LENGTH_PER_PARTICLE = 92e-9     # box length in z per particle, m
GRAIN_RADIUS = 120e-6           # the cylinders' radius, m
GRAINS = [(200e-6, 200e-6), (600e-6, 200e-6), (200e-6, 600e-6), (600e-6, 600e-6)]
MIN_PAIR = 1.05 * D             # least centre distance of two particles
MIN_AXIS = GRAIN_RADIUS + 0.5 * D + 0.05 * D   # least distance of a centre from a grain's axis
SEED = 17
MAX_TRIES = 200                 # per particle, before giving up


def periodic_delta(a, b, period):
    d = a - b
    return d - period * round(d / period)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("particles", type=int, help="number of particles (e.g. 1000, 10000, 100000)")
    ap.add_argument("--out", help="file to write (default: stdout); written whole, then renamed")
    args = ap.parse_args()
    n = args.particles
    if n < 1:
        sys.exit("make-grain-box.py: want at least 1 particle")
    length = n * LENGTH_PER_PARTICLE
    period = (SIDE, SIDE, length)
    # Cells of at least MIN_PAIR on a side: a new particle is checked against its own cell and
    # the 26 around it.
    cells = tuple(max(1, int(p // MIN_PAIR)) for p in period)
    size = tuple(p / c for p, c in zip(period, cells))
    grid = {}
    rng = random.Random(SEED)
    placed = []
    for i in range(n):
        for _ in range(MAX_TRIES):
            x = (rng.uniform(0.0, SIDE), rng.uniform(0.0, SIDE), rng.uniform(0.0, length))
            if any(math.hypot(periodic_delta(x[0], gx, SIDE), periodic_delta(x[1], gy, SIDE))
                   < MIN_AXIS for gx, gy in GRAINS):
                continue
            c = tuple(min(int(x[k] // size[k]), cells[k] - 1) for k in range(3))
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for dz in (-1, 0, 1):
                        key = ((c[0] + dx) % cells[0], (c[1] + dy) % cells[1], (c[2] + dz) % cells[2])
                        for j in grid.get(key, ()):
                            y = placed[j]
                            r2 = sum(periodic_delta(x[k], y[k], period[k]) ** 2 for k in range(3))
                            if r2 < MIN_PAIR * MIN_PAIR:
                                clash = True
                                break
                        if clash:
                            break
                    if clash:
                        break
                if clash:
                    break
            if not clash:
                grid.setdefault(c, []).append(len(placed))
                placed.append(x)
                break
        else:
            sys.exit(f"make-grain-box.py: no free place for particle {i} after {MAX_TRIES} tries")
    lines = [f"# make-grain-box.py {n}: {n} particles of d = {D:g} m, box "
             f"[0, {SIDE:g}] x [0, {SIDE:g}] x [0, {length:.6g}] m", "x,y,z"]
    lines += [f"{x[0]:.6e},{x[1]:.6e},{x[2]:.6e}" for x in placed]
    text = "\n".join(lines) + "\n"
    if args.out:
        tmp = f"{args.out}.tmp{os.getpid()}"
        with open(tmp, "w", encoding="ascii") as f:
            f.write(text)
        os.replace(tmp, args.out)
    else:
        sys.stdout.write(text)
    print(f"make-grain-box.py: {n} particles; the scene's [domain] max_m = "
          f"[{SIDE:g}, {SIDE:g}, {length:.6g}]", file=sys.stderr)


if __name__ == "__main__":
    main()
