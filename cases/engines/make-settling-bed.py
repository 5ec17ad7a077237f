#!/usr/bin/env python3
"""Writes the particle positions of cases/engines/settling-bed.toml (run it to regenerate them):
3 layers of 10 x 10 particles (d = 20 um) on a square lattice of 21.5 um, every other layer
shifted by half a spacing into the hollows of the one below (body-centred stacking), with a
+-0.3 um horizontal jitter from a fixed-seed generator so that the landing spheres roll a
little instead of stacking exactly. Bottom layer 0.5 um above the floor z = 0, layers 14.2 um
apart (touching in the hollows: 13.0 um)."""
import random

A = 21.5e-6          # lattice spacing, m (the box is 10 A wide, periodic in x and y)
N_SIDE, LAYERS = 10, 3
L = 215e-6           # the box width as the scene writes it (10 A, rounded)
Z0, DZ = 10.5e-6, 14.2e-6
JITTER = 0.3e-6
rng = random.Random(7)
rows = []
for k in range(LAYERS):
    shift = 0.5 * A if k % 2 else 0.0
    for i in range(N_SIDE):
        for j in range(N_SIDE):
            x = (i + 0.5) * A + shift + rng.uniform(-JITTER, JITTER)
            y = (j + 0.5) * A + shift + rng.uniform(-JITTER, JITTER)
            # Into the periodic box [0, 10 A), after rounding to the printed digits.
            x, y = (float(f"{v % L:.4e}") % L for v in (x, y))
            rows.append(f"  [{x:.4e}, {y:.4e}, {Z0 + k * DZ:.4e}],")
print("positions_m = [")
print("\n".join(rows))
print("]")
