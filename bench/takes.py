#!/usr/bin/env python3
"""Subsequence search in long takes, evaluated on the development data: mAP at temporal IoU 0.5,
recall at k, and latency of motion_search, with queries from other performers or styles than the
takes'.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/takes.py [--arrangement distinct|shuffled|runs] [--model retrained|default]
        [--ladder shortest,longest,step,hop] [--out takes]

The takes are made from the real clips of the `motions` table (tools/run.sh loads them, 30 fps):
- HDM05, one fold per actor: the queries are that actor's clips, the takes hold the other two
  actors' clips, and the model is retrained on those clips alone (the query's actor is unseen);
- Bandai-2: the queries are clips of style `normal` (12 a class), the takes hold the clips of
  styles `active` and `elderly`, and the model is retrained on those.

How a take is joined (`--arrangement`):
- `distinct` (the default): its clips come in a random order in which no two neighbours share a
  class, so the seams do not give the answer away;
- `shuffled`: a plain random order, so clips of one class often follow each other, as in a
  session recorded without a plan;
- `runs`: repetitions back to back, as an exercise or a dance step is recorded: each performer's
  (or style's) clips of one class, in the order they were recorded, are cut into runs of 3 to 10,
  a run's clips joined with 3 frames (0.1 s) between them, the runs in a random order in which no
  two neighbours share a class.
Each clip is turned about the vertical and moved on the floor so that it starts where and facing
as the previous one ends, and 10 frames (1/3 s) of eased interpolation from the last pose to the
next first pose lie between them (3 inside a run), so no joint jumps. Every take records which
clip lies where (`bench_take_clips`); the transitions belong to no clip. A hit is correct when it
overlaps a clip of the query's class in the same take with temporal IoU at least 0.5 (each clip
found at most once); AP is over the k hits against every such clip of the fold. The boundary error
of a hit is the mean of its two ends' distances in frames from those of the clip of the query's
class it overlaps most (hits overlapping none are left out), reported as the median over the top
10 hits of every query, in frames and as a share of the query's length.

`--model retrained` (the default) retrains on the takes' clips alone; `--model default` keeps the
installed default model, as a new user searches. The active model is restored at the end. Writes
bench/results/<out>.json and <out>.md.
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
# Frames between two repetitions of a run (0.1 s at 30 fps): back to back, yet no joint jumps.
RUN_TRANSITION = 3
RUN_LENGTHS = (3, 10)
# Runs asked of motion_search_runs a query: the ten a user looks at (a class has 2 to 8 runs).
RUNS_K = 10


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


# Who performed a clip (its "group"): an HDM05 actor or a Bandai-2 style (that dataset names no
# actors; the two sources' names differ).
PERFORMER = "coalesce(meta->>'actor', meta->>'style')"


def performers_takes(rows, rng):
    """The clips of `rows` (each with its "group", PERFORMER) as takes of CLIPS_PER_TAKE clips,
    each take one performer's in `arrange`'s order, as a studio records them: one skeleton and one
    unit of length (join_clips refuses clips of other sizes)."""
    performers = {}
    for r in rows:
        performers.setdefault(r["group"], []).append(r)
    takes = []
    for performer in sorted(performers):
        order = arrange(performers[performer], rng)
        takes += [order[i:i + CLIPS_PER_TAKE] for i in range(0, len(order), CLIPS_PER_TAKE)]
    return takes


def runs_of(rows, rng):
    """The clips cut into runs of repetitions: each group's (performer's or style's) clips of one
    class in recorded order, in runs of RUN_LENGTHS clips (a group with fewer is one run)."""
    by_group = {}
    for r in sorted(rows, key=lambda r: r["file"]):
        by_group.setdefault((r["group"], r["label"]), []).append(r)
    runs = []
    for clips in by_group.values():
        while clips:
            n = rng.randint(*RUN_LENGTHS)
            if len(clips) - n < RUN_LENGTHS[0]:
                n = len(clips) if len(clips) <= RUN_LENGTHS[1] else len(clips) - RUN_LENGTHS[0]
            runs.append({"label": clips[0]["label"], "clips": clips[:n]})
            clips = clips[n:]
    return runs


def takes_of(rows, rng, arrangement):
    """The fold's takes: each a list of runs (lists of clips joined back to back)."""
    if arrangement == "runs":
        runs = [r["clips"] for r in arrange(runs_of(rows, rng), rng)]
    elif arrangement == "shuffled":
        rows = rows[:]
        rng.shuffle(rows)
        runs = [[r] for r in rows]
    else:
        runs = [[r] for r in arrange(rows, rng)]
    takes, take = [], []
    for run in runs:
        take.append(run)
        if sum(len(r) for r in take) >= CLIPS_PER_TAKE:
            takes.append(take)
            take = []
    return takes + ([take] if take else [])


