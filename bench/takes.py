#!/usr/bin/env python3
"""Subsequence search in long takes, evaluated on the development data: mAP at temporal IoU 0.5,
recall at k, and latency of motion_search, with queries from other performers or styles than the
takes'.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/takes.py [--ladder shortest,longest,step,hop] [--out takes]

The takes are made from the real clips of the `motions` table (tools/run.sh loads them, 30 fps):
- HDM05, one fold per actor: the queries are that actor's clips, the takes hold the other two
  actors' clips, and the model is retrained on those clips alone (the query's actor is unseen);
- Bandai-2: the queries are clips of style `normal` (12 a class), the takes hold the clips of
  styles `active` and `elderly`, and the model is retrained on those.

How a take is joined, so that its seams do not give the answer away: its clips come in a random
order in which no two neighbours share a class; each clip is turned about the vertical and moved
on the floor so that it starts where and facing as the previous one ends, and 10 frames (1/3 s)
of eased interpolation from the last pose to the next first pose lie between them, so no joint
jumps. Every take records which clip lies where (`bench_take_clips`); the transitions belong to
no clip. A hit is correct when it overlaps a clip of the query's class in the same take with
temporal IoU at least 0.5 (each clip found at most once); AP is over the k hits against every
such clip of the fold. The active model is restored at the end. Writes bench/results/<out>.json
and <out>.md.
"""

import argparse
import json
import pathlib
import random
import statistics
import time

import numpy as np
import psycopg

from pg_motion import register
from pg_motion.takes import TRANSITION, join_clips

ROOT = pathlib.Path(__file__).resolve().parent.parent
FPS = 30.0
CLIPS_PER_TAKE = 20
IOU = 0.5
SEED = 5


def connect():
    c = psycopg.connect(autocommit=True)
    register(c, arrays=True)
    return c


def arrange(rows, rng):
    """A random order of clips in which no two neighbours share a class (where one exists)."""
    rows = rows[:]
    rng.shuffle(rows)
    out = []
    while rows:
        pick = next((i for i, r in enumerate(rows) if not out or r["label"] != out[-1]["label"]), 0)
        out.append(rows.pop(pick))
    return out


def build_takes(c, fold, rows, names, rng, ladder):
    """Inserts the fold's takes (the segments trigger cuts them) and records their clips."""
    rows = arrange(rows, rng)
    take_ids, frames, seconds = [], 0, 0.0
    for i in range(0, len(rows), CLIPS_PER_TAKE):
        group = rows[i:i + CLIPS_PER_TAKE]
        joints, spans = join_clips([r["joints"] for r in group], names)
        started = time.perf_counter()
        take_id = c.execute("INSERT INTO bench_takes (fold, fps, joints) VALUES (%s, %s, %b) RETURNING id",
                            (fold, FPS, joints)).fetchone()[0]
        seconds += time.perf_counter() - started
        frames += len(joints)
        take_ids.append(take_id)
        with c.cursor() as cur:
            cur.executemany("INSERT INTO bench_take_clips (take_id, clip_id, label, start_frame, end_frame)"
                            " VALUES (%s, %s, %s, %s, %s)",
                            [(take_id, r["id"], r["label"], s, e) for r, (s, e) in zip(group, spans)])
    return take_ids, frames, seconds


def iou(a, b):
    inter = max(0, min(a[1], b[1]) - max(a[0], b[0]))
    return inter / (max(a[1], b[1]) - min(a[0], b[0]))


def average_precision(hits, truth, label):
    """hits: (take_id, start, end) best first; truth: take_id -> [(start, end, label)]."""
    relevant = sum(1 for spans in truth.values() for s in spans if s[2] == label)
    found, correct, total = set(), 0, 0.0
    flags = []
    for rank, (take, start, end) in enumerate(hits, 1):
        best, best_iou = None, IOU
        for j, (s, e, lab) in enumerate(truth.get(take, [])):
            if lab == label and (take, j) not in found:
                v = iou((start, end), (s, e))
                if v >= best_iou:
                    best, best_iou = j, v
        if best is not None:
            found.add((take, best))
            correct += 1
            total += correct / rank
        flags.append(best is not None)
    return (total / relevant if relevant else 0.0), flags, relevant


def run_fold(c, name, take_rows, query_rows, names, rng, k, ladder):
    c.execute("DROP TABLE IF EXISTS bench_takes_train")
    c.execute("CREATE TABLE bench_takes_train AS SELECT id, label, features FROM motions WHERE id = ANY(%s)",
              ([r["id"] for r in take_rows],))
    c.execute("CALL motion_retrain('bench_takes_train', 'features', 'label')")
    take_ids, frames, insert_seconds = build_takes(c, name, take_rows, names, rng, ladder)
    c.execute("ANALYZE bench_take_segments")
    truth = {}
    for take, s, e, lab in c.execute("SELECT take_id, start_frame, end_frame, label FROM bench_take_clips"
                                     " WHERE take_id = ANY(%s)", (take_ids,)):
        truth.setdefault(take, []).append((s, e, lab))
    aps, r10, rk, latencies, per_class = [], [], [], [], {}
    for q in query_rows:
        started = time.perf_counter()
        hits = c.execute("SELECT take_id, start_frame, end_frame FROM motion_search('bench_take_segments',"
                         " (SELECT features FROM motions WHERE id = %s), %s, %s)", (q["id"], k, take_ids)).fetchall()
        latencies.append(time.perf_counter() - started)
        ap, flags, relevant = average_precision(hits, truth, q["label"])
        aps.append(ap)
        r10.append(sum(flags[:10]) / min(10, relevant) if relevant else 0.0)
        rk.append(sum(flags) / relevant if relevant else 0.0)
        per_class.setdefault(q["label"], []).append(ap)
    segments = c.execute("SELECT count(*) FROM bench_take_segments WHERE take_id = ANY(%s)", (take_ids,)).fetchone()[0]
    return {
        "fold": name, "takes": len(take_ids), "take_frames": frames, "take_minutes": frames / FPS / 60,
        "segments": segments, "queries": len(query_rows), "k": k,
        "mAP": statistics.mean(aps), "recall_at_10": statistics.mean(r10), "recall_at_k": statistics.mean(rk),
        "p50_ms": 1000 * statistics.median(latencies),
        "p95_ms": 1000 * sorted(latencies)[int(0.95 * (len(latencies) - 1))],
        "insert_frames_per_second": frames / insert_seconds,
        "per_class": {lab: statistics.mean(v) for lab, v in sorted(per_class.items())},
    }


