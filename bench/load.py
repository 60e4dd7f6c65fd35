#!/usr/bin/env python3
"""Load: concurrent trigger ingest, top-10 queries through the index and retrains, for a bounded
time, on one database. Checks at the end that no statement failed, that every row inserted is
there once with its features, and that the index returns what a sequential scan returns; reports
transactions per second of each kind.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/load.py [--seconds 60] [--ingesters 2] [--queriers 2] [--retrainers 1]

The source clips are the `motions` table's (tools/run.sh loads them) or, without it, clips this
script generates (tools/generate_motions.py). Writes bench/results/load.json and load.md.
"""

import argparse
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from concurrency import run  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=60)
    p.add_argument("--ingesters", type=int, default=2)
    p.add_argument("--queriers", type=int, default=2)
    p.add_argument("--retrainers", type=int, default=1)
    p.add_argument("--source", default=None, help="a table of clips (label, fps, joints); default: generated")
    p.add_argument("--dbname", default=None)
    args = p.parse_args()
    report = run(args.dbname, args.seconds, args.ingesters, args.queriers, args.retrainers, args.source)
    out = ROOT / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    (out / "load.json").write_text(json.dumps(report, indent=1) + "\n")
    lines = [
        "# Load: concurrent ingest, queries and retrains",
        "",
        f"`.venv/bin/python bench/load.py --seconds {args.seconds:g}` ({report['seconds']} s,"
        f" workers {report['workers']}).",
        "",
        "| kind | transactions | per second |",
        "|---|---|---|",
    ] + [f"| {k} | {v} | {report['per_second'][k]} |" for k, v in report["transactions"].items()] + [
        "",
        f"Errors: {len(report['errors'])}. Rows inserted {report['rows_inserted']}, found {report['rows_found']},"
        f" lost {report['rows_lost']}, duplicated {report['rows_duplicated']}, without features"
        f" {report['rows_without_features']}. Active models at the end: {report['active_models']}."
        f" Index answers different from a sequential scan: {report['index_mismatches']}.",
    ]
    (out / "load.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    ok = not report["errors"] and report["rows_lost"] == report["rows_duplicated"] == report["index_mismatches"] == 0
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
