#!/usr/bin/env python3
"""One server against a Citus cluster (a coordinator and two workers on this machine), the same
1,000,000-row library on each: load time, index build, and top-10 latency with and without the
index, every answer compared.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/citus.py [--rows 1000000] [--queries 40] [--scan-queries 10]
    .venv/bin/python bench/citus.py --reuse      (the libraries of the last run: the queries again)

The library is windows of the ten hours of takes bench/takes_scale.py builds (run it first): every
window motion_segments cuts with a hop of a seventh of its length, the first `--rows` of them, in a
table (id, take_id, start_frame, end_frame, features) on the private server, and distributed by id
on the cluster (../shared/tools/citus_cluster.sh runs it; 32 shards, models shared with
motion_scale_out). Both load the same binary COPY file, then build the GiST index. The queries are
clips of the takes' held-out group (as takes_scale.py picks them), new to both libraries; each
kind's plan is checked (the shards' GiST index, or a scan). Both libraries are kept for --reuse
unless --drop. Writes bench/results/citus.json and citus.md.
"""

import argparse
import json
import os
import pathlib
import random
import statistics
import subprocess
import sys
import tempfile
import time

import psycopg
import psycopg.sql

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from citus_cluster import PORTS, TOP10, answers, drop_database, fresh_database, node, start_cluster, stop_cluster  # noqa: E402

HOP = 1 / 7  # windows a seventh of their length apart: 1.13 million windows in the ten hours
CACHED_CONNECTIONS = 16  # as many as a query opens to a worker (max_adaptive_executor_pool_size)


def percentile(values, p):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def timed_queries(c, table, queries, scan, cluster):
    """Latencies and answers of the top-10 query for each of `queries`, through the index or not."""
    if scan:
        if cluster:
            c.execute("SET citus.propagate_set_commands = 'local'")
        c.execute("BEGIN")
        c.execute("SET LOCAL enable_indexscan = off")
        c.execute("SET LOCAL enable_bitmapscan = off")
    answers(c, table, queries[0])  # the model and the plan's first reads
    # What the shards (or the one server) run: Citus explains a shard's plan for constants only.
    literal = psycopg.sql.Literal(queries[0]).as_string(c)
    plan = "\n".join(r[0] for r in c.execute("EXPLAIN " + TOP10.format(t=table).replace("%s", literal)))
    through_index = f"Index Scan using {table}_features" in plan
    assert through_index != scan, plan
    latencies, got = [], []
    for q in queries:
        started = time.perf_counter()
        got.append(answers(c, table, q))
        latencies.append(time.perf_counter() - started)
    if scan:
        c.execute("COMMIT")
    return latencies, got


def load(c, table, path, distribute):
    """Creates `table`, loads the COPY file into it, builds the index; returns the seconds of each."""
    c.execute(f"DROP TABLE IF EXISTS {table}")
    c.execute(f"CREATE TABLE {table} (id bigint PRIMARY KEY, take_id bigint NOT NULL, start_frame integer NOT NULL,"
              " end_frame integer NOT NULL, features motion_features NOT NULL)")
    if distribute:
        c.execute(f"SELECT create_distributed_table('{table}', 'id', shard_count => 32)")
    started = time.perf_counter()
    with open(path, "rb") as f, c.cursor().copy(f"COPY {table} FROM STDIN (FORMAT binary)") as into:
        while block := f.read(1 << 20):
            into.write(block)
    load_seconds = time.perf_counter() - started
    started = time.perf_counter()
    c.execute(f"CREATE INDEX {table}_features ON {table} USING gist (features)")
    index_seconds = time.perf_counter() - started
    c.execute(f"ANALYZE {table}")
    sizes = c.execute(f"SELECT citus_table_size('{table}'), citus_total_relation_size('{table}')" if distribute else
                      f"SELECT pg_table_size('{table}'), pg_total_relation_size('{table}')").fetchone()
    return load_seconds, index_seconds, sizes[0], sizes[1]


def build(one, cc, rows, out):
    """Cuts the library into a COPY file, loads it into both, builds the indexes; records the figures."""
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "library.copy"
        started = time.perf_counter()
        with open(path, "wb") as f, one.cursor().copy(
                "COPY (SELECT row_number() OVER (ORDER BY t.id, s.end_frame - s.start_frame, s.start_frame),"
                " t.id, s.start_frame, s.end_frame, s.features FROM bench_scale_takes t,"
                f" motion_segments(t.joints, t.fps, hop => {HOP}::real) s ORDER BY 1 LIMIT {rows})"
                " TO STDOUT (FORMAT binary)") as src:
            for block in src:
                f.write(block)
        out["cut_seconds"] = time.perf_counter() - started
        out["copy_file_bytes"] = path.stat().st_size
        print(f"library cut: {rows} windows, {path.stat().st_size / 2**30:.2f} GiB, {out['cut_seconds']:.0f} s",
              flush=True)
        for name, c, distribute in (("one server", one, False), ("cluster", cc, True)):
            load_s, index_s, table_b, total_b = load(c, "bench_citus_library", path, distribute)
            out[name] = {"load_seconds": load_s, "index_seconds": index_s, "table_bytes": table_b,
                         "total_bytes": total_b}
            print(f"{name}: load {load_s:.0f} s, index {index_s:.0f} s, table {table_b / 2**30:.2f} GiB,"
                  f" with index {total_b / 2**30:.2f} GiB", flush=True)


