#!/usr/bin/env python3
"""Searching ten hours of takes: segmenting speed, storage, index build, and motion_search latency
through the index on one backend.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/takes_scale.py [--hours 10] [--queries 40] [--repeat 3] [--reuse] [--census N] [--out takes_scale]

The takes are the real clips of the `motions` table but a held-out group (Bandai-2 style `normal`,
HDM05 actor `dg`), joined as bench/takes.py joins them (20 clips a take, each take one performer's:
an HDM05 actor's or a Bandai-2 style's clips; `performers_takes`), and then documented
variations of those takes (motion_variation: time warp, 1% noise, every other one mirrored) until
the takes last `--hours`. The queries are clips of the held-out group, half from each source. The
takes are cut by the segments trigger into a table without an index (timed: segmenting and
inserting), then the GiST index is built (timed), then each query runs motion_search with k = 10
(timed, and its exact <~> evaluations counted). Segmenting alone is timed again as
`SELECT count(*) FROM takes, motion_segments(...)`, on one backend and on two at once (one a
core). Writes bench/results/takes_scale.json and takes_scale.md (or `--out`'s name).
"""

import argparse
import json
import pathlib
import random
import statistics
import threading
import time

from takes import FPS, PERFORMER, connect, performers_takes
from pg_motion.takes import join_clips

ROOT = pathlib.Path(__file__).resolve().parent.parent
HELD_OUT = "coalesce(meta->>'style' = 'normal' OR meta->>'actor' = 'dg', false)"


def percentile(values, p):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(p / 100 * (len(values) - 1))))]