def build_takes(c, fold, rows, names, rng, arrangement):
    """Inserts the fold's takes (the segments trigger cuts them) and records their clips."""
    take_ids, frames, seconds = [], 0, 0.0
    for runs in takes_of(rows, rng, arrangement):
        group = [r for run in runs for r in run]
        seams = [RUN_TRANSITION if j else TRANSITION for run in runs for j in range(len(run))][1:]
        joints, spans = join_clips([r["joints"] for r in group], names, seams)
        started = time.perf_counter()
        take_id = c.execute("INSERT INTO bench_takes (fold, fps, joints) VALUES (%s, %s, %b) RETURNING id",
                            (fold, FPS, joints)).fetchone()[0]
        seconds += time.perf_counter() - started
        frames += len(joints)
        take_ids.append(take_id)
        run_of = [k for k, run in enumerate(runs) for _ in run]
        with c.cursor() as cur:
            cur.executemany("INSERT INTO bench_take_clips (take_id, clip_id, label, start_frame, end_frame, run)"
                            " VALUES (%s, %s, %s, %s, %s, %s)",
                            [(take_id, r["id"], r["label"], s, e, k)
                             for r, (s, e), k in zip(group, spans, run_of)])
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


def boundary_errors(hits, truth, label):
    """Per hit (of those overlapping a clip of `label`): the mean distance in frames of its ends
    from those of the clip of `label` it overlaps most."""
    out = []
    for take, start, end in hits:
        spans = [(iou((start, end), (s, e)), s, e) for s, e, lab in truth.get(take, []) if lab == label]
        best = max(spans, default=(0.0, 0, 0))
        if best[0] > 0:
            out.append((abs(start - best[1]) + abs(end - best[2])) / 2)
    return out


def true_runs(c, take_ids):
    """Each take's runs of repetitions: (start, end, label, clips) of each."""
    runs = {}
    for take, s, e, lab, n in c.execute("SELECT take_id, min(start_frame), max(end_frame), min(label), count(*)"
                                        " FROM bench_take_clips WHERE take_id = ANY(%s) GROUP BY take_id, run",
                                        (take_ids,)):
        runs.setdefault(take, []).append((s, e, lab, n))
    return runs


def runs_found(c, query_id, take_ids, hits=None, gap_ratio=None):
    """motion_search_runs' RUNS_K runs for a query: (take, start, end, repetitions); NULL hits or
    gap_ratio take its defaults."""
    gap = "" if gap_ratio is None else ", gap_ratio => %s::float8"
    return c.execute("SELECT take_id, start_frame, end_frame, repetitions FROM motion_search_runs("
                     "'bench_take_segments', (SELECT features FROM motions WHERE id = %s), %s::integer, %s::integer,"
                     f" %s::bigint[]{gap})",
                     (query_id, RUNS_K, hits, take_ids) + (() if gap_ratio is None else (gap_ratio,))).fetchall()


def judge_runs(found, runs, label):
    """AP of the runs found against the true runs of `label` (IoU at least IOU), and for each run
    found that matches one, how far its repetitions are from that run's clips."""
    ap, _, _ = average_precision([(t, s, e) for t, s, e, _ in found],
                                 {t: [(s, e, lab) for s, e, lab, _ in v] for t, v in runs.items()}, label)
    off = []
    for t, s, e, n in found:
        best = max(((iou((s, e), (rs, re)), m) for rs, re, lab, m in runs.get(t, []) if lab == label),
                   default=(0.0, 0))
        if best[0] >= IOU:
            off.append(abs(n - best[1]))
    return ap, off