MEANING = (
    "The three nodes share this machine's two cores, so the cluster can at best match one server that"
    " uses both (its parallel scan does; its index walk uses one core, the cluster's 32 shard walks"
    " use both). On machines of their own each worker scans, walks and indexes only its 16 shards,"
    " and the coordinator merges 10 rows a shard, so latency and index build would fall about in"
    " proportion to the workers; COPY goes through the coordinator, which parses and routes every"
    " row, and gains less."
)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--scan-queries", type=int, default=10, help="queries timed without the index")
    ap.add_argument("--reuse", action="store_true",
                    help="keep the libraries and load figures of the last run (kept unless --drop); time the queries again")
    ap.add_argument("--drop", action="store_true", help="drop both libraries at the end")
    args = ap.parse_args()
    db = "pg_motion_bench_citus"
    results = ROOT / "bench" / "results"
    out = {"rows": args.rows, "hop": HOP}
    was_running = start_cluster()
    if args.reuse:
        last = json.loads((results / "citus.json").read_text())
        out.update({k: last[k] for k in ("cut_seconds", "copy_file_bytes")})
        for name in ("one server", "cluster"):
            out[name] = {k: v for k, v in last[name].items() if k not in ("index", "scan")}
    else:
        fresh_database(db)
    with psycopg.connect(autocommit=True) as one, node(PORTS[0], db) as cc:
        # Keep the coordinator's connections to the workers from query to query, so that the
        # workers' backends keep the model they have read (README, "Scaling out").
        cc.execute(f"SET citus.max_cached_conns_per_worker = {CACHED_CONNECTIONS}")
        held = one.execute("SELECT id, meta->>'folder' FROM motions WHERE coalesce(meta->>'style' = 'normal'"
                           " OR meta->>'actor' = 'dg', false) ORDER BY id").fetchall()
        by_source = {}
        for i, source in held:
            by_source.setdefault(source, []).append(i)
        ids = [q for v in by_source.values() for q in random.Random(3).sample(v, min(len(v), args.queries // 2))]
        queries = [one.execute("SELECT features::text FROM motions WHERE id = %s", (i,)).fetchone()[0] for i in ids]
        if not args.reuse:
            build(one, cc, args.rows, out)
        got = {}
        for scan, n in ((False, len(queries)), (True, args.scan_queries)):
            kind = "scan" if scan else "index"
            for name, c in (("one server", one), ("cluster", cc)):
                latencies, got[name, kind] = timed_queries(c, "bench_citus_library", queries[:n], scan,
                                                           name == "cluster")
                out[name][kind] = {"queries": n, "p50_ms": 1000 * statistics.median(latencies),
                                   "p95_ms": 1000 * percentile(latencies, 95), "latencies_s": latencies}
                print(f"{name} {kind}: p50 {out[name][kind]['p50_ms']:.0f} ms, p95 {out[name][kind]['p95_ms']:.0f} ms",
                      flush=True)
            out[f"same_answers_{kind}"] = sum(a == b for a, b in zip(got["one server", kind], got["cluster", kind]))
        out["same_answers_index_vs_scan"] = sum(
            a == b for a, b in zip(got["one server", "index"], got["one server", "scan"]))
        if args.drop:
            one.execute("DROP TABLE bench_citus_library")
    if args.drop:
        drop_database(db)
    if not was_running:
        stop_cluster()
    (results / "citus.json").write_text(json.dumps(out, indent=1) + "\n")
    o, c = out["one server"], out["cluster"]
    lines = [
        f"# One server against a 2-worker Citus cluster, {args.rows:,} rows",
        "",
        "`.venv/bin/python bench/citus.py` on this 2-core machine: the coordinator and both workers share"
        " the two cores with nothing else running. Rows are windows of the ten hours of takes of"
        " bench/takes_scale.py; queries are clips of the held-out group, new to the library.",
        "",
        "| measure | one server | cluster (coordinator + 2 workers, 32 shards) |",
        "|---|---|---|",
        f"| COPY of the {args.rows:,} rows ({out['copy_file_bytes'] / 2**30:.2f} GiB binary) | {o['load_seconds']:.0f} s |"
        f" {c['load_seconds']:.0f} s |",
        f"| GiST index build | {o['index_seconds']:.0f} s | {c['index_seconds']:.0f} s |",
        f"| table / with index | {o['table_bytes'] / 2**30:.2f} / {o['total_bytes'] / 2**30:.2f} GiB |"
        f" {c['table_bytes'] / 2**30:.2f} / {c['total_bytes'] / 2**30:.2f} GiB |",
    ]
    for kind, label in (("index", "top 10 through the index"), ("scan", "top 10 without the index")):
        lines.append(f"| {label}, p50 / p95 ({o[kind]['queries']} queries) | {o[kind]['p50_ms']:.0f} /"
                     f" {o[kind]['p95_ms']:.0f} ms | {c[kind]['p50_ms']:.0f} / {c[kind]['p95_ms']:.0f} ms |")
    lines += [
        "",
        f"Same answers (scores, and the rows above the tenth score): through the index"
        f" {out['same_answers_index']} of {o['index']['queries']}, without it {out['same_answers_scan']} of"
        f" {o['scan']['queries']}; one server's index against its scan"
        f" {out['same_answers_index_vs_scan']} of {o['scan']['queries']}.",
        "",
        MEANING,
        "",
    ]
    (results / "citus.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
