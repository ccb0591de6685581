#!/usr/bin/env python3
"""Writes N synthetic .npz volumes for `octbench import npz` (tests only).

Each volume is uint8 [Z, Y, X] speckle with one bright blob whose centre
follows the pose's t_x, t_y, t_z, so a network has something to learn.
  make_npz.py OUT_DIR --count 40 --size 32 --seed 1
"""
import argparse
import os

import numpy as np


def main():
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("--count", type=int, default=40)
    p.add_argument("--size", type=int, default=32)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    rng = np.random.default_rng(a.seed)
    os.makedirs(a.out, exist_ok=True)
    n = a.size
    z, y, x = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    for i in range(a.count):
        pos = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-10, 10, 3)])
        c = (n / 2) * (1 + 0.6 * pos[[2, 1, 0]])  # z, y, x
        blob = np.exp(-((z - c[0]) ** 2 + (y - c[1]) ** 2 + (x - c[2]) ** 2) / (2 * (n / 10) ** 2))
        v = 40 * rng.random((n, n, n)) + 200 * blob
        np.savez(os.path.join(a.out, f"vol-{i:04d}.npz"), data=np.clip(v, 0, 255).astype(np.uint8),
                 pos=pos.astype("<f8"))


if __name__ == "__main__":
    main()
