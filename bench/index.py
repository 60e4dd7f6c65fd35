#!/usr/bin/env python3
"""The GiST index against sequential scans for `ORDER BY features <~> q LIMIT 10`, in one run on
the same data: latency p50 / p95 of an index scan, a sequential scan and a parallel sequential
scan, exact <~> evaluations per query, index size and build time, and a check that the index
returns exactly what the sequential scan returns.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/index.py [--sizes 10000,100000] [--queries 100]

The rows are the real clips of the `motions` table (tools/run.sh loads them, 30 fps) plus
documented variations of them (motion_variation: smooth time warp, 1% noise, every other one
mirrored left/right; label kept). Writes bench/results/index.json and index.md.
"""

import argparse
import json
import pathlib
import statistics
import threading
import time

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
K = 10


def build(n, source):
    with psycopg.connect(autocommit=True) as c:
        base = c.execute(f"SELECT count(*) FROM {source}").fetchone()[0]
        c.execute("DROP TABLE IF EXISTS bench_library")
        c.execute("CREATE TABLE bench_library (id bigserial PRIMARY KEY, label text, variant int, features motion_features)")
        c.execute("ALTER TABLE bench_library ALTER COLUMN features SET STORAGE main")
        c.execute(f"INSERT INTO bench_library (label, variant, features) SELECT label, 0, features FROM {source}")
    variants = max(0, -(-(n - base) // base))
    started = time.monotonic()

    def work(part):
        with psycopg.connect(autocommit=True) as c:
            for v in range(1 + part, variants + 1, 2):
                c.execute(f"INSERT INTO bench_library (label, variant, features) SELECT label, {v},"
                          f" motion_features(motion_variation(joints, {v} * 1000003 + id, {v} % 2 = 0), fps) FROM {source}")

    threads = [threading.Thread(target=work, args=(p,)) for p in range(2)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    with psycopg.connect(autocommit=True) as c:
        c.execute(f"DELETE FROM bench_library WHERE id > {n}")
        c.execute("VACUUM ANALYZE bench_library")
        rows = c.execute("SELECT count(*) FROM bench_library").fetchone()[0]
    return rows, time.monotonic() - started


def timed(c, sql, params):
    start = time.perf_counter()
    rows = c.execute(sql, params).fetchall()
    return time.perf_counter() - start, rows


def percentile(values, p):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def run(n, queries, source):
    rows, fill_seconds = build(n, source)
    out = {"rows": rows, "fill_seconds": round(fill_seconds, 1)}
    # No prepared statements: a cached plan would ignore the planner settings of each mode.
    with psycopg.connect(autocommit=True, prepare_threshold=None) as c:
        start = time.monotonic()
        c.execute("CREATE INDEX bench_library_features ON bench_library USING gist (features)")
        out["index_build_seconds"] = round(time.monotonic() - start, 1)
        out["index_mb"] = round(c.execute("SELECT pg_relation_size('bench_library_features')").fetchone()[0] / 2**20, 1)
        out["table_mb"] = round(c.execute("SELECT pg_table_size('bench_library')").fetchone()[0] / 2**20, 1)
        qids = [r[0] for r in c.execute("SELECT id FROM bench_library WHERE variant = 0 ORDER BY md5(id::text) LIMIT %s", (queries,))]
        sql = ("SELECT id, features <~> (SELECT features FROM bench_library WHERE id = %s) AS d"
               " FROM bench_library ORDER BY d LIMIT 10")
        plan = "\n".join(r[0] for r in c.execute("EXPLAIN " + sql % qids[0]))
        assert "bench_library_features" in plan, plan
        modes = {
            "index_scan": ["SET enable_indexscan = on", "SET max_parallel_workers_per_gather = 0"],
            "sequential_scan": ["SET enable_indexscan = off", "SET enable_bitmapscan = off", "SET max_parallel_workers_per_gather = 0"],
            "parallel_sequential_scan": ["SET enable_indexscan = off", "SET enable_bitmapscan = off",
                                         "SET max_parallel_workers_per_gather = 2", "SET parallel_setup_cost = 0",
                                         "SET parallel_tuple_cost = 0", "SET min_parallel_table_scan_size = 0"],
        }
        answers = {}
        for mode, settings in modes.items():
            c.execute("RESET ALL")
            for s in settings:
                c.execute(s)
            plan = "\n".join(r[0] for r in c.execute("EXPLAIN " + sql % qids[0]))
            timed(c, sql, (qids[0],))  # warm
            before = c.execute("SELECT evaluations FROM motion_similarity_counters()").fetchone()[0]
            latencies = []
            answers[mode] = []
            for q in qids:
                t, rows_ = timed(c, sql, (q,))
                latencies.append(t)
                answers[mode].append(rows_)
            after = c.execute("SELECT evaluations FROM motion_similarity_counters()").fetchone()[0]
            out[mode] = {
                "p50_ms": round(percentile(latencies, 50) * 1000, 2),
                "p95_ms": round(percentile(latencies, 95) * 1000, 2),
                # Parallel workers count in their own backends: the leader's share only.
                "exact_evaluations_per_query": round((after - before) / len(qids), 1) if mode != "parallel_sequential_scan" else None,
                "plan_uses": "index" if "bench_library_features" in plan else ("parallel seq scan" if "Gather" in plan else "seq scan"),
            }
        c.execute("RESET ALL")
        same = sum(1 for a, b in zip(answers["index_scan"], answers["sequential_scan"])
                   if [d for _, d in a] == [d for _, d in b])
        out["queries"] = len(qids)
        out["identical_answers"] = same
        out["evaluation_ratio"] = round(out["sequential_scan"]["exact_evaluations_per_query"] /
                                        max(out["index_scan"]["exact_evaluations_per_query"], 1e-9), 1)
        out["latency_ratio_p50"] = round(out["sequential_scan"]["p50_ms"] / out["index_scan"]["p50_ms"], 1)
        out["latency_ratio_p95"] = round(out["sequential_scan"]["p95_ms"] / out["index_scan"]["p95_ms"], 1)
    print(json.dumps(out))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--source", default="motions")
    args = ap.parse_args()
    results = {"command": f"python bench/index.py --sizes {args.sizes} --queries {args.queries}",
               "k": K, "runs": [run(int(n), args.queries, args.source) for n in args.sizes.split(",")]}
    with psycopg.connect(autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS bench_library")
    res = ROOT / "bench" / "results"
    (res / "index.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = ["# The GiST index against sequential scans", "",
             f"Command: `{results['command']}`; `ORDER BY features <~> q LIMIT {K}`, the queries real clips of the library.",
             "Rows: the 3,090 real clips (30 fps) and variations of them (motion_variation: time warp, 1% noise,",
             "every other one mirrored; label kept); `fill s` is the time to compute the variations' features.", "",
             "| rows | fill s | index build s | index MB | table MB | index p50 / p95 ms | seq p50 / p95 ms | parallel seq p50 / p95 ms | exact evaluations index / seq | evaluations ratio | p50 latency ratio | identical answers |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        i, s, p = r["index_scan"], r["sequential_scan"], r["parallel_sequential_scan"]
        lines.append(f"| {r['rows']} | {r['fill_seconds']} | {r['index_build_seconds']} | {r['index_mb']} | {r['table_mb']} | {i['p50_ms']} / {i['p95_ms']} | "
                     f"{s['p50_ms']} / {s['p95_ms']} | {p['p50_ms']} / {p['p95_ms']} | {i['exact_evaluations_per_query']} / "
                     f"{s['exact_evaluations_per_query']} | {r['evaluation_ratio']} | {r['latency_ratio_p50']} | {r['identical_answers']} of {r['queries']} |")
    (res / "index.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
