#!/usr/bin/env python3
"""How tight the boxes of a sorted index build are under candidate orders of its rows.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/build_order.py [--source motions] [--variations 4]

A sorted build (CREATE INDEX with the class's sort support) packs the rows into pages in the
order of src/method/index/order.rs and builds each level from the boxes of the one below, so an
order is as good as the boxes of consecutive rows are tight. For each candidate order this sums,
over every group of 8, 14 (a packed leaf page), 64 and 512 consecutive rows, the widths of the
group's box (max - min per trajectory cell, in quanta) and prints the mean per group: lower is
tighter; then the same over the cells of the legs and of the arms alone, the boxes a part query's
bound reads. The rows are the source's trajectories (the development library's real clips) and
`--variations` noisy copies of each (a cell moved by -1, 0 or 1 quanta), as a library of takes or
variations holds near neighbours. The orders: random, the first principal component, Morton codes
of the top principal components of these very rows (the reference any order is measured against)
and of the legs' or the arms' cells alone (an order for one part's queries), the shipped order
(order.rs's Morton code of the projections on the components tools/learn_build_order.py learnt,
read from src/method/index/order_basis.rs), the same directions with each of the code's bits
given to whichever direction's cell is then widest rather than to each in turn, and the order
before it, eight summaries of posture and travel (restated here from release 0.12.0's order.rs);
the principal components and the summaries also in Hilbert order.
"""

import argparse
import pathlib
import re

import numpy as np
import psycopg

SAMPLES, WIDTH = 16, 51
BASIS = pathlib.Path(__file__).resolve().parent.parent / "src" / "method" / "index" / "order_basis.rs"
# Release 0.12.0's order.rs, restated: the coordinates (joint slot x 3 + axis) whose mean height
# places a row, the root's front coordinate, and the wrists' heights.
POSTURE = [15 * 3 + 1, 14 * 3 + 1, 13 * 3 + 1, 12 * 3 + 1, 6 * 3 + 1, 7 * 3 + 1]
ROOT_FRONT = 16 * 3 + 2
WRISTS = [14 * 3 + 1, 15 * 3 + 1]
# The toes' heights and the ankles' front coordinates (a candidate's leg motion).
TOES = [6 * 3 + 1, 7 * 3 + 1]
ANKLES_FRONT = [4 * 3 + 2, 5 * 3 + 2]
# The cells of a sample a part's bound reads: the legs' joint slots 0-7, the arms' 10-15
# (src/method/parts.rs).
PARTS = {"legs": range(0, 8), "arms": range(10, 16)}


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


def hilbert(q, bits):
    """Row indices in Hilbert order of the integer matrix q (rows x numbers, each < 2**bits):
    Skilling's transform of the numbers into the curve's transposed index, then its bits
    interleaved as Morton's are."""
    n = q.shape[1]
    x = q.astype(np.int64).T.copy()
    top = 1 << (bits - 1)
    b = top
    while b > 1:
        low = b - 1
        for i in range(n):
            on = (x[i] & b) != 0
            x[0] = np.where(on, x[0] ^ low, x[0])
            t = np.where(on, 0, (x[0] ^ x[i]) & low)
            x[0] ^= t
            x[i] ^= t
        b >>= 1
    for i in range(1, n):
        x[i] ^= x[i - 1]
    t = np.zeros_like(x[0])
    b = top
    while b > 1:
        t = np.where((x[n - 1] & b) != 0, t ^ (b - 1), t)
        b >>= 1
    x ^= t
    return morton(x.T, bits)


def scaled(cols, bits):
    """Each column linearly onto 0 .. 2**bits - 1 between its 1st and 99th percentiles."""
    out = np.zeros(cols.shape, dtype=np.int64)
    for j in range(cols.shape[1]):
        lo, hi = np.percentile(cols[:, j], [1, 99])
        out[:, j] = np.clip((cols[:, j] - lo) / (hi - lo + 1e-9) * 2**bits, 0, 2**bits - 1)
    return out


def span(x):
    """Each row's range over its samples, clipped to a byte."""
    return np.clip(x.max(1) - x.min(1), 0, 255)


def basis():
    """order_basis.rs's constants: the mean (816), the eight directions (8 x 816), their spreads."""
    text = BASIS.read_text()

    def ints(name):
        body = re.search(rf"pub const {name}: [^=]*= (\[.*?\]);\n", text, re.S).group(1)
        return np.array([int(v) for v in re.findall(r"-?\d+", body)], dtype=np.int64)
    return ints("MEAN"), ints("COMPONENTS").reshape(8, -1), ints("SPREAD")


def projected(flat):
    """Each row's projections on order_basis.rs's directions (the mean removed), the directions
    and their spreads."""
    mean, directions, spreads = basis()
    return (flat - mean) @ directions.T, directions, spreads