def run_fold(c, name, take_rows, query_rows, names, rng, k, arrangement, model):
    if model == "retrained":
        c.execute("DROP TABLE IF EXISTS bench_takes_train")
        c.execute("CREATE TABLE bench_takes_train AS SELECT id, label, features FROM motions WHERE id = ANY(%s)",
                  ([r["id"] for r in take_rows],))
        c.execute("CALL motion_retrain('bench_takes_train', 'features', 'label')")
    take_ids, frames, insert_seconds = build_takes(c, name, take_rows, names, rng, arrangement)
    c.execute("ANALYZE bench_take_segments")
    truth = {}
    for take, s, e, lab in c.execute("SELECT take_id, start_frame, end_frame, label FROM bench_take_clips"
                                     " WHERE take_id = ANY(%s)", (take_ids,)):
        truth.setdefault(take, []).append((s, e, lab))
    aps, r10, rk, latencies, per_class, errors, relative = [], [], [], [], {}, [], []
    runs = true_runs(c, take_ids)
    run_aps, count_errors = [], []
    for q in query_rows:
        started = time.perf_counter()
        hits = c.execute("SELECT take_id, start_frame, end_frame FROM motion_search('bench_take_segments',"
                         " (SELECT features FROM motions WHERE id = %s), %s, %s)", (q["id"], k, take_ids)).fetchall()
        latencies.append(time.perf_counter() - started)
        ap, flags, relevant = average_precision(hits, truth, q["label"])
        for e in boundary_errors(hits[:10], truth, q["label"]):
            errors.append(e)
            relative.append(e / len(q["joints"]))
        aps.append(ap)
        r10.append(sum(flags[:10]) / min(10, relevant) if relevant else 0.0)
        rk.append(sum(flags) / relevant if relevant else 0.0)
        per_class.setdefault(q["label"], []).append(ap)
        if arrangement == "runs":
            run_ap, off = judge_runs(runs_found(c, q["id"], take_ids), runs, q["label"])
            run_aps.append(run_ap)
            count_errors += off
    segments = c.execute("SELECT count(*) FROM bench_take_segments WHERE take_id = ANY(%s)", (take_ids,)).fetchone()[0]
    return {
        "fold": name, "takes": len(take_ids), "take_frames": frames, "take_minutes": frames / FPS / 60,
        "segments": segments, "queries": len(query_rows), "k": k,
        "mAP": statistics.mean(aps), "recall_at_10": statistics.mean(r10), "recall_at_k": statistics.mean(rk),
        "runs_mAP": statistics.mean(run_aps) if run_aps else None,
        "runs_repetitions_exact": (sum(e == 0 for e in count_errors) / len(count_errors)) if count_errors else None,
        "runs_repetitions_error_mean": statistics.mean(count_errors) if count_errors else None,
        "boundary_error_frames": statistics.median(errors) if errors else None,
        "boundary_error_share": statistics.median(relative) if relative else None,
        "p50_ms": 1000 * statistics.median(latencies),
        "p95_ms": 1000 * sorted(latencies)[int(0.95 * (len(latencies) - 1))],
        "insert_frames_per_second": frames / insert_seconds,
        "per_class": {lab: statistics.mean(v) for lab, v in sorted(per_class.items())},
    }


