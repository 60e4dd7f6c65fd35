#!/usr/bin/env python3
"""Ingest throughput: mocap files to rows with features, for the shared data.

    bash tools/setup.sh && eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/ingest.py [--data ../shared/data]

Loads each data set into a fresh table with the bulk loader (python/pg_motion/loader.py: batched
inserts, parsing in the server, the ingest trigger computing the features) and reports clips/s and
frames/s, and where the time went: the loader's own split (reading files in the background, the
server's inserts) and, on the same files, what the server's stages cost alone: parsing the files
(motion_joints_from_bvh / _amc) and computing features (motion_features). Frames are the source
files' frames. Results: bench/results/ingest.json and bench/results/ingest.md.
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
from pg_motion import loader  # noqa: E402  (python/, installed by tools/setup.sh)

SETS = [
    ("bandai2", "BVH, 30 fps", ["clips.tsv"]),
    ("hdm05", "ASF/AMC, 120 fps", ["clips.tsv"]),
]


def stages(conn, folder, table, name):
    """Seconds the server takes to parse the set's files alone and to compute their features
    alone (one backend, the same files)."""
    files = {r[0]: r[1] for r in conn.execute(f"SELECT name, meta->>'file' FROM {table}")}
    conn.execute("DROP TABLE IF EXISTS bench_ingest_texts, bench_ingest_parsed")
    conn.execute("CREATE TABLE bench_ingest_texts (body text, asf text)")
    conn.execute("ALTER TABLE bench_ingest_texts ALTER body SET STORAGE external")
    asf = {p.name: p.read_text(encoding="latin-1") for p in folder.glob("*.asf")}
    with conn.cursor() as cur, cur.copy("COPY bench_ingest_texts FROM STDIN") as copy:
        for path in sorted(folder.iterdir()):
            if path.name in files.values():
                text = loader.read_text(path, 1 << 30)[0]
                skeleton = next((a for n, a in asf.items() if path.name.startswith(pathlib.Path(n).stem)), None)
                copy.write_row([text, skeleton])
    parse = ("CASE WHEN asf IS NULL THEN motion_joints_from_bvh(body)"
             " ELSE motion_joints_from_amc(asf, body, 120.0) END")
    # Parsing alone: the joint arrays are made and counted, not stored.
    started = time.monotonic()
    conn.execute(f"SELECT sum(cardinality((c).joints)) FROM"
                 f" (SELECT {parse} AS c FROM bench_ingest_texts OFFSET 0) p").fetchone()
    parse_seconds = time.monotonic() - started
    conn.execute(f"CREATE TABLE bench_ingest_parsed AS SELECT (c).fps, (c).joints FROM"
                 f" (SELECT {parse} AS c FROM bench_ingest_texts OFFSET 0) p")
    started = time.monotonic()
    conn.execute("SELECT count(motion_features(joints, fps)) FROM bench_ingest_parsed").fetchone()
    features_seconds = time.monotonic() - started
    conn.execute("DROP TABLE bench_ingest_texts, bench_ingest_parsed")
    return {"server_parse_seconds": round(parse_seconds, 2), "server_features_seconds": round(features_seconds, 2)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--batch-mb", type=float, default=loader.BATCH_MB)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    data = pathlib.Path(args.data)
    results = {"command": f"python bench/ingest.py --workers {args.workers} --batch-mb {args.batch_mb:g}", "machine": platform.platform(), "sets": []}
    with psycopg.connect(autocommit=True) as conn:
        for name, kind, tsvs in SETS:
            folder = data / name
            if not folder.is_dir():
                print(f"skipped {name}: {folder} is absent", file=sys.stderr)
                continue
            table = f"bench_ingest_{name}"
            conn.execute(f"DROP TABLE IF EXISTS {table}")
            started = time.monotonic()
            s = loader.load(conn, [folder], table=table, labels=[folder / t for t in tsvs],
                                  batch=args.batch, batch_mb=args.batch_mb, workers=args.workers, out=io.StringIO())
            seconds = time.monotonic() - started
            size = conn.execute(f"SELECT pg_total_relation_size('{table}'),"
                                f" sum(pg_column_size(features)), sum(pg_column_size(joints)) FROM {table}").fetchone()
            row = {"set": name, "format": kind, "clips": s["loaded"], "failed": len(s["failed"]),
                   "frames": int(s["frames"]), "seconds": round(seconds, 2),
                   "clips_per_s": round(s["loaded"] / seconds, 1), "frames_per_s": round(s["frames"] / seconds),
                   "read_seconds": round(s.get("read_seconds", float("nan")), 2), "server_seconds": round(s.get("server_seconds", float("nan")), 2),
                   "table_bytes": size[0], "features_bytes": int(size[1]), "joints_bytes": int(size[2])}
            row.update(stages(conn, folder, table, name))
            results["sets"].append(row)
            print(json.dumps(row))
            conn.execute(f"DROP TABLE {table}")
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "ingest.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = ["# Ingest throughput", "", f"Command: `{results['command']}` ({results['machine']}, 2 cores).", "",
             "Where the time went: `read s` is the loader's background reading (files read, decompressed, hashed),",
             "`insert s` the time the loader waited on the server's inserts; `parse s` and `features s` are what",
             "the server takes for the same files' parsing alone and their features alone (one backend each).", "",
             "| set | format | clips | frames | seconds | clips/s | frames/s | read s | insert s | parse s | features s | features MB | joints MB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["sets"]:
        lines.append(f"| {r['set']} | {r['format']} | {r['clips']} | {r['frames']} | {r['seconds']} | "
                     f"{r['clips_per_s']} | {r['frames_per_s']} | {r['read_seconds']} | {r['server_seconds']} | "
                     f"{r['server_parse_seconds']} | {r['server_features_seconds']} | "
                     f"{r['features_bytes'] / 1e6:.1f} | {r['joints_bytes'] / 1e6:.1f} |")
    (out / "ingest.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
