#!/usr/bin/env python3
"""How motion_search_runs' defaults were chosen: runs mAP and repetitions counted exactly on the
HDM05 takes of runs of repetitions, for a few numbers of hits a run and gap ratios, with the
installed default model.

    eval "$(bash tools/cluster.sh env)"
    .venv/bin/python bench/takes.py --arrangement runs --model default --out takes_runs_default
    .venv/bin/python bench/takes_runs_tuning.py

Reads the tables bench/takes.py leaves (bench_takes, bench_take_clips, bench_take_segments) and
writes bench/results/takes_runs_tuning.md.
"""

import pathlib
import statistics

from takes import IOU, RUNS_K, average_precision, connect, iou

ROOT = pathlib.Path(__file__).resolve().parent.parent
CHOICES = [(hits, gap) for hits in (2, 3, 5, 10) for gap in (0.5, 1.0, 2.0)]


def main():
    c = connect()
    active = c.execute("SELECT model_id FROM motion.models WHERE is_active AND part IS NULL").fetchone()[0]
    c.execute("SELECT motion.activate_model(1)")
    try:
        folds = c.execute("SELECT fold, array_agg(id) FROM bench_takes WHERE fold LIKE 'HDM05%' GROUP BY fold"
                          " ORDER BY fold").fetchall()
        lines = ["# Runs of repetitions: hits a run and gap ratio (`bench/takes_runs_tuning.py`)", "",
                 f"HDM05 takes of runs of three to ten repetitions (`bench/takes.py --arrangement runs`), queries of the"
                 f" actor the takes lack, default model, k = {RUNS_K} runs; means over the three folds.", "",
                 "| hits (times k) | gap_ratio | runs mAP (IoU 0.5) | repetitions exact |", "|---|---|---|---|"]
        for hits, gap in CHOICES:
            maps, exact = [], []
            for fold, ids in folds:
                actor = fold.split()[-1]
                runs = {}
                for take, s, e, lab, n in c.execute(
                        "SELECT take_id, min(start_frame), max(end_frame), min(label), count(*) FROM bench_take_clips"
                        " WHERE take_id = ANY(%s) GROUP BY take_id, run", (ids,)):
                    runs.setdefault(take, []).append((s, e, lab, n))
                aps, right, found_total = [], 0, 0
                for qid, label in c.execute("SELECT id, label FROM motions WHERE meta->>'actor' = %s ORDER BY id",
                                            (actor,)).fetchall():
                    found = c.execute("SELECT take_id, start_frame, end_frame, repetitions FROM motion_search_runs("
                                      "'bench_take_segments', (SELECT features FROM motions WHERE id = %s), %s::integer,"
                                      " %s::integer, %s::bigint[], gap_ratio => %s)",
                                      (qid, RUNS_K, hits * RUNS_K, ids, gap)).fetchall()
                    ap, _, _ = average_precision([(t, s, e) for t, s, e, _ in found],
                                                 {t: [(s, e, lab) for s, e, lab, _ in v] for t, v in runs.items()}, label)
                    aps.append(ap)
                    for t, s, e, n in found:
                        best = max(((iou((s, e), (rs, re)), m) for rs, re, lab, m in runs.get(t, []) if lab == label),
                                   default=(0.0, 0))
                        if best[0] >= IOU:
                            found_total += 1
                            right += n == best[1]
                maps.append(statistics.mean(aps))
                exact.append(right / found_total if found_total else 0.0)
            lines.append(f"| {hits} | {gap:g} | {statistics.mean(maps):.3f} | {statistics.mean(exact):.2f} |")
            print(lines[-1], flush=True)
    finally:
        c.execute("SELECT motion.activate_model(%s)", (active,))
    (ROOT / "bench" / "results" / "takes_runs_tuning.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
