#!/usr/bin/env python3
"""What the segments trigger costs on long takes, and how soon statements over them end on a
timeout.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/takes_trigger.py [--timeout-ms 300]

Takes are joined from real clips of the `motions` table (tools/run.sh loads them; generated clips
where it is absent) by pg_motion.join_clips, into a takes table whose segments table has the
README's primary key and foreign key (ON UPDATE CASCADE ON DELETE CASCADE):
- a take of 1,000,000 frames (9.3 hours at 30 fps): its insert, an update of its name (segments
  untouched), a change of its id, a change of its joints, its delete;
- takes of one hour (108,000 frames) inserted with and without the GiST index on the segments
  (the index already holding another hour), three of each, the median;
- with statement_timeout at --timeout-ms, every statement over the million-frame take: the
  trigger's insert, a new frame rate, a new id and a delete, motion_segments, motion_resample and
  motion_variation with real and double precision arrays, each twice; milliseconds from the start
  to the error.
Writes bench/results/takes_trigger.json and .md.
"""

import argparse
import json
import pathlib
import statistics
import sys
import tempfile
import time

import numpy as np
import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
from pg_motion import join_clips, register  # noqa: E402

TAKE_FRAMES = 1_000_000
HOUR_FRAMES = 108_000


def clips(c):
    """Joints of real clips at 30 fps (or generated ones), and the joint names."""
    have = c.execute("SELECT to_regclass('motions') IS NOT NULL").fetchone()[0]
    if not have:
        import load_motions
        import generate_motions
        folder = pathlib.Path(tempfile.mkdtemp(prefix="pgm-trigger-"))
        generate_motions.generate(folder, per_class=10, seed=3)
        load_motions.load(c, [folder], table="bench_trigger_clips", labels=[folder / "labels.tsv"], out=open("/dev/null", "w"))
        table = "bench_trigger_clips"
    else:
        table = "motions"
    rows = c.execute(f"SELECT joints FROM {table} WHERE fps = 30 ORDER BY id", binary=True).fetchall()
    return [r[0] for r in rows], c.execute("SELECT motion_joint_names()").fetchone()[0]


def take_of(joints, names, frames, rng):
    order = rng.permutation(len(joints))
    picked, total = [], 0
    for i in np.resize(order, 100_000):
        picked.append(joints[i])
        total += len(joints[i]) + 10
        if total > frames:
            break
    return join_clips(picked, names)[0][:frames]


def copy_take(c, table, take_id, take):
    with c.cursor() as cur, cur.copy(f"COPY {table} (id, name, fps, joints) FROM STDIN (FORMAT BINARY)") as cp:
        cp.set_types(["int8", "text", "float4", "float4[]"])
        cp.write_row([take_id, "take", 30.0, take])


def timed(c, sql, params=None):
    started = time.monotonic()
    c.execute(sql, params)
    return time.monotonic() - started