def segmenting_rate(table, ids, backends):
    """Frames a second that motion_segments cuts, over the takes `ids` of `table`, split over
    `backends` (their frames are counted before the clock starts)."""
    parts = [ids[i::backends] for i in range(backends)]
    with connect() as c:
        frames = c.execute(f"SELECT sum(array_length(joints, 1)) FROM {table} WHERE id = ANY(%s)", (ids,)).fetchone()[0]

    def work(k):
        with connect() as c:
            c.execute(f"SELECT count(*) FROM {table} t, motion_segments(t.joints, t.fps) WHERE t.id = ANY(%s)",
                      (parts[k],))

    started = time.perf_counter()
    threads = [threading.Thread(target=work, args=(k,)) for k in range(backends)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    return frames / (time.perf_counter() - started)


def build(c, args, rng):
    """Makes the takes, cuts them through the trigger and builds the index; returns the figures."""
    names = c.execute("SELECT motion_joint_names()").fetchone()[0]
    c.execute("DROP TABLE IF EXISTS bench_scale_segments, bench_scale_takes, bench_scale_source")
    c.execute("CREATE TABLE bench_scale_source (id bigserial PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
    c.execute("ALTER TABLE bench_scale_source ALTER COLUMN joints SET STORAGE EXTERNAL")
    rows = [dict(zip(("id", "label", "group", "joints"), r)) for r in c.execute(
        f"SELECT id, label, {PERFORMER}, joints FROM motions WHERE NOT {HELD_OUT} ORDER BY id", binary=True)]
    if not rows:
        raise SystemExit("the motions table is empty: run tools/run.sh first")
    # The base takes, each one performer's session; then variations of them until the hours are
    # reached, cut to whole takes.
    for take in performers_takes(rows, rng):
        joints, _ = join_clips([r["joints"] for r in take], names)
        c.execute("INSERT INTO bench_scale_source (fps, joints) VALUES (%s, %b)", (FPS, joints))
    base_takes, base = c.execute("SELECT count(*), sum(array_length(joints, 1)) FROM bench_scale_source").fetchone()
    want = int(args.hours * 3600 * FPS)
    for variant in range(1, -(-want // base)):
        c.execute("INSERT INTO bench_scale_source (fps, joints) SELECT fps, motion_variation(joints, id * 7919 + %s, %s)"
                  " FROM bench_scale_source WHERE id <= %s", (variant, variant % 2 == 0, base_takes))
    c.execute("DELETE FROM bench_scale_source WHERE id IN (SELECT id FROM (SELECT id, sum(array_length(joints, 1))"
              " OVER (ORDER BY id) AS upto FROM bench_scale_source) s WHERE upto > %s)", (want,))
    takes, frames = c.execute("SELECT count(*), sum(array_length(joints, 1)) FROM bench_scale_source").fetchone()
    ids = [r[0] for r in c.execute("SELECT id FROM bench_scale_source ORDER BY id")]
    print(f"{takes} takes, {frames} frames ({frames / FPS / 3600:.2f} h; {base} frames before variations)", flush=True)

    rate_one = segmenting_rate("bench_scale_source", ids, 1)
    rate_two = segmenting_rate("bench_scale_source", ids, 2)
    print(f"segmenting: {rate_one:.0f} frames/s on one backend, {rate_two:.0f} on two", flush=True)

    # The takes table as a user keeps it: the trigger cuts every take on its way in.
    c.execute("CREATE TABLE bench_scale_takes (id bigint PRIMARY KEY, fps real NOT NULL, joints real[] NOT NULL)")
    c.execute("ALTER TABLE bench_scale_takes ALTER COLUMN joints SET STORAGE EXTERNAL")
    c.execute("CREATE TABLE bench_scale_segments (take_id bigint NOT NULL REFERENCES bench_scale_takes ON DELETE CASCADE,"
              " start_frame integer NOT NULL, end_frame integer NOT NULL, features motion_features NOT NULL)")
    c.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON bench_scale_takes FOR EACH ROW"
              " EXECUTE FUNCTION motion_segments_trigger('bench_scale_segments', 'id', 'joints', 'fps')")
    started = time.perf_counter()
    c.execute("INSERT INTO bench_scale_takes SELECT id, fps, joints FROM bench_scale_source")
    insert_seconds = time.perf_counter() - started
    c.execute("DROP TABLE bench_scale_source")
    c.execute("VACUUM ANALYZE bench_scale_segments")
    started = time.perf_counter()
    c.execute("CREATE INDEX bench_scale_segments_features ON bench_scale_segments USING gist (features)")
    index_seconds = time.perf_counter() - started
    segments = c.execute("SELECT count(*) FROM bench_scale_segments").fetchone()[0]
    table_bytes = c.execute("SELECT pg_table_size('bench_scale_segments')").fetchone()[0]
    index_bytes = c.execute("SELECT pg_relation_size('bench_scale_segments_features')").fetchone()[0]
    print(f"{segments} segments, table {table_bytes / 2**20:.0f} MB, index {index_bytes / 2**20:.0f} MB,"
          f" index built in {index_seconds:.0f} s", flush=True)
    return takes, frames, segments, rate_one, rate_two, insert_seconds, index_seconds, table_bytes, index_bytes


def run_queries(c, args):
    """Times motion_search for clips of the held-out group (each query's median over
    `--repeat` rounds of every query) and counts its exact evaluations and index entries bounded."""
    held = c.execute(f"SELECT id, meta->>'folder' FROM motions WHERE {HELD_OUT}"
                     " ORDER BY meta->>'folder', meta->>'file'").fetchall()
    by_source = {}
    for i, source in held:
        by_source.setdefault(source, []).append(i)
    queries = [q for v in by_source.values() for q in random.Random(3).sample(v, min(len(v), args.queries // 2))]
    times = {q: [] for q in queries}
    evaluations, entries, hits, tenth = {}, {}, {}, {}
    counters = "SELECT evaluations, index_entries FROM motion_similarity_counters()"
    c.execute("SELECT motion_search('bench_scale_segments', (SELECT features FROM motions WHERE id = %s))", (queries[0],))
    for _ in range(args.repeat):
        for q in queries:
            before = c.execute(counters).fetchone()
            started = time.perf_counter()
            found = c.execute("SELECT * FROM motion_search('bench_scale_segments', (SELECT features FROM motions WHERE id = %s))",
                              (q,)).fetchall()
            times[q].append(time.perf_counter() - started)
            after = c.execute(counters).fetchone()
            evaluations[q], entries[q] = after[0] - before[0], after[1] - before[1]
            hits[q] = len(found)
            tenth[q] = found[-1][3] if found else None
    latencies = [statistics.median(times[q]) for q in queries]
    return (queries, latencies, [evaluations[q] for q in queries], [entries[q] for q in queries],
            [hits[q] for q in queries], [tenth[q] for q in queries])


def census(c, per_query, n):
    """For the `n` slowest queries and the `n` nearest the median latency, by a sequential scan: the
    windows of a length motion_search considers (half to twice the query's duration), those the
    tree accepts (motion_similar) and those scoring below the tenth hit; and the index's leaf
    pages holding such windows, those whose such windows the tree all rejects, and the entries on
    the rest. An exact search must bound every window whose bound lies below the tenth hit's
    score; a window the tree rejects scores its rejection's penalty more, so the rejected share
    tells how many of them a bound that knew the tree's decision could raise."""
    by_ms = sorted(per_query, key=lambda r: r["ms"])
    middle = len(by_ms) // 2
    chosen = by_ms[-n:][::-1] + by_ms[max(0, middle - n // 2):middle - n // 2 + n]
    # Which leaf page of the index holds each window (pageinspect, a superuser's), to count the
    # pages whose windows of a fitting length the tree all rejects: those a bound one level up
    # could spare if it knew the tree's decision as a leaf's does.
    c.execute("CREATE EXTENSION IF NOT EXISTS pageinspect")
    c.execute("CREATE TEMP TABLE leaf_items AS SELECT blk, (gist_page_items_bytea(p)).ctid AS c"
              " FROM (SELECT blk, get_raw_page('bench_scale_segments_features', blk) AS p FROM generate_series(1,"
              " (pg_relation_size('bench_scale_segments_features') / current_setting('block_size')::int)::int - 1) blk) x"
              " WHERE 'leaf' = ANY ((gist_page_opaque_info(p)).flags)")
    c.execute("SET enable_indexscan = off")
    c.execute("SET enable_bitmapscan = off")
    try:
        for r in chosen:
            row = c.execute(
                "WITH q AS (SELECT features AS f, motion_frame_count(features)::float8 / motion_fps(features) AS seconds"
                " FROM motions WHERE id = %(q)s),"
                " s AS (SELECT s.ctid AS c, s.features <~> q.f AS d, motion_similar(s.features, q.f) AS tree_accepts,"
                " (s.end_frame - s.start_frame)::float8 / motion_fps(s.features) BETWEEN q.seconds / 2 AND q.seconds * 2 AS fits"
                " FROM bench_scale_segments s, q),"
                " pages AS (SELECT blk, count(*) AS items, count(*) FILTER (WHERE fits) AS fitting,"
                " count(*) FILTER (WHERE fits AND tree_accepts) AS accepted FROM leaf_items JOIN s USING (c) GROUP BY blk)"
                " SELECT (SELECT count(*) FILTER (WHERE fits) FROM s), (SELECT count(*) FILTER (WHERE fits AND tree_accepts) FROM s),"
                " (SELECT count(*) FILTER (WHERE fits AND d < %(tenth)s) FROM s),"
                " count(*) FILTER (WHERE fitting > 0), count(*) FILTER (WHERE fitting > 0 AND accepted = 0),"
                " coalesce(sum(items) FILTER (WHERE accepted > 0), 0)::int8 FROM pages",
                {"q": r["query"], "tenth": r["tenth_score"]}).fetchone()
            r["census"] = dict(zip(("fitting", "accepted", "below_tenth", "leaf_pages_fitting", "leaf_pages_all_rejected",
                                    "items_in_pages_with_accepted"), row))
    finally:
        c.execute("RESET enable_indexscan")
        c.execute("RESET enable_bitmapscan")
        c.execute("DROP TABLE IF EXISTS leaf_items")
    return chosen


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", type=float, default=10.0)
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3, help="rounds of every query; each query's median counts")
    ap.add_argument("--reuse", action="store_true",
                    help="keep the tables and build figures of the last run (takes_scale.json); time segmenting and the queries again")
    ap.add_argument("--out", default="takes_scale", help="write bench/results/OUT.json and OUT.md")
    ap.add_argument("--census", type=int, default=0, metavar="N",
                    help="for the N slowest queries and the N nearest the median, count by a sequential scan the"
                         " windows of a fitting length, those the tree accepts and those below the tenth hit, and"
                         " the index's leaf pages whose such windows the tree all rejects (installs pageinspect"
                         " in the database if it is missing, and leaves it there)")
    args = ap.parse_args()
    rng = random.Random(11)
    out = ROOT / "bench" / "results"
    with connect() as c:
        if args.reuse:
            last = json.loads((out / "takes_scale.json").read_text())
            takes, frames, segments = last["takes"], last["frames"], last["segments"]
            ids = [r[0] for r in c.execute("SELECT id FROM bench_scale_takes ORDER BY id")]
            rate_one = segmenting_rate("bench_scale_takes", ids, 1)
            rate_two = segmenting_rate("bench_scale_takes", ids, 2)
            insert_seconds, index_seconds = last["trigger_seconds"], last["index_build_seconds"]
            table_bytes, index_bytes = last["table_bytes"], last["index_bytes"]
            assert c.execute("SELECT count(*) FROM bench_scale_segments").fetchone()[0] == segments
        else:
            (takes, frames, segments, rate_one, rate_two, insert_seconds, index_seconds, table_bytes,
             index_bytes) = build(c, args, rng)
        queries, latencies, evaluations, entries, hits, tenth = run_queries(c, args)
        labels = dict(c.execute("SELECT id, label FROM motions WHERE id = ANY(%s)", (queries,)).fetchall())
        per_query = [{"query": q, "label": labels[q], "ms": 1000 * t, "evaluations": e, "index_entries": n,
                      "tenth_score": s}
                     for q, t, e, n, s in zip(queries, latencies, evaluations, entries, tenth)]
        counted = census(c, per_query, args.census) if args.census else []
    result = {
        "takes": takes, "frames": frames, "hours": frames / FPS / 3600, "segments": segments,
        "segmenting_frames_per_second_one_backend": rate_one, "segmenting_frames_per_second_two_backends": rate_two,
        "trigger_seconds": insert_seconds, "trigger_frames_per_second": frames / insert_seconds,
        "index_build_seconds": index_seconds, "table_bytes": table_bytes, "index_bytes": index_bytes,
        "queries": len(queries), "p50_ms": 1000 * statistics.median(latencies), "p95_ms": 1000 * percentile(latencies, 95),
        "evaluations_mean": statistics.mean(evaluations), "index_entries_mean": statistics.mean(entries),
        "hits_mean": statistics.mean(hits), "repeat": args.repeat,
        "per_query": per_query,
    }
    slowest = sorted(result["per_query"], key=lambda r: -r["ms"])[:5]
    (out / f"{args.out}.json").write_text(json.dumps(result, indent=1) + "\n")
    command = (f"bench/takes_scale.py --hours {args.hours:g} --queries {args.queries} --repeat {args.repeat}"
               + (" --reuse" if args.reuse else "") + (f" --census {args.census}" if args.census else "")
               + (f" --out {args.out}" if args.out != "takes_scale" else ""))
    md = f"""# Ten hours of takes (`{command}`)

| measure | value |
|---|---|
| takes / frames | {takes} / {frames:,} ({result['hours']:.2f} h at 30 fps) |
| segments | {segments:,} |
| segmenting (`motion_segments`), one backend | {rate_one:,.0f} frames/s |
| segmenting, two backends at once (one take each) | {rate_two:,.0f} frames/s |
| takes into the takes table, cut by the trigger into the segments table (no index yet) | {insert_seconds:.0f} s, {result['trigger_frames_per_second']:,.0f} frames/s |
| GiST index build | {index_seconds:.0f} s |
| table / index / both | {table_bytes / 2**20:,.0f} MiB / {index_bytes / 2**20:,.0f} MiB / {(table_bytes + index_bytes) / 2**30:.2f} GiB ({(table_bytes + index_bytes) / 1e9:.2f} x 10^9 bytes) |
| motion_search k = 10, p50 / p95 (each query's median of {args.repeat}) | {result['p50_ms']:.0f} ms / {result['p95_ms']:.0f} ms ({len(queries)} queries; {result['p95_ms'] / result['p50_ms']:.1f} times) |
| exact `<~>` evaluations per query (mean) | {result['evaluations_mean']:,.0f} of {segments:,} segments |
| index entries bounded per query (mean) | {result['index_entries_mean']:,.0f} |
| hits per query (mean) | {result['hits_mean']:.1f} |

The slowest queries (each query's time, exact evaluations, index entries and tenth hit's score are
in the JSON):

| query | class | ms | exact evaluations | index entries | tenth hit's score |
|---|---|---|---|---|---|
""" + "".join(f"| {r['query']} | {r['label']} | {r['ms']:.0f} | {r['evaluations']:,} | {r['index_entries']:,} | {r['tenth_score']:.3f} |\n"
              for r in slowest)
    if counted:
        md += (f"\nWhat the tree decides, for the {args.census} slowest queries and the {args.census} nearest the median"
               " (by a sequential scan; windows of a length the search considers, half to twice the query's; the tree's"
               " decision is motion_similar's):\n\n"
               "| query | class | ms | index entries | windows of a fitting length | the tree accepts | rejects |"
               " below the tenth hit | leaf pages with such windows | of which the tree rejects all | entries on the others |\n"
               "|---|---|---|---|---|---|---|---|---|---|---|\n")
        md += "".join(f"| {r['query']} | {r['label']} | {r['ms']:.0f} | {r['index_entries']:,} | {k['fitting']:,} |"
                      f" {k['accepted']:,} | {k['fitting'] - k['accepted']:,} ({1 - k['accepted'] / max(k['fitting'], 1):.0%}) |"
                      f" {k['below_tenth']:,} | {k['leaf_pages_fitting']:,} | {k['leaf_pages_all_rejected']:,} |"
                      f" {k['items_in_pages_with_accepted']:,} |\n"
                      for r, k in ((r, r["census"]) for r in counted))
    (out / f"{args.out}.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
