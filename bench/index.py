#!/usr/bin/env python3
"""The GiST index against sequential scans for `ORDER BY features <~> q LIMIT 10`, in one run on
the same data: latency p50 / p95 of an index scan, a sequential scan and a parallel sequential
scan, exact <~> evaluations and index entries looked at per query, index size and build time, and
a check that the index returns exactly what the sequential scan returns.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/index.py [--sizes 10000,100000] [--queries 100] [--parts arms,legs]

Two kinds of query, both in every run:
- new clips: the library holds none of them nor any variation of them. They are the held-out
  group of the development data, every Bandai-2 clip of style `normal` and every HDM05 clip of
  actor `dg` (other performers and another recording session than the library's), half the
  queries from each source;
- library rows: real clips of the library itself;
- with `--parts`, the new clips again as queries of each part (`motion_part(q, part)`), in the
  same run; `--parts tracked` also as queries of three tracked points (their head and wrists
  alone).

The library is the other real clips of the `motions` table (tools/run.sh loads them, 30 fps) plus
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
# The held-out group: its clips are the new-clip queries and neither they nor their variations
# are in the library.
HELD_OUT = "coalesce(meta->>'style' = 'normal' OR meta->>'actor' = 'dg', false)"


def add_variations(variants, statement):
    """Runs `statement` (with `{v}` for the variation's number) for variations 1..variants, over
    two connections (the machine's two cores). An error in either stops both and is raised, so a
    benchmark never goes on with half a library."""
    errors = []

    def work(part):
        try:
            with psycopg.connect(autocommit=True) as c:
                for v in range(1 + part, variants + 1, 2):
                    if errors:
                        return
                    c.execute(statement.format(v=v))
        except Exception as e:  # noqa: BLE001 (raised again below, in the caller's thread)
            errors.append(e)

    threads = [threading.Thread(target=work, args=(p,)) for p in range(2)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    if errors:
        raise errors[0]


def build(n, source):
    with psycopg.connect(autocommit=True) as c:
        base = c.execute(f"SELECT count(*) FROM {source} WHERE NOT {HELD_OUT}").fetchone()[0]
        c.execute("DROP TABLE IF EXISTS bench_library")
        c.execute("CREATE TABLE bench_library (id bigserial PRIMARY KEY, label text, variant int, features motion_features)")
        c.execute("ALTER TABLE bench_library ALTER COLUMN features SET STORAGE main")
        c.execute(f"INSERT INTO bench_library (label, variant, features) SELECT label, 0, features FROM {source}"
                  f" WHERE NOT {HELD_OUT}")
    variants = max(0, -(-(n - base) // base))
    started = time.monotonic()
    add_variations(variants, "INSERT INTO bench_library (label, variant, features) SELECT label, {v},"
                   " motion_features(motion_variation(joints, {v}::bigint * 1000003 + id, {v} % 2 = 0), fps) FROM " + source
                   + f" WHERE NOT {HELD_OUT}")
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


def counters(c):
    return c.execute("SELECT evaluations, index_entries FROM motion_similarity_counters()").fetchone()


def measure(c, sql, qids):
    """Latencies, answers and work per query of one kind of query in the current mode."""
    timed(c, sql, (qids[0],))  # warm
    before = counters(c)
    latencies, answers = [], []
    for q in qids:
        t, rows_ = timed(c, sql, (q,))
        latencies.append(t)
        answers.append(rows_)
    after = counters(c)
    return latencies, answers, [(a - b) / len(qids) for a, b in zip(after, before)]


def uniform_copy_of_active_model(c):
    """A copy of the active model with uniform coordinate weights (NULL), inactive; returns
    (active id, copy id)."""
    active = c.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
    copy = c.execute(
        "INSERT INTO motion.models (source, params, motions, classes, pairs, held_out_pairs, held_out_accuracy,"
        " tree_nodes, tree_leaves, joint_order, joint_weights, is_active)"
        " SELECT 'bench/index.py: uniform weights', params, motions, classes, pairs, held_out_pairs,"
        " held_out_accuracy, tree_nodes, tree_leaves, joint_order, joint_weights, false"
        " FROM motion.models WHERE model_id = %s RETURNING model_id", (active,)).fetchone()[0]
    c.execute("INSERT INTO motion.model_nodes SELECT %s, node_id, joint, threshold, similar_child, dissimilar_child,"
              " same_class_share, pairs, same_class_pairs, calls_similar, gain FROM motion.model_nodes"
              " WHERE model_id = %s", (copy, active))
    return active, copy


# `--parts tracked`: the new clips as queries of three tracked points (their head and wrists alone).
TRACKED = "tracked"


def tracked_queries(c, source, qids):
    """bench_tracked: the clips `qids` of `source` as queries of three tracked points, their head
    and wrists alone (every other joint NaN), computed once before any timing."""
    c.execute("DROP TABLE IF EXISTS bench_tracked")
    c.execute("CREATE TABLE bench_tracked (id bigint PRIMARY KEY, features motion_features)")
    for qid in qids:
        joints, fps = c.execute(f"SELECT joints, fps FROM {source} WHERE id = %s", (qid,)).fetchone()
        points = [[xyz if j in (10, 15, 16) else [float("nan")] * 3 for j, xyz in enumerate(frame)] for frame in joints]
        c.execute("INSERT INTO bench_tracked VALUES (%s, motion_features(%s::real[], %s))", (qid, points, fps))


def run(n, queries, source, uniform_too=False, parts=()):
    rows, fill_seconds = build(n, source)
    out = {"rows": rows, "fill_seconds": round(fill_seconds, 1)}
    # No prepared statements: a cached plan would ignore the planner settings of each mode.
    with psycopg.connect(autocommit=True, prepare_threshold=None) as c:
        start = time.monotonic()
        c.execute("CREATE INDEX bench_library_features ON bench_library USING gist (features)")
        out["index_build_seconds"] = round(time.monotonic() - start, 1)
        out["index_mb"] = round(c.execute("SELECT pg_relation_size('bench_library_features')").fetchone()[0] / 2**20, 1)
        out["table_mb"] = round(c.execute("SELECT pg_table_size('bench_library')").fetchone()[0] / 2**20, 1)
        kinds = {
            "new_clips": (
                [r[0] for r in c.execute(
                    f"(SELECT id FROM {source} WHERE {HELD_OUT} AND meta ? 'style' ORDER BY md5(id::text) LIMIT %s)"
                    f" UNION ALL (SELECT id FROM {source} WHERE {HELD_OUT} AND meta ? 'actor' ORDER BY md5(id::text) LIMIT %s)",
                    (queries - queries // 2, queries // 2))],
                f"SELECT id, features <~> (SELECT features FROM {source} WHERE id = %s) AS d"
                " FROM bench_library ORDER BY d LIMIT 10"),
            "library_rows": (
                [r[0] for r in c.execute("SELECT id FROM bench_library WHERE variant = 0 ORDER BY md5(id::text) LIMIT %s", (queries,))],
                "SELECT id, features <~> (SELECT features FROM bench_library WHERE id = %s) AS d"
                " FROM bench_library ORDER BY d LIMIT 10"),
        }
        named = {r[0] for r in c.execute("SELECT part FROM motion_part_names()")}
        for part in parts:
            if part == TRACKED:
                tracked_queries(c, source, kinds["new_clips"][0])
                kinds[f"new_clips_{part}"] = (kinds["new_clips"][0], kinds["new_clips"][1].replace(
                    f"FROM {source} WHERE id", "FROM bench_tracked WHERE id"))
                continue
            assert part in named, f"{part} is not one of {sorted(named)}"
            kinds[f"new_clips_{part}"] = (kinds["new_clips"][0], kinds["new_clips"][1].replace(
                "<~> (SELECT features FROM", "<~> motion_part((SELECT features FROM").replace(
                "WHERE id = %s)", f"WHERE id = %s), '{part}')"))
        for qids, sql in kinds.values():
            plan = "\n".join(r[0] for r in c.execute("EXPLAIN " + sql % qids[0]))
            assert "bench_library_features" in plan, plan
        modes = {
            "index_scan": ["SET enable_indexscan = on", "SET max_parallel_workers_per_gather = 0"],
            "sequential_scan": ["SET enable_indexscan = off", "SET enable_bitmapscan = off", "SET max_parallel_workers_per_gather = 0"],
            "parallel_sequential_scan": ["SET enable_indexscan = off", "SET enable_bitmapscan = off",
                                         "SET max_parallel_workers_per_gather = 2", "SET parallel_setup_cost = 0",
                                         "SET parallel_tuple_cost = 0", "SET min_parallel_table_scan_size = 0"],
        }
        if uniform_too:
            # The index under the same tree with uniform coordinate weights, right after.
            modes = {**modes, "index_scan_uniform_weights": modes["index_scan"]}
            active, copy = uniform_copy_of_active_model(c)
        for kind, (qids, sql) in kinds.items():
            res = out[kind] = {"queries": len(qids)}
            answers = {}
            for mode, settings in modes.items():
                c.execute("RESET ALL")
                for s in settings:
                    c.execute(s)
                if mode == "index_scan_uniform_weights":
                    c.execute("SELECT motion.activate_model(%s)", (copy,))
                plan = "\n".join(r[0] for r in c.execute("EXPLAIN " + sql % qids[0]))
                try:
                    latencies, answers[mode], (evaluations, entries) = measure(c, sql, qids)
                finally:
                    if mode == "index_scan_uniform_weights":
                        c.execute("SELECT motion.activate_model(%s)", (active,))
                # Parallel workers count in their own backends: the leader's share only.
                leader_only = mode == "parallel_sequential_scan"
                res[mode] = {
                    "p50_ms": round(percentile(latencies, 50) * 1000, 2),
                    "p95_ms": round(percentile(latencies, 95) * 1000, 2),
                    "exact_evaluations_per_query": None if leader_only else round(evaluations, 1),
                    "index_entries_per_query": None if leader_only else round(entries, 1),
                    "plan_uses": "index" if "bench_library_features" in plan else ("parallel seq scan" if "Gather" in plan else "seq scan"),
                }
            c.execute("RESET ALL")
            res["identical_answers"] = sum(1 for a, b in zip(answers["index_scan"], answers["sequential_scan"])
                                           if [d for _, d in a] == [d for _, d in b])
            i, s = res["index_scan"], res["sequential_scan"]
            res["evaluation_ratio"] = round(s["exact_evaluations_per_query"] / max(i["exact_evaluations_per_query"], 1e-9), 1)
            res["latency_ratio_p50"] = round(s["p50_ms"] / i["p50_ms"], 1)
            res["latency_ratio_p95"] = round(s["p95_ms"] / i["p95_ms"], 1)
            res["index_p95_over_p50"] = round(i["p95_ms"] / i["p50_ms"], 2)
        if uniform_too:
            c.execute("DELETE FROM motion.models WHERE model_id = %s", (copy,))
    print(json.dumps(out))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--queries", type=int, default=100)
    ap.add_argument("--source", default="motions")
    ap.add_argument("--out", default="index", help="results go to bench/results/OUT.json and OUT.md")
    ap.add_argument("--uniform-too", action="store_true",
                    help="also time the index under the active tree with uniform coordinate weights")
    ap.add_argument("--parts", default="", help="also time the new clips as queries of these parts (motion_part_names(),"
                    " or `tracked`: their head and wrists alone, as three tracked points)")
    args = ap.parse_args()
    parts = [p for p in args.parts.split(",") if p]
    out_flag = (("" if args.out == "index" else f" --out {args.out}") + (" --uniform-too" if args.uniform_too else "")
                + (f" --parts {args.parts}" if parts else ""))
    results = {"command": f"python bench/index.py --sizes {args.sizes} --queries {args.queries}{out_flag}",
               "k": K, "runs": [run(int(n), args.queries, args.source, args.uniform_too, parts) for n in args.sizes.split(",")]}
    with psycopg.connect(autocommit=True) as c:
        c.execute("DROP TABLE IF EXISTS bench_library, bench_tracked")
    res = ROOT / "bench" / "results"
    (res / f"{args.out}.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = ["# The GiST index against sequential scans", "",
             f"Command: `{results['command']}`; `ORDER BY features <~> q LIMIT {K}`, one backend.",
             "Library: the real clips (30 fps) but a held-out group (Bandai-2 style `normal`, HDM05 actor `dg`), and",
             "variations of them (motion_variation: time warp, 1% noise, every other one mirrored; label kept);",
             "`fill s` is the time to compute the variations' features. Queries: *new clips* are clips of the held-out",
             "group (half Bandai-2, half HDM05), *library rows* are real clips of the library.", "",
             "| rows | queries | fill s | index build s | index MB | table MB | index p50 / p95 ms | seq p50 / p95 ms | parallel seq p50 / p95 ms | exact evaluations index / seq | index entries | evaluations ratio | p50 latency ratio | identical answers |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        for kind in ["new_clips", "library_rows"] + [f"new_clips_{p}" for p in parts]:
            k = r[kind]
            i, s, p = k["index_scan"], k["sequential_scan"], k["parallel_sequential_scan"]
            lines.append(f"| {r['rows']} | {kind.replace('_', ' ')} | {r['fill_seconds']} | {r['index_build_seconds']} | {r['index_mb']} | {r['table_mb']} | "
                         f"{i['p50_ms']} / {i['p95_ms']} | {s['p50_ms']} / {s['p95_ms']} | {p['p50_ms']} / {p['p95_ms']} | "
                         f"{i['exact_evaluations_per_query']} / {s['exact_evaluations_per_query']} | {i['index_entries_per_query']} | "
                         f"{k['evaluation_ratio']} | {k['latency_ratio_p50']} | {k['identical_answers']} of {k['queries']} |")
    if any("index_scan_uniform_weights" in r["new_clips"] for r in results["runs"]):
        lines += ["", "The same index under the active tree with uniform coordinate weights, timed right after:", "",
                  "| rows | queries | learnt weights p50 / p95 ms | uniform weights p50 / p95 ms | exact evaluations learnt / uniform |",
                  "|---|---|---|---|---|"]
        for r in results["runs"]:
            for kind in ("new_clips", "library_rows"):
                i, u = r[kind]["index_scan"], r[kind]["index_scan_uniform_weights"]
                lines.append(f"| {r['rows']} | {kind.replace('_', ' ')} | {i['p50_ms']} / {i['p95_ms']} | {u['p50_ms']} / {u['p95_ms']} | "
                             f"{i['exact_evaluations_per_query']} / {u['exact_evaluations_per_query']} |")
    if parts:
        lines += ["", "New clips as queries of a part (`motion_part(q, part)`) against the whole-body query, same run:", "",
                  "| rows | part | index p50 / p95 ms | whole body p50 / p95 ms | p50 part / whole body |", "|---|---|---|---|---|"]
        for r in results["runs"]:
            w = r["new_clips"]["index_scan"]
            for p in parts:
                i = r[f"new_clips_{p}"]["index_scan"]
                lines.append(f"| {r['rows']} | {p} | {i['p50_ms']} / {i['p95_ms']} | {w['p50_ms']} / {w['p95_ms']} | "
                             f"{i['p50_ms'] / w['p50_ms']:.2f} |")
    (res / f"{args.out}.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
