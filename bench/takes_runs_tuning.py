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

from takes import RUNS_K, connect, judge_runs, runs_found, true_runs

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
                runs = true_runs(c, ids)
                aps, fold_off = [], []
                for qid, label in c.execute("SELECT id, label FROM motions WHERE meta->>'actor' = %s ORDER BY id",
                                            (actor,)).fetchall():
                    ap, o = judge_runs(runs_found(c, qid, ids, hits * RUNS_K, gap), runs, label)
                    aps.append(ap)
                    fold_off += o
                maps.append(statistics.mean(aps))
                exact.append(sum(e == 0 for e in fold_off) / len(fold_off) if fold_off else 0.0)
            lines.append(f"| {hits} | {gap:g} | {statistics.mean(maps):.3f} | {statistics.mean(exact):.2f} |")
            print(lines[-1], flush=True)
    finally:
        c.execute("SELECT motion.activate_model(%s)", (active,))
    (ROOT / "bench" / "results" / "takes_runs_tuning.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
