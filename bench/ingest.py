#!/usr/bin/env python3
"""Ingest throughput: mocap files to rows with features, for the shared data.

    bash tools/setup.sh && eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/ingest.py [--data ../shared/data]

Loads each data set into a fresh table with tools/load_motions.py (batched COPY, parsing in the
server, the ingest trigger computing the features) and reports clips/s and frames/s. Results:
bench/results/ingest.json and bench/results/ingest.md.
"""

import argparse
import io
import json
import pathlib
import platform
import sys
import time

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import load_motions  # noqa: E402

SETS = [
    ("bandai2", "BVH, 30 fps", ["clips.tsv"]),
    ("hdm05", "ASF/AMC, 120 fps", ["clips.tsv"]),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--batch", type=int, default=200)
    args = ap.parse_args()
    data = pathlib.Path(args.data)
    results = {"command": "python bench/ingest.py", "machine": platform.platform(), "sets": []}
    with psycopg.connect(autocommit=True) as conn:
        for name, kind, tsvs in SETS:
            folder = data / name
            if not folder.is_dir():
                print(f"skipped {name}: {folder} is absent", file=sys.stderr)
                continue
            table = f"bench_ingest_{name}"
            conn.execute(f"DROP TABLE IF EXISTS {table}")
            started = time.monotonic()
            s = load_motions.load(conn, [folder], table=table, labels=[folder / t for t in tsvs],
                                  batch=args.batch, out=io.StringIO())
            seconds = time.monotonic() - started
            size = conn.execute(f"SELECT pg_total_relation_size('{table}'),"
                                f" sum(pg_column_size(features)), sum(pg_column_size(joints)) FROM {table}").fetchone()
            row = {"set": name, "format": kind, "clips": s["loaded"], "failed": len(s["failed"]),
                   "frames": int(s["frames"]), "seconds": round(seconds, 2),
                   "clips_per_s": round(s["loaded"] / seconds, 1), "frames_per_s": round(s["frames"] / seconds),
                   "table_bytes": size[0], "features_bytes": int(size[1]), "joints_bytes": int(size[2])}
            results["sets"].append(row)
            print(json.dumps(row))
            conn.execute(f"DROP TABLE {table}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "ingest.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = ["# Ingest throughput", "", f"Command: `{results['command']}` ({results['machine']}, 2 cores).", "",
             "| set | format | clips | frames | seconds | clips/s | frames/s | features MB | joints MB |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results["sets"]:
        lines.append(f"| {r['set']} | {r['format']} | {r['clips']} | {r['frames']} | {r['seconds']} | "
                     f"{r['clips_per_s']} | {r['frames_per_s']} | {r['features_bytes'] / 1e6:.1f} | {r['joints_bytes'] / 1e6:.1f} |")
    (out / "ingest.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