def rows_of(c, where, params=()):
    return [dict(zip(("id", "label", "group", "joints"), r)) for r in c.execute(
        "SELECT id, label, coalesce(meta->>'actor', meta->>'style'), joints FROM motions"
        f" WHERE {where} ORDER BY id", params, binary=True)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ladder", default="", help="shortest,longest,step,hop (default: the extension's)")
    ap.add_argument("--out", default="takes")
    ap.add_argument("--bandai-queries-per-class", type=int, default=12)
    args = ap.parse_args()
    ladder = [float(v) for v in args.ladder.split(",")] if args.ladder else []
    trigger_args = ", ".join(["'bench_take_segments'", "'id'", "'joints'", "'fps'"] + [repr(str(v)) for v in ladder])
    rng = random.Random(SEED)
    with connect() as c:
        active = c.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
        names = c.execute("SELECT motion_joint_names()").fetchone()[0]
        c.execute("DROP TABLE IF EXISTS bench_take_clips, bench_take_segments, bench_takes")
        c.execute("CREATE TABLE bench_takes (id bigserial PRIMARY KEY, fold text, fps real NOT NULL, joints real[] NOT NULL)")
        c.execute("ALTER TABLE bench_takes ALTER COLUMN joints SET STORAGE EXTERNAL")
        c.execute("CREATE TABLE bench_take_segments (take_id bigint NOT NULL REFERENCES bench_takes ON DELETE CASCADE,"
                  " start_frame integer NOT NULL, end_frame integer NOT NULL, features motion_features NOT NULL)")
        c.execute("CREATE INDEX ON bench_take_segments USING gist (features)")
        c.execute("CREATE TABLE bench_take_clips (take_id bigint, clip_id bigint, label text, start_frame int, end_frame int)")
        c.execute(f"CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON bench_takes FOR EACH ROW"
                  f" EXECUTE FUNCTION motion_segments_trigger({trigger_args})")
        folds = []
        try:
            hdm = rows_of(c, "meta->>'folder' = 'hdm05'")
            if not hdm:
                raise SystemExit("the motions table holds no HDM05 clips: run tools/run.sh with ../shared/data present")
            for actor in sorted({r["group"] for r in hdm}):
                takes = [r for r in hdm if r["group"] != actor]
                queries = [r for r in hdm if r["group"] == actor]
                folds.append(run_fold(c, f"HDM05 queries {actor}", takes, queries, names, rng, 50, ladder))
                print(json.dumps({k: v for k, v in folds[-1].items() if k != "per_class"}), flush=True)
            bandai = rows_of(c, "meta->>'style' IN ('active', 'elderly')")
            normal = rows_of(c, "meta->>'style' = 'normal'")
            by_class = {}
            for r in normal:
                by_class.setdefault(r["label"], []).append(r)
            queries = [q for v in by_class.values() for q in random.Random(SEED).sample(v, min(len(v), args.bandai_queries_per_class))]
            folds.append(run_fold(c, "Bandai-2 queries normal", bandai, queries, names, rng, 200, ladder))
            print(json.dumps({k: v for k, v in folds[-1].items() if k != "per_class"}), flush=True)
        finally:
            c.execute("SELECT motion.activate_model(%s)", (active,))
    hdm_folds = [f for f in folds if f["fold"].startswith("HDM05")]
    summary = {
        "ladder": ladder or "default",
        "HDM05_mAP": statistics.mean(f["mAP"] for f in hdm_folds),
        "HDM05_recall_at_10": statistics.mean(f["recall_at_10"] for f in hdm_folds),
        "Bandai_mAP": folds[-1]["mAP"],
        "folds": folds,
    }
    out = ROOT / "bench" / "results"
    (out / f"{args.out}.json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = [f"# Subsequence search in long takes (`bench/takes.py`{' --ladder ' + args.ladder if args.ladder else ''})", "",
             "| fold | takes | minutes | segments | queries | k | mAP (IoU 0.5) | recall@10 | recall@k | p50 ms | p95 ms | insert frames/s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in folds:
        lines.append(f"| {f['fold']} | {f['takes']} | {f['take_minutes']:.1f} | {f['segments']} | {f['queries']} | {f['k']} |"
                     f" {f['mAP']:.3f} | {f['recall_at_10']:.3f} | {f['recall_at_k']:.3f} | {f['p50_ms']:.1f} |"
                     f" {f['p95_ms']:.1f} | {f['insert_frames_per_second']:.0f} |")
    lines += ["", f"HDM05 mean over the three actors: mAP {summary['HDM05_mAP']:.3f}, recall@10"
              f" {summary['HDM05_recall_at_10']:.3f}. Bandai-2: mAP {summary['Bandai_mAP']:.3f}.", "",
              "Per class (AP):", ""]
    for f in folds:
        lines.append(f"- {f['fold']}: " + ", ".join(f"{lab} {v:.2f}" for lab, v in f["per_class"].items()))
    (out / f"{args.out}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