def fresh_tables(c, index):
    c.execute("DROP TABLE IF EXISTS bench_trigger_segments, bench_trigger_takes, bench_trigger_source")
    c.execute("CREATE TABLE bench_trigger_takes (id bigint PRIMARY KEY, name text, fps real NOT NULL, joints real[] NOT NULL)")
    c.execute("ALTER TABLE bench_trigger_takes ALTER COLUMN joints SET STORAGE EXTERNAL,"
              " ALTER COLUMN joints SET STATISTICS 0")
    c.execute("CREATE TABLE bench_trigger_segments (take_id bigint NOT NULL REFERENCES bench_trigger_takes"
              " ON UPDATE CASCADE ON DELETE CASCADE, start_frame integer NOT NULL, end_frame integer NOT NULL,"
              " features motion_features NOT NULL, PRIMARY KEY (take_id, start_frame, end_frame))")
    if index:
        c.execute("CREATE INDEX ON bench_trigger_segments USING gist (features)")
    c.execute("CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON bench_trigger_takes FOR EACH ROW"
              " EXECUTE FUNCTION motion_segments_trigger('bench_trigger_segments', 'id', 'joints', 'fps')")
    # The takes to insert wait in a table of their own, so that each insert is timed alone.
    c.execute("CREATE TABLE bench_trigger_source (id bigint, name text, fps real, joints real[])")
    c.execute("ALTER TABLE bench_trigger_source ALTER COLUMN joints SET STORAGE EXTERNAL")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--timeout-ms", type=int, default=300)
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    out = {"command": f"python bench/takes_trigger.py --timeout-ms {args.timeout_ms}"}
    with psycopg.connect(autocommit=True) as c:
        register(c, arrays=True)
        joints, names = clips(c)
        # One long take.
        fresh_tables(c, index=False)
        long = take_of(joints, names, TAKE_FRAMES, rng)
        copy_take(c, "bench_trigger_source", 1, long)
        cost = {}
        cost["insert"] = timed(c, "INSERT INTO bench_trigger_takes SELECT * FROM bench_trigger_source WHERE id = 1")
        cost["segments"] = c.execute("SELECT count(*) FROM bench_trigger_segments").fetchone()[0]
        cost["rename"] = timed(c, "UPDATE bench_trigger_takes SET name = 'renamed' WHERE id = 1")
        cost["id change"] = timed(c, "UPDATE bench_trigger_takes SET id = 2 WHERE id = 1")
        cost["joints change"] = timed(c, "UPDATE bench_trigger_takes SET joints = joints[1:999000] WHERE id = 2")
        cost["delete"] = timed(c, "DELETE FROM bench_trigger_takes WHERE id = 2")
        out["million_frame_take"] = cost
        # Cancellation over the long take (the source row holds it, and a double precision copy).
        c.execute("INSERT INTO bench_trigger_takes SELECT * FROM bench_trigger_source WHERE id = 1")
        c.execute("ALTER TABLE bench_trigger_source ADD COLUMN joints8 double precision[]")
        c.execute("ALTER TABLE bench_trigger_source ALTER COLUMN joints8 SET STORAGE EXTERNAL")
        c.execute("UPDATE bench_trigger_source SET joints8 = joints::double precision[]")
        src = "FROM bench_trigger_source t WHERE t.id = 1"
        cases = {
            "trigger: insert (Postgres stores the array, then the trigger cuts)":
                "INSERT INTO bench_trigger_takes (id, name, fps, joints) SELECT 5, name, fps, joints " + src,
            "trigger: a new frame rate (the take cut anew)": "UPDATE bench_trigger_takes SET fps = 29 WHERE id = 1",
            "trigger: a new id (segments moved)": "UPDATE bench_trigger_takes SET id = 6 WHERE id = 1",
            "trigger: delete": "DELETE FROM bench_trigger_takes WHERE id = 1",
            "motion_segments(real[])": "SELECT count(*) " + src.replace("WHERE", ", motion_segments(t.joints, t.fps) s WHERE"),
            "motion_segments(double precision[])": "SELECT count(*) " + src.replace("WHERE", ", motion_segments(t.joints8, t.fps::float8) s WHERE"),
            "motion_resample(real[])": "SELECT cardinality(motion_resample(t.joints, 30, 29.5)) " + src,
            "motion_resample(double precision[])": "SELECT cardinality(motion_resample(t.joints8, 30, 29.5)) " + src,
            "motion_variation(real[])": "SELECT cardinality(motion_variation(t.joints, 1)) " + src,
            "motion_variation(double precision[])": "SELECT cardinality(motion_variation(t.joints8, 1)) " + src,
        }
        cancel = {}
        c.execute(f"SET statement_timeout = {args.timeout_ms}")
        for what, sql in cases.items():
            runs = []
            for _ in range(2):
                started = time.monotonic()
                try:
                    c.execute(sql)
                    state = "finished"
                except psycopg.Error as e:
                    state = e.sqlstate
                runs.append((state, 1000 * (time.monotonic() - started)))
            cancel[what] = runs
        c.execute("RESET statement_timeout")
        out["cancel"] = cancel
        # One-hour takes, with and without the index.
        hours = {}
        for index in (False, True):
            fresh_tables(c, index)
            for k in range(4):
                copy_take(c, "bench_trigger_source", k, take_of(joints, names, HOUR_FRAMES, rng))
            c.execute("INSERT INTO bench_trigger_takes SELECT * FROM bench_trigger_source WHERE id = 0")
            c.execute("CHECKPOINT")
            hours["with index" if index else "without index"] = [
                timed(c, "INSERT INTO bench_trigger_takes SELECT * FROM bench_trigger_source WHERE id = %s", (k,))
                for k in (1, 2, 3)]
        out["one_hour_takes"] = hours
        c.execute("DROP TABLE IF EXISTS bench_trigger_segments, bench_trigger_takes, bench_trigger_source,"
                  " bench_trigger_clips")
    without, with_index = statistics.median(hours["without index"]), statistics.median(hours["with index"])
    lines = ["# The segments trigger on long takes", "",
             f"`.venv/bin/python bench/takes_trigger.py --timeout-ms {args.timeout_ms}`, one backend; takes"
             " joined from the real clips at 30 fps; segments table with the README's primary and foreign keys.", "",
             f"## A take of {TAKE_FRAMES:,} frames ({cost['segments']:,} segments at the default ladder, no GiST index)", "",
             "| statement | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.4f} |" for k, v in cost.items() if k != "segments"]
    lines += ["", f"## One-hour takes ({HOUR_FRAMES:,} frames), three inserts each, the median", "",
              "| segments table | seconds | frames/s |", "|---|---|---|",
              f"| without the GiST index | {without:.2f} | {HOUR_FRAMES / without:,.0f} |",
              f"| with the GiST index (holding another hour) | {with_index:.2f} | {HOUR_FRAMES / with_index:,.0f} |",
              "", f"With the index: {with_index / without:.2f} times the time without.", "",
              f"## statement_timeout {args.timeout_ms} ms over the take of {TAKE_FRAMES:,} frames", "",
              "Each statement twice (the first may read the take from disk); milliseconds from its start to its error.", "",
              "| statement | SQLSTATE | ms, first | ms, second |", "|---|---|---|---|"]
    lines += [f"| {k} | {r[0][0]} | {r[0][1]:.0f} | {r[1][1]:.0f} |" for k, r in cancel.items()]
    results = ROOT / "bench" / "results"
    (results / "takes_trigger.json").write_text(json.dumps(out, indent=2) + "\n")
    (results / "takes_trigger.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