def rows_of(c, where, params=()):
    """The clips, in the order of their files (the bulk loader's ids follow no fixed order), so a
    run of the benchmark joins the same takes as the last."""
    return [dict(zip(("id", "label", "group", "file", "joints"), r)) for r in c.execute(
        f"SELECT id, label, {PERFORMER}, meta->>'file', joints FROM motions"
        f" WHERE {where} ORDER BY meta->>'folder', meta->>'file'", params, binary=True)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ladder", default="", help="shortest,longest,step,hop (default: the extension's)")
    ap.add_argument("--arrangement", choices=("distinct", "shuffled", "runs"), default="distinct")
    ap.add_argument("--model", choices=("retrained", "default"), default="retrained")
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
        c.execute("CREATE TABLE bench_take_clips (take_id bigint, clip_id bigint, label text, start_frame int, end_frame int,"
                  " run int)")
        c.execute(f"CREATE TRIGGER cut AFTER INSERT OR UPDATE OR DELETE ON bench_takes FOR EACH ROW"
                  f" EXECUTE FUNCTION motion_segments_trigger({trigger_args})")
        folds = []
        if args.model == "default":
            c.execute("SELECT motion.activate_model(1)")
        try:
            hdm = rows_of(c, "meta->>'folder' = 'hdm05'")
            if not hdm:
                raise SystemExit("the motions table holds no HDM05 clips: run tools/run.sh with ../shared/data present")
            for actor in sorted({r["group"] for r in hdm}):
                takes = [r for r in hdm if r["group"] != actor]
                queries = [r for r in hdm if r["group"] == actor]
                folds.append(run_fold(c, f"HDM05 queries {actor}", takes, queries, names, rng, 50, args.arrangement, args.model))
                print(json.dumps({k: v for k, v in folds[-1].items() if k != "per_class"}), flush=True)
            bandai = rows_of(c, "meta->>'style' IN ('active', 'elderly')")
            normal = rows_of(c, "meta->>'style' = 'normal'")
            by_class = {}
            for r in normal:
                by_class.setdefault(r["label"], []).append(r)
            queries = [q for v in by_class.values() for q in random.Random(SEED).sample(v, min(len(v), args.bandai_queries_per_class))]
            folds.append(run_fold(c, "Bandai-2 queries normal", bandai, queries, names, rng, 200, args.arrangement, args.model))
            print(json.dumps({k: v for k, v in folds[-1].items() if k != "per_class"}), flush=True)
        finally:
            c.execute("SELECT motion.activate_model(%s)", (active,))
    hdm_folds = [f for f in folds if f["fold"].startswith("HDM05")]
    summary = {
        "ladder": ladder or "default",
        "arrangement": args.arrangement,
        "model": args.model,
        "HDM05_mAP": statistics.mean(f["mAP"] for f in hdm_folds),
        "HDM05_recall_at_10": statistics.mean(f["recall_at_10"] for f in hdm_folds),
        "Bandai_mAP": folds[-1]["mAP"],
        "folds": folds,
    }
    out = ROOT / "bench" / "results"
    (out / f"{args.out}.json").write_text(json.dumps(summary, indent=1) + "\n")
    command = " ".join(f"--{k} {v}" for k, v in (("arrangement", args.arrangement), ("model", args.model),
                                                      ("ladder", args.ladder)) if v)
    lines = [f"# Subsequence search in long takes (`bench/takes.py {command}`)", "",
             "| fold | takes | minutes | segments | queries | k | mAP (IoU 0.5) | recall@10 | recall@k |"
             " boundary error frames (share of query) | p50 ms | p95 ms | insert frames/s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in folds:
        lines.append(f"| {f['fold']} | {f['takes']} | {f['take_minutes']:.1f} | {f['segments']} | {f['queries']} | {f['k']} |"
                     f" {f['mAP']:.3f} | {f['recall_at_10']:.3f} | {f['recall_at_k']:.3f} |"
                     f" {f['boundary_error_frames']:.1f} ({f['boundary_error_share']:.2f}) | {f['p50_ms']:.1f} |"
                     f" {f['p95_ms']:.1f} | {f['insert_frames_per_second']:.0f} |")
    lines += ["", f"HDM05 mean over the three actors: mAP {summary['HDM05_mAP']:.3f}, recall@10"
              f" {summary['HDM05_recall_at_10']:.3f}. Bandai-2: mAP {summary['Bandai_mAP']:.3f}.", "",
              "Per class (AP):", ""]
    for f in folds:
        lines.append(f"- {f['fold']}: " + ", ".join(f"{lab} {v:.2f}" for lab, v in f["per_class"].items()))
    if args.arrangement == "runs":
        lines += ["", f"Whole runs (`motion_search_runs`, k = {RUNS_K}; a run found when its span overlaps a run of the"
                  " query's class with IoU at least 0.5, AP against every such run; of the runs found, the share"
                  " whose repetitions equal the clips of that run, and the mean difference):", "",
                  "| fold | runs mAP (IoU 0.5) | repetitions exact | repetitions off by (mean) |", "|---|---|---|---|"]
        for f in folds:
            lines.append(f"| {f['fold']} | {f['runs_mAP']:.3f} | {f['runs_repetitions_exact']:.2f} |"
                         f" {f['runs_repetitions_error_mean']:.2f} |")
    (out / f"{args.out}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
