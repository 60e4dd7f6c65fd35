#!/usr/bin/env python3
"""Rebuilds the order a sorted index build lays rows out in, src/method/index/order_basis.rs: the
mean trajectory and eight principal components of the development clips' trajectories, which
src/method/index/order.rs turns into a Morton code per row.

    bash tools/run.sh && eval "$(bash tools/cluster.sh env)"
    .venv/bin/python tools/learn_build_order.py
    cargo pgrx install --release --pg-config "$PG_CONFIG"   # then REINDEX to use it

It reads the trajectories of the `motions` table tools/run.sh loads (Bandai Namco dataset 2 and
HDM05 at 30 fps) but for the benchmarks' held-out group (bench/index.py's HELD_OUT, whose clips
are the index benchmarks' queries, so the order is never fitted to them), removes their mean and
keeps the eight directions along which they vary most, each source weighing alike. Each direction
is written as signed bytes (its largest coordinate 127) and its spread as three (weighted) standard
deviations of the projections so written: order.rs maps a row's projection over that spread to
the code's eight bits.
"""

import pathlib
import sys

import numpy as np
import psycopg
from psycopg import sql

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))
sys.path.insert(0, str(ROOT / "bench"))
from index import HELD_OUT  # noqa: E402
from pg_motion import register  # noqa: E402
from pg_motion.adapters import extension_schema  # noqa: E402

COMPONENTS = 8
OUT = ROOT / "src" / "method" / "index" / "order_basis.rs"


def rust_array(values, per_line=24, indent="    "):
    """A Rust array literal of integers, `per_line` a line."""
    lines = [indent + ", ".join(str(int(v)) for v in values[i:i + per_line]) + ","
             for i in range(0, len(values), per_line)]
    return "[\n" + "\n".join(lines) + "\n" + indent[:-4] + "]"


def main():
    with psycopg.connect(autocommit=True) as c:
        register(c)
        # In an order of their contents, not of their ids (which the loader's workers decide), so
        # that every load of the same clips learns the same bytes.
        query = sql.SQL("SELECT features, meta->>'folder' FROM public.motions WHERE NOT " + HELD_OUT
                        + " ORDER BY pg_catalog.md5({ext}.motion_features_send(features))")
        rows = c.execute(query.format(ext=sql.Identifier(extension_schema(c))), binary=True).fetchall()
    if len(rows) < 100:
        sys.exit(f"only {len(rows)} development clips in motions: run tools/run.sh first")
    x = np.stack([np.asarray(r[0].trajectory, dtype=np.float64).reshape(-1) for r in rows])
    # Each source counts alike, whatever its number of clips (Bandai-2 has 19 times HDM05's), so
    # that the directions are those of both kinds of motion, not of the larger one's alone.
    sources = [r[1] for r in rows]
    counts = {f: sources.count(f) for f in set(sources)}
    w = np.array([1.0 / counts[f] for f in sources])
    w /= w.sum()
    mean = np.round(w @ x)
    _, _, vt = np.linalg.svd(np.sqrt(w)[:, None] * (x - mean), full_matrices=False)
    components = []
    for v in vt[:COMPONENTS]:
        v = v if v[np.argmax(np.abs(v))] > 0 else -v  # one sign whatever the solver's
        components.append(np.round(v * 127 / np.abs(v).max()).astype(np.int64))
    spread = [int(round(3 * np.sqrt(w @ ((x - mean) @ q) ** 2))) for q in components]
    width = x.shape[1]
    text = (
        "//! The basis of the sorted build's order (order.rs). Written by tools/learn_build_order.py\n"
        f"//! (rerun it to rebuild) from the trajectories of {len(rows)} development clips (Bandai Namco\n"
        "//! dataset 2 and HDM05 at 30 fps, the benchmarks' held-out group left out).\n\n"
        f"/// The clips' mean trajectory, in quanta (16 samples x 51 coordinates).\n"
        "#[rustfmt::skip]\n"
        f"pub const MEAN: [i8; {width}] = {rust_array(mean, indent='    ')};\n\n"
        f"/// The {COMPONENTS} directions the trajectories vary most along, first the most, each scaled so that\n"
        "/// its largest coordinate is 127.\n"
        "#[rustfmt::skip]\n"
        f"pub const COMPONENTS: [[i8; {width}]; {COMPONENTS}] = [\n"
        + "".join(f"    {rust_array(q, indent='        ')},\n" for q in components)
        + "];\n\n"
        "/// Three standard deviations of the clips' projections on each direction (in quanta times\n"
        "/// the direction's bytes): the span a code's eight bits cover either side of the mean.\n"
        "#[rustfmt::skip]\n"
        f"pub const SPREAD: [i32; {COMPONENTS}] = [{', '.join(map(str, spread))}];\n"
    )
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)}: {len(rows)} clips, spreads {spread}")


if __name__ == "__main__":
    main()
