#!/usr/bin/env python3
"""In-database speed of the cascade (<~>) against the all-joint baseline (motion_distance_all):
milliseconds per query `ORDER BY ... LIMIT 10` over galleries of N = 200, 800 and all clips (the
paper's Table 2), measured side by side in one run on the same queries.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/similarity_sql.py [--table motions] [--queries 20]

Needs a table of motions (tools/run.sh loads one). Writes bench/results/similarity_sql.json.
"""

import argparse
import json
import pathlib
import time

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", default="motions")
    ap.add_argument("--queries", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    out = {"command": "python bench/similarity_sql.py " + " ".join(f"--{k} {v}" for k, v in vars(args).items()),
           "table": args.table, "galleries": []}
    with psycopg.connect(autocommit=True, prepare_threshold=None) as conn:
        conn.execute("SET max_parallel_workers_per_gather = 0")  # one core, as the paper measured
        total = conn.execute(f"SELECT count(*) FROM {args.table}").fetchone()[0]
        # Queries: every k-th clip; galleries: a fixed random sample of the others.
        queries = [r[0] for r in conn.execute(
            f"SELECT id FROM {args.table} ORDER BY md5(id::text) LIMIT %s", (args.queries,))]
        for n in [200, 800, total]:
            if n > total:
                continue
            conn.execute("DROP TABLE IF EXISTS bench_gallery")
            conn.execute(f"CREATE TEMP TABLE bench_gallery AS SELECT id, label, features FROM {args.table}"
                         f" ORDER BY md5('g' || id::text) LIMIT {n}")
            conn.execute("ANALYZE bench_gallery")
            row = {"n": n}
            for name, expr in [("cascade", "features <~> q.f"), ("all_joint", "motion_distance_all(features, q.f)")]:
                sql = (f"SELECT id FROM bench_gallery, (SELECT features AS f FROM {args.table} WHERE id = %s) q"
                       f" ORDER BY {expr} LIMIT 10")
                conn.execute(sql, (queries[0],)).fetchall()  # warm the cache
                best = float("inf")
                for _ in range(args.repeat):
                    start = time.perf_counter()
                    for q in queries:
                        conn.execute(sql, (q,)).fetchall()
                    best = min(best, (time.perf_counter() - start) / len(queries))
                row[f"{name}_ms"] = round(best * 1000, 3)
            row["all_joint_over_cascade"] = round(row["all_joint_ms"] / row["cascade_ms"], 2)
            out["galleries"].append(row)
            print(json.dumps(row))
    (ROOT / "bench" / "results").mkdir(parents=True, exist_ok=True)
    (ROOT / "bench" / "results" / "similarity_sql.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
