#!/usr/bin/env python3
"""How tight the boxes of a sorted index build are under candidate orders of its rows.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/build_order.py [--source motions] [--variations 4]

A sorted build (CREATE INDEX with the class's sort support) packs the rows into pages in the
order of src/method/index/order.rs and builds each level from the boxes of the one below, so an
order is as good as the boxes of consecutive rows are tight. For each candidate order this sums,
over every group of 8, 64 and 512 consecutive rows, the widths of the group's box (max - min per
trajectory cell, in quanta) and prints the mean per group: lower is tighter. The rows are the
source's trajectories (the development library's real clips) and `--variations` noisy copies of
each (a cell moved by -1, 0 or 1 quanta), as a library of takes or variations holds near
neighbours. The orders: random, the first principal component, Morton codes of the top principal
components (the reference a data-independent order is measured against), and the shipped order
(its eight numbers restated here from order.rs to compare).
"""

import argparse

import numpy as np
import psycopg

SAMPLES, WIDTH = 16, 51
# order.rs, restated: the coordinates (joint slot x 3 + axis) whose mean height places a row, the
# root's front coordinate, and the wrists' heights.
POSTURE = [15 * 3 + 1, 14 * 3 + 1, 13 * 3 + 1, 12 * 3 + 1, 6 * 3 + 1, 7 * 3 + 1]
ROOT_FRONT = 16 * 3 + 2
WRISTS = [14 * 3 + 1, 15 * 3 + 1]


def morton(q, bits):
    """Row indices in Morton order of the integer matrix q (rows x numbers, each < 2**bits)."""
    codes = []
    for row in q:
        c = 0
        for b in range(bits - 1, -1, -1):
            for v in row:
                c = (c << 1) | ((int(v) >> b) & 1)
        codes.append(c)
    return np.argsort(np.array(codes, dtype=object), kind="stable")


def scaled(cols, bits):
    """Each column linearly onto 0 .. 2**bits - 1 between its 1st and 99th percentiles."""
    out = np.zeros(cols.shape, dtype=np.int64)
    for j in range(cols.shape[1]):
        lo, hi = np.percentile(cols[:, j], [1, 99])
        out[:, j] = np.clip((cols[:, j] - lo) / (hi - lo + 1e-9) * 2**bits, 0, 2**bits - 1)
    return out


def shipped(t, shift=3):
    sums = t.sum(1)
    numbers = [np.clip((sums[:, c] >> shift) + 128, 0, 255) for c in POSTURE]
    front = t[:, :, ROOT_FRONT]
    wrists = t[:, :, WRISTS].sum(2)
    numbers.append(np.clip(front.max(1) - front.min(1), 0, 255))
    numbers.append(np.clip(wrists.max(1) - wrists.min(1), 0, 255))
    return morton(np.array(numbers).T, 8)


def spread(flat, order, group):
    s = flat[order]
    m = len(s) // group * group
    s = s[:m].reshape(-1, group, flat.shape[1])
    return float((s.max(1) - s.min(1)).sum(1).mean())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--source", default="motions")
    ap.add_argument("--variations", type=int, default=4)
    args = ap.parse_args()
    with psycopg.connect() as c:
        hexes = [r[0] for r in c.execute(
            f"SELECT features::text::json->'trajectory'->>'hex' FROM {args.source} ORDER BY id")]
    t = np.array([np.frombuffer(bytes.fromhex(h), dtype=np.int8) for h in hexes if len(h) == 2 * SAMPLES * WIDTH])
    rng = np.random.default_rng(0)
    copies = [t] + [np.clip(t.astype(int) + rng.integers(-1, 2, t.shape), -127, 127) for _ in range(args.variations)]
    flat = np.concatenate(copies).astype(np.int64)
    rows = flat.reshape(-1, SAMPLES, WIDTH)
    centred = flat - flat.mean(0)
    _, _, vt = np.linalg.svd(centred[::7], full_matrices=False)
    pcs = centred @ vt[:8].T
    orders = {
        "random": rng.permutation(len(flat)),
        "first principal component": np.argsort(pcs[:, 0], kind="stable"),
        "Morton, 4 principal components": morton(scaled(pcs[:, :4], 8), 8),
        "Morton, 8 principal components": morton(scaled(pcs[:, :8], 8), 8),
        "shipped (mean heights at 1/2 quantum)": shipped(rows),
        "shipped, mean heights at 1/4 quantum": shipped(rows, 2),
        "shipped, mean heights at 1 quantum": shipped(rows, 4),
    }
    print(f"{len(flat):,} rows ({len(t):,} of {args.source} and {args.variations} noisy copies of each)\n")
    print("| order | box width, 8 rows | 64 rows | 512 rows |\n|---|---|---|---|")
    for name, o in orders.items():
        print(f"| {name} | " + " | ".join(f"{spread(flat, o, g):,.0f}" for g in (8, 64, 512)) + " |")


if __name__ == "__main__":
    main()
