#!/usr/bin/env python3
"""Where the index's slow queries go: every new-clip query through the GiST index at one library
size, one at a time, with what each one cost.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/index_tail.py [--rows 1000000] [--queries 200] [--repeat 1] [--by-inserts-too]
        [--part legs] [--density 5] [--out index_tail_1m]

The library is bench/index.py's (the real clips but the held-out group, and variations of them);
the queries are clips of the held-out group (Bandai-2 style `normal`, HDM05 actor `dg`): neither
they nor variations of them are in the library. For each query, on one backend, warm: its
latency through the index (timed apart from the rest, every query in turn back to back; with
--repeat N, its median over N such rounds), the index entries whose bound was computed and the
exact `<~>` evaluations (motion_similarity_counters()), the shared buffers the scan touched
(EXPLAIN (ANALYZE, BUFFERS)), the tenth answer's score (the radius the scan must prove), and the
query's class and source. Writes bench/results/OUT.json and OUT.md: the percentiles, of all
queries and of each source's, the slowest queries, the work by class and by the tenth score, and
how latency follows the entries bounded. With --by-inserts-too the same queries run first through
the index built by inserts (buffering = on: through penalty and picksplit, as Postgres builds a
class without sort support), then through the sorted build, side by side. With --part NAME the
queries are of that part of the body (`motion_part(q, NAME)`), and the same clips as whole-body
queries are timed in the same rounds, alternating with them, for the part's p50 over the whole
body's.
"""

import argparse
import json
import pathlib
import statistics
import sys
import time

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
import index  # noqa: E402  (the library and the held-out group are index.py's)