def shipped(flat):
    """order.rs's code: each direction's projection of the row less the mean, over its spread
    either side, in eight bits."""
    p, _, spreads = projected(flat)
    return morton(np.clip(128 + np.trunc(p * 128 / spreads), 0, 255).astype(np.int64), 8)


def widest_first(flat, bits=16):
    """The shipped directions' projections, each over its spread either side in `bits` bits, but
    each of the code's 64 bits taken from the direction whose cell is then widest along it (its
    spread over the length of its direction, halved for each bit taken), not in turn: a direction
    along which the rows vary more gets more of the bits that decide a page."""
    p, directions, spreads = projected(flat)
    q = np.clip(2 ** (bits - 1) + np.trunc(p * 2 ** (bits - 1) / spreads), 0, 2**bits - 1).astype(np.int64)
    width = list(spreads / np.sqrt((directions**2).sum(1)))
    taken = [0] * len(width)
    codes = np.zeros(len(q), dtype=np.uint64)
    for _ in range(64):
        k = max((i for i in range(len(width)) if taken[i] < bits), key=lambda i: width[i])
        codes = (codes << np.uint64(1)) | ((q[:, k] >> (bits - 1 - taken[k])) & 1).astype(np.uint64)
        width[k] /= 2
        taken[k] += 1
    return np.argsort(codes, kind="stable")


def posture_numbers(t, shift=3):
    """The eight numbers of release 0.12.0's order.rs: six mean heights, the root's front travel,
    the wrists' rise."""
    sums = t.sum(1)
    numbers = [np.clip((sums[:, c] >> shift) + 128, 0, 255) for c in POSTURE]
    numbers.append(span(t[:, :, ROOT_FRONT]))
    numbers.append(span(t[:, :, WRISTS].sum(2)))
    return numbers


def posture(t, shift=3):
    return morton(np.array(posture_numbers(t, shift)).T, 8)


def posture_hilbert(t):
    return hilbert(np.array(posture_numbers(t)).T, 8)


def posture_with_leg_motion(t):
    """The posture order with the elbows' mean heights (its third and fourth numbers) replaced by
    the ranges of the toes' summed height and of the ankles' front-to-back spread (how far the
    feet lift and stride)."""
    numbers = posture_numbers(t)
    numbers[2] = span(t[:, :, TOES].sum(2))
    numbers[3] = span(t[:, :, ANKLES_FRONT[0]] - t[:, :, ANKLES_FRONT[1]])
    return morton(np.array(numbers).T, 8)


def principal(x, n=8):
    """Each row's projections on the top `n` principal components of these rows (learnt from
    every seventh)."""
    centred = x - x.mean(0)
    _, _, vt = np.linalg.svd(centred[::7], full_matrices=False)
    return centred @ vt[:n].T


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
    pcs = principal(flat)
    orders = {
        "random": rng.permutation(len(flat)),
        "first principal component": np.argsort(pcs[:, 0], kind="stable"),
        "Morton, 4 principal components": morton(scaled(pcs[:, :4], 8), 8),
        "Morton, 8 principal components": morton(scaled(pcs[:, :8], 8), 8),
        "shipped (the development clips' 8 principal components)": shipped(flat),
        "shipped directions, bits to the widest cell first": widest_first(flat),
        "posture and travel (0.12.0; mean heights at 1/2 quantum)": posture(rows),
        "posture, mean heights at 1/4 quantum": posture(rows, 2),
        "posture, mean heights at 1 quantum": posture(rows, 4),
        "Hilbert, 8 principal components": hilbert(scaled(pcs[:, :8], 8), 8),
        "posture numbers in Hilbert order": posture_hilbert(rows),
        "posture, the elbows' heights replaced by the feet's lift and stride": posture_with_leg_motion(rows),
    }
    cells = {name: [s * WIDTH + slot * 3 + k for s in range(SAMPLES) for slot in slots for k in range(3)]
             for name, slots in PARTS.items()}
    for name, c in cells.items():
        orders[f"Morton, 8 principal components of the {name}' cells alone"] = morton(
            scaled(principal(flat[:, c]), 8), 8)
    print(f"{len(flat):,} rows ({len(t):,} of {args.source} and {args.variations} noisy copies of each)\n")
    print("| order | box width, 8 / 14 / 64 / 512 rows | the legs' cells | the arms' cells |\n|---|---|---|---|")
    for name, o in orders.items():
        widths = [" / ".join(f"{spread(x, o, g):,.0f}" for g in (8, 14, 64, 512))
                  for x in [flat] + [flat[:, c] for c in cells.values()]]
        print(f"| {name} | " + " | ".join(widths) + " |")


if __name__ == "__main__":
    main()