def queries_of(c, source, n):
    """Up to `n` held-out clips, half from each source, in a fixed order."""
    half = n - n // 2
    return c.execute(
        f"(SELECT id, label, 'Bandai-2' FROM {source} WHERE {index.HELD_OUT} AND meta ? 'style' ORDER BY md5(id::text) LIMIT %s)"
        f" UNION ALL (SELECT id, label, 'HDM05' FROM {source} WHERE {index.HELD_OUT} AND meta ? 'actor'"
        " ORDER BY md5(id::text) LIMIT %s)", (half, n // 2)).fetchall()


def work(c, sql, qid):
    """What one query through the index costs: its counters and buffers (untimed)."""
    before = index.counters(c)
    rows = c.execute(sql, (qid,)).fetchall()
    after = index.counters(c)
    plan = c.execute("EXPLAIN (ANALYZE, BUFFERS, FORMAT JSON) " + sql, (qid,)).fetchone()[0][0]["Plan"]

    def buffers(node):
        return node.get("Shared Hit Blocks", 0) + node.get("Shared Read Blocks", 0)

    def find(node):
        if node.get("Index Name") == "bench_library_features":
            return node
        return next((f for f in map(find, node.get("Plans", [])) if f), None)

    scan = find(plan)
    return {"evaluations": after[0] - before[0], "entries": after[1] - before[1],
            "index_buffers": buffers(scan), "tenth_score": rows[-1][1] if rows else None}


def latency(c, sql, qid):
    """Milliseconds one query through the index takes, nothing else run in between."""
    start = time.perf_counter()
    c.execute(sql, (qid,)).fetchall()
    return (time.perf_counter() - start) * 1e3


# Margins above the tenth answer's score within which `--density` counts rows.
MARGINS = (0.02, 0.05, 0.1, 0.2)


def query_value(source, part, param="%s"):
    """The query value of the held-out clip whose id is `param`: of the whole body, or of `part`."""
    q = f"(SELECT features FROM {source} WHERE id = {param})"
    return f"motion_part({q}, '{part}')" if part else q


def query_sql(source, part):
    """The top-ten statement of a held-out clip (its id the one parameter)."""
    return f"SELECT id, features <~> {query_value(source, part)} AS d FROM bench_library ORDER BY d LIMIT 10"


def crowd(c, source, part, per, n):
    """How crowded the neighbourhood of the `n` slowest and the `n` median queries is: for each, the
    rows (by a sequential scan) whose score lies within each of MARGINS of its tenth answer's. Every
    exact index must tell those rows from the answers, so what an index scan bounds can shrink
    towards these counts, not below them."""
    by_ms = sorted(per, key=lambda p: p["ms"])
    middle = len(by_ms) // 2
    chosen = by_ms[-n:] + by_ms[max(0, middle - n // 2):middle - n // 2 + n]
    c.execute("SET enable_indexscan = off")
    c.execute("SET enable_bitmapscan = off")
    try:
        for p in chosen:
            counts = ", ".join(f"count(*) FILTER (WHERE d < %(tenth)s + {m})" for m in MARGINS)
            q = query_value(source, part, "%(q)s")
            row = c.execute(f"SELECT {counts} FROM (SELECT features <~> {q} AS d FROM bench_library) s",
                            {"q": p["query"], "tenth": p["tenth_score"]}).fetchone()
            p["within"] = dict(zip(map(str, MARGINS), row))
    finally:
        c.execute("RESET enable_indexscan")
        c.execute("RESET enable_bitmapscan")


def summary(values):
    return {"p50": index.percentile(values, 50), "p95": index.percentile(values, 95), "max": max(values)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=1000000)
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--source", default="motions")
    ap.add_argument("--out", default="index_tail_1m")
    ap.add_argument("--repeat", type=int, default=1, help="rounds of every query; each query's median counts")
    ap.add_argument("--keep", action="store_true", help="reuse bench_library and its index if they hold --rows rows")
    ap.add_argument("--density", type=int, default=0, metavar="N",
                    help="for the N slowest queries and the N nearest the median latency, count by a sequential"
                         " scan the rows whose score lies within 0.02, 0.05, 0.1 and 0.2 of the tenth answer's")
    ap.add_argument("--part", default=None, help="queries of this part of the body (motion_part_names()), beside the"
                    " same clips as whole-body queries in the same rounds")
    ap.add_argument("--by-inserts-too", action="store_true",
                    help="also build the index by inserts (WITH (buffering = on)) and run the same queries through it first")
    args = ap.parse_args()
    with psycopg.connect(autocommit=True, prepare_threshold=None) as c:
        have = c.execute("SELECT to_regclass('bench_library') IS NOT NULL AND to_regclass('bench_library_features') IS NOT NULL"
                         ).fetchone()[0]
        fresh = not (args.keep and have and c.execute("SELECT count(*) FROM bench_library").fetchone()[0] == args.rows)
        rows, fill = index.build(args.rows, args.source) if fresh else (args.rows, None)
        sql, whole_sql = query_sql(args.source, args.part), query_sql(args.source, None)
        c.execute("SET max_parallel_workers_per_gather = 0")
        qs = queries_of(c, args.source, args.queries)
        # The index built by inserts first (when asked), then the sorted build the tables keep.
        builds = (["inserts"] if args.by_inserts_too else []) + ["sorted"]
        runs = {}
        for how in builds:
            build = None
            if fresh or how == "inserts" or args.by_inserts_too:
                c.execute("DROP INDEX IF EXISTS bench_library_features")
                start = time.monotonic()
                c.execute("CREATE INDEX bench_library_features ON bench_library USING gist (features)"
                          + (" WITH (buffering = on)" if how == "inserts" else ""))
                build = time.monotonic() - start
            per = [dict(work(c, sql, qid), query=qid, label=label, source=source) for qid, label, source in qs]
            whole = ([dict(work(c, whole_sql, qid), query=qid, label=label, source=source) for qid, label, source in qs]
                     if args.part else [])
            # Then the latencies, every query in turn back to back, --repeat rounds (the pass above
            # warmed the caches); each query's median counts. With --part, each round times the part's
            # queries and the whole body's, which goes first alternating from round to round.
            rounds, whole_rounds = [], []
            for r in range(args.repeat):
                if whole and r % 2 == 0:
                    whole_rounds.append([latency(c, whole_sql, qid) for qid, _, _ in qs])
                rounds.append([latency(c, sql, qid) for qid, _, _ in qs])
                if whole and r % 2 == 1:
                    whole_rounds.append([latency(c, whole_sql, qid) for qid, _, _ in qs])
            for group, group_rounds in ((per, rounds), (whole, whole_rounds)):
                for k, p in enumerate(group):
                    p["ms"] = statistics.median(rd[k] for rd in group_rounds)
            if how == "sorted" and args.density:
                crowd(c, args.source, args.part, per, args.density)
            runs[how] = {"index_build_seconds": build,
                         "index_mb": c.execute("SELECT pg_relation_size('bench_library_features')").fetchone()[0] / 2**20,
                         "per": per, "whole": whole}
    build, index_mb, per = runs["sorted"]["index_build_seconds"], runs["sorted"]["index_mb"], runs["sorted"]["per"]
    ms = [p["ms"] for p in per]
    command = (f"python bench/index_tail.py --rows {args.rows} --queries {args.queries}"
               + (f" --source {args.source}" if args.source != "motions" else "")
               + (" --keep" if args.keep else "")
               + (" --by-inserts-too" if args.by_inserts_too else "")
               + (f" --part {args.part}" if args.part else "")
               + (f" --density {args.density}" if args.density else "")
               + (f" --repeat {args.repeat}" if args.repeat > 1 else "") + f" --out {args.out}")
    by_source = {}
    for p in per:
        by_source.setdefault(p["source"], []).append(p)
    out = {"command": command,
           "rows": rows, "fill_seconds": fill, "index_build_seconds": build, "index_mb": round(index_mb, 1),
           "queries": len(per), "latency_ms": summary(ms), "entries": summary([p["entries"] for p in per]),
           "by_source": {s: {"queries": len(g), "latency_ms": summary([p["ms"] for p in g]),
                             "entries": summary([p["entries"] for p in g])} for s, g in sorted(by_source.items())},
           "per_query": per}
    whole = runs["sorted"]["whole"]
    if whole:
        out["part"] = args.part
        out["whole_body"] = {"latency_ms": summary([p["ms"] for p in whole]),
                             "entries": summary([p["entries"] for p in whole]),
                             "by_source": {s: {"latency_ms": summary([p["ms"] for p in whole if p["source"] == s]),
                                               "entries": summary([p["entries"] for p in whole if p["source"] == s])}
                                           for s in sorted(by_source)},
                             "per_query": whole}
    if "inserts" in runs:
        r = runs["inserts"]
        out["by_inserts"] = {"index_build_seconds": r["index_build_seconds"], "index_mb": round(r["index_mb"], 1),
                             "latency_ms": summary([p["ms"] for p in r["per"]]),
                             "entries": summary([p["entries"] for p in r["per"]]), "per_query": r["per"]}
    (ROOT / "bench" / "results" / f"{args.out}.json").write_text(json.dumps(out, indent=1) + "\n")

    p50 = out["latency_ms"]["p50"]
    slow = [p for p in per if p["ms"] > 3 * p50]
    asked = f"`ORDER BY features <~> motion_part(q, '{args.part}') LIMIT 10`" if args.part else "`ORDER BY features <~> q LIMIT 10`"
    lines = [f"# Where the index's slow queries go ({rows:,} rows" + (f", queries of the {args.part}" if args.part else "") + ")", "",
             f"Command: `{out['command']}` (library and held-out group as `bench/index.py`'s; one backend, warm,"
             f" {asked} through the GiST index, every query a new clip).", "",
             f"Index {index_mb:,.0f} MB" + (f", built in {build:.1f} s" if build else "") + f". {len(per)} queries:"
             f" p50 {p50:.2f} ms, p95 {out['latency_ms']['p95']:.2f} ms, max {out['latency_ms']['max']:.1f} ms"
             f" (p95 / p50 {out['latency_ms']['p95'] / p50:.1f}); index entries bounded p50"
             f" {out['entries']['p50']:,.0f}, p95 {out['entries']['p95']:,.0f}.", ""]
    if whole:
        w = out["whole_body"]
        lines += [f"## The {args.part} against the whole body (the same clips, the same rounds)", "",
                  "| queries | p50 ms | p95 ms | entries p50 | entries p95 |", "|---|---|---|---|---|"]
        rows_of = [(f"{args.part}, all", out), ("whole body, all", w)]
        for s in sorted(by_source):
            rows_of += [(f"{args.part}, {s}", out["by_source"][s]), (f"whole body, {s}", w["by_source"][s])]
        for name, r in rows_of:
            lat, ent = r["latency_ms"], r["entries"]
            lines.append(f"| {name} | {lat['p50']:.2f} | {lat['p95']:.2f} | {ent['p50']:,.0f} | {ent['p95']:,.0f} |")
        lines += ["", f"p50 of the {args.part} over the whole body's: {p50 / w['latency_ms']['p50']:.2f}"
                  + "".join(f"; {s} alone {out['by_source'][s]['latency_ms']['p50'] / w['by_source'][s]['latency_ms']['p50']:.2f}"
                            for s in sorted(by_source)) + ".", ""]
    if "by_inserts" in out:
        lines += ["## The sorted build against a build by inserts (same run, same queries)", "",
                  "| build | index MB | build s | p50 ms | p95 ms | p95 / p50 | entries p50 | entries p95 |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, r in (("by inserts (`WITH (buffering = on)`)", out["by_inserts"]), ("sorted (`CREATE INDEX`)", out)):
            lat, ent = r["latency_ms"], r["entries"]
            lines.append(f"| {name} | {r['index_mb']:,.0f} | {r['index_build_seconds']:.1f} | {lat['p50']:.2f} |"
                         f" {lat['p95']:.2f} | {lat['p95'] / lat['p50']:.1f} | {ent['p50']:,.0f} | {ent['p95']:,.0f} |")
        lines.append("")
    lines += ["## By source", "",
              "The queries of each source alone: the percentiles of the mix above also measure how the two"
              " sources' medians differ.", "",
              "| source | queries | p50 ms | p95 ms | p95 / p50 | entries p50 | entries p95 |", "|---|---|---|---|---|---|---|"]
    for name, r in out["by_source"].items():
        lat, ent = r["latency_ms"], r["entries"]
        lines.append(f"| {name} | {r['queries']} | {lat['p50']:.2f} | {lat['p95']:.2f} | {lat['p95'] / lat['p50']:.1f} |"
                     f" {ent['p50']:,.0f} | {ent['p95']:,.0f} |")
    lines.append("")
    lines += [f"## How latency follows the work ({len(slow)} queries over 3 x p50)", "",
             f"Pearson correlation over the queries: latency and entries bounded"
             f" {statistics.correlation(ms, [p['entries'] for p in per]):.3f}, latency and index buffers"
             f" {statistics.correlation(ms, [p['index_buffers'] for p in per]):.3f}, latency and the tenth answer's score"
             f" {statistics.correlation(ms, [p['tenth_score'] for p in per]):.3f}; microseconds per entry bounded"
             f" (median over the queries) {statistics.median(p['ms'] * 1e3 / max(p['entries'], 1) for p in per):.2f}.", "",
             "| the tenth answer's score | queries | p50 ms | p95 ms | entries p50 |", "|---|---|---|---|---|"]
    edges = [0, 0.2, 0.3, 0.4, 0.5, 1.0, 3.0]
    for lo, hi in zip(edges, edges[1:]):
        group = [p for p in per if lo <= p["tenth_score"] < hi]
        if group:
            g = [p["ms"] for p in group]
            lines.append(f"| {lo} to {hi} | {len(group)} | {index.percentile(g, 50):.2f} | {index.percentile(g, 95):.2f} |"
                         f" {index.percentile([p['entries'] for p in group], 50):,.0f} |")
    lines += ["", "## By source and class", "", "| source | class | queries | p50 ms | max ms | entries p50 | tenth score p50 |",
              "|---|---|---|---|---|---|---|"]
    for key in sorted({(p["source"], p["label"]) for p in per}):
        group = [p for p in per if (p["source"], p["label"]) == key]
        g = [p["ms"] for p in group]
        lines.append(f"| {key[0]} | {key[1]} | {len(group)} | {index.percentile(g, 50):.2f} | {max(g):.1f} |"
                     f" {index.percentile([p['entries'] for p in group], 50):,.0f} |"
                     f" {index.percentile([p['tenth_score'] for p in group], 50):.3f} |")
    lines += ["", "## The slowest ten", "", "| query | source | class | ms | entries | exact evaluations | index buffers | tenth score |",
              "|---|---|---|---|---|---|---|---|"]
    for p in sorted(per, key=lambda p: -p["ms"])[:10]:
        lines.append(f"| {p['query']} | {p['source']} | {p['label']} | {p['ms']:.1f} | {p['entries']:,} | {p['evaluations']} |"
                     f" {p['index_buffers']:,} | {p['tenth_score']:.3f} |")
    crowded = [p for p in per if "within" in p]
    if crowded:
        lines += ["", "## How crowded the slow and the median queries' neighbourhoods are", "",
                  "Rows of the library (a sequential scan) whose score lies within a margin of the query's tenth answer:"
                  " an exact index must tell each of them from the answers, so the entries a scan bounds can shrink"
                  " towards these counts, not below them.", "",
                  "| query | source | class | ms | entries | tenth score | "
                  + " | ".join(f"rows within {m}" for m in MARGINS) + " |", "|---|---|---|---|---|---|" + "---|" * len(MARGINS)]
        for p in sorted(crowded, key=lambda p: -p["ms"]):
            lines.append(f"| {p['query']} | {p['source']} | {p['label']} | {p['ms']:.1f} | {p['entries']:,} |"
                         f" {p['tenth_score']:.3f} | " + " | ".join(f"{p['within'][str(m)]:,}" for m in MARGINS) + " |")
    (ROOT / "bench" / "results" / f"{args.out}.md").write_text("\n".join(lines) + "\n")
    print(f"wrote bench/results/{args.out}.md")


if __name__ == "__main__":
    main()
