#!/usr/bin/env python3
"""Turns bench/results/retrieval.json (and similarity_sql.json where present) into
bench/results/retrieval.md and PNG plots beside it; with --parts, bench/results/parts/*/ (the runs
of bench/parts.sh) into bench/results/parts.md.

    .venv/bin/python bench/report.py [--parts]
"""

import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
METHODS = [("Cascade", "cascade (tree + learnt coordinate weights)"),
           ("Uniform", "cascade, the same tree with uniform weights"),
           ("DefaultModel", "cascade, default-like model (every development clip but the queries)"),
           ("DefaultUniform", "default-like model with uniform weights"),
           ("DefaultForest", "default-like forest (majority of `--forest N` trees; a prototype)"),
           ("AllJoint", "weighted all-joint"),
           ("PositionDtw", "DTW on positions"), ("VelocityDtw", "DTW on positions and velocities"),
           ("Embedding", "32-frame embedding, L2")]
PROTOCOLS = {
    "hdm05-actors": "HDM05 across actors: queries from one actor, gallery and training from the other two, each actor in turn (new clips of a performer the library lacks)",
    "hdm05-loo": "HDM05 leave one out: every clip a query against all the others, the tree trained on the other nine tenths (ten folds; clips the library lacks, by performers it holds)",
    "bandai2-styles": "Bandai-2 across styles: queries in style `normal`, gallery and training from the other six (new clips of a style the library lacks)",
    "bandai2-loo": "Bandai-2 leave one out, as for HDM05 (takes of one class and style are near-duplicates, which flatters every method alike)",
}


def split_of(fold):
    return fold["name"].split(":")[0]


def mean(values):
    values = list(values)
    return sum(values) / len(values) if values else float("nan")


def main():
    r = json.loads((RESULTS / "retrieval.json").read_text())
    folds = r["folds"]
    present = {split_of(f) for f in folds}
    splits = [p for p in PROTOCOLS if p in present] + sorted(present - set(PROTOCOLS))
    lines = ["# Retrieval quality and speed", "",
             f"Command: `{r['command']}` ({r['total_seconds']:.0f} s; quality on {r['threads_for_quality']} threads, "
             f"timing on one thread over {r['timing_queries']} queries spread over every class, "
             f"against gallery clips spread over every class, the fastest of {r.get('timing_rounds', 1)} interleaved rounds).",
             f"Tree parameters: {json.dumps(r['params'])}; DTW velocities over {r.get('velocity_seconds', 0.1):.2f} s.", "",
             "Protocols (HDM05 resampled from 120 to 30 fps for every method"
             + (f"; at most {r['sample_queries']} queries of each Bandai-2 protocol, spread over its classes, the same for every method" if r.get("sample_queries") else "")
             + "):", ""]
    lines += [f"- `{k}`: {v}." for k, v in PROTOCOLS.items() if any(split_of(f) == k for f in folds)]
    lines += ["", "## Quality (mean over folds)", "",
             "| protocol | method | P@1 | P@10 | mAP |", "|---|---|---|---|---|"]
    summary = {}
    for split in splits:
        fs = [f for f in folds if split_of(f) == split]
        for key, label in METHODS:
            if key not in fs[0]["quality"]:
                continue
            q = {m: mean(f["quality"][key][m] for f in fs) for m in ("p_at_1", "p_at_10", "map")}
            summary[(split, key)] = q
            lines.append(f"| {split} | {label} | {q['p_at_1']:.3f} | {q['p_at_10']:.3f} | {q['map']:.3f} |")
    lines += ["", "## Per fold", "", "| fold | queries x gallery | tree leaves | held-out accuracy | joints compared per candidate (of 16) | share the tree calls similar | mAP cascade | uniform weights | default-like | all-joint | DTW | DTW + velocities | embedding |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    nan = {"map": float("nan")}
    for f in folds:
        q = f["quality"]
        lines.append(f"| {f['name']} | {f['queries']} x {f['gallery']} | {f['tree_leaves']} | {f['held_out_accuracy']:.3f} | "
                     f"{f['cascade_joint_comparisons']:.2f} | {f['cascade_accepted_share']:.3f} | {q['Cascade']['map']:.3f} | "
                     f"{q.get('Uniform', nan)['map']:.3f} | {q.get('DefaultModel', nan)['map']:.3f} | {q['AllJoint']['map']:.3f} | "
                     f"{q.get('PositionDtw', nan)['map']:.3f} | {q.get('VelocityDtw', nan)['map']:.3f} | {q['Embedding']['map']:.3f} |")
    lines += ["", "## Recall and precision of the set the tree calls similar, per class (the paper's Table 3)", "",
              "| fold | class | recall | precision |", "|---|---|---|---|"]
    for f in folds:
        for c in f["accepted_recall"]:
            lines.append(f"| {f['name']} | {c} | {f['accepted_recall'][c]:.2f} | {f['accepted_precision'][c]:.2f} |")
    lines += ["", "## Speed: seconds per query over N gallery clips, one thread, same run (the paper's Table 2)", "",
              "| fold | N | cascade | all-joint | DTW on positions | DTW + velocities | embedding | all-joint / cascade | DTW / cascade |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, by_n in r["seconds_per_query"].items():
        for n, t in sorted(by_n.items(), key=lambda kv: int(kv[0])):
            ms = lambda key: f"{t[key] * 1e3:.2f} ms" if key in t else "-"
            lines.append(f"| {name} | {n} | {ms('Cascade')} | {ms('AllJoint')} | {ms('PositionDtw')} | {ms('VelocityDtw')} | "
                         f"{ms('Embedding')} | {t['AllJoint'] / t['Cascade']:.1f} | "
                         f"{t.get('PositionDtw', float('nan')) / t['Cascade']:.1f} |")
    sql = RESULTS / "similarity_sql.json"
    if sql.exists():
        s = json.loads(sql.read_text())
        lines += ["", "## Speed inside Postgres: `ORDER BY ... LIMIT 10`, milliseconds per query, one core", "",
                  f"Command: `{s['command']}` on table `{s['table']}`.", "",
                  "| N | `<~>` (cascade) | `motion_distance_all` | ratio |", "|---|---|---|---|"]
        for g in s["galleries"]:
            lines.append(f"| {g['n']} | {g['cascade_ms']} | {g['all_joint_ms']} | {g['all_joint_over_cascade']} |")
    lines += ["", "![mAP per split and method](retrieval_map.png)", "", "![seconds per query against N](retrieval_speed.png)", ""]
    (RESULTS / "retrieval.md").write_text("\n".join(lines))

    fig, ax = plt.subplots(figsize=(10, 3.8))
    # The methods this run measured, in the table's order.
    shown = [(key, label) for key, label in METHODS if any(k == key for _, k in summary)]
    width = 0.8 / len(shown)
    for k, (key, label) in enumerate(shown):
        xs = [i + (k - (len(shown) - 1) / 2) * width for i in range(len(splits))]
        ys = [summary.get((s, key), {}).get("map", 0) for s in splits]
        ax.bar(xs, ys, width, label=label)
    ax.set_xticks(range(len(splits)), splits)
    ax.set_ylabel("mAP")
    ax.set_ylim(0.5, 1)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Retrieval quality, honest splits")
    fig.tight_layout()
    fig.savefig(RESULTS / "retrieval_map.png", dpi=110)

    fig, axes = plt.subplots(1, len(r["seconds_per_query"]), figsize=(11, 3.2), squeeze=False)
    for ax, (name, by_n) in zip(axes[0], r["seconds_per_query"].items()):
        ns = sorted(by_n, key=int)
        for key, label in METHODS:
            if key not in by_n[ns[0]]:
                continue
            ax.plot([int(n) for n in ns], [by_n[n][key] * 1e3 for n in ns], marker="o", label=label)
        ax.set_xlabel("gallery clips N")
        ax.set_ylabel("ms per query")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, loc="center left", bbox_to_anchor=(0.6, 0.5))
    fig.tight_layout(rect=(0, 0, 0.59, 1))
    fig.savefig(RESULTS / "retrieval_speed.png", dpi=110)
    print(f"wrote {RESULTS / 'retrieval.md'}")


# The methods of a part's run, in the order parts.md gives them.
PART_METHODS = [("Cascade", "`<~>`, the part's model retrained on the fold's training clips"),
                ("DefaultModel", "`<~>`, the part's default-like model (every development clip but the queries)"),
                ("Untrained", "`<~>`, the part untrained (its joints' trajectory alone)"),
                ("Tracked", "`<~>`, the query as three tracked points (its head and wrists alone)"),
                ("VelocityDtw", "DTW on the same joints' positions and velocities"),
                ("PositionDtw", "DTW on the same joints' positions"),
                ("AllJoint", "weighted all-joint, the same joints"),
                ("Embedding", "32-frame embedding of the same joints, L2")]
HALVES = ("halves: clips stitched at the root from the upper body (chest, head, arms) of one clip and the root and legs "
          "of a clip of another class, both of other actors (HDM05) or styles (Bandai-2) than the queries; "
          "a clip is relevant when the half the query asks for (`judge`) is of the query's class")


def halves_by_class(name, run):
    """The halves' table of one part's run (none for a whole-body run or a run without halves): each
    class's mAP for the retrained `<~>` and the best method's, over the folds of each source."""
    if not run.get("part"):
        return []
    out = []
    for split in sorted({split_of(f) for f in run["folds"] if "halves" in f["name"]}):
        fs = [f for f in run["folds"] if split_of(f) == split]
        methods = [key for key, _ in PART_METHODS if key in fs[0]["map_by_class"]]
        queries = {c: sum(f["queries_by_class"].get(c, 0) for f in fs) for f0 in fs for c in f0["queries_by_class"]}
        # A class's mAP over the folds: each fold's mean weighs by its queries, as the mAP does.
        by_class = {c: {m: sum(f["map_by_class"][m].get(c, 0.0) * f["queries_by_class"].get(c, 0) for f in fs) / n
                        for m in methods}
                    for c, n in queries.items()}
        total = sum(queries.values())
        out += [f"### {name}, {split}", "", "| class | queries | `<~>` retrained | the most any method reaches |", "|---|---|---|---|"]
        ours = best = 0.0
        for c in sorted(queries):
            top = max(methods, key=by_class[c].get)
            ours += by_class[c]["Cascade"] * queries[c] / total
            best += by_class[c][top] * queries[c] / total
            out.append(f"| {c} | {queries[c]} | {by_class[c]['Cascade']:.3f} | {by_class[c][top]:.3f} ({top}) |")
        out += [f"| **over the queries (the mAP)** | {total} | **{ours:.3f}** | **{best:.3f}** |", ""]
    return out


def parts_report():
    runs = sorted(p for p in (RESULTS / "parts").iterdir() if (p / "retrieval.json").exists())
    lines = ["# Queries by part of the body", "",
             "Every method restricted to the part: the cascade's models trained for it (as `motion_retrain(..., part => ...)` does), "
             "DTW, the all-joint baseline and the embedding over the part's joints alone. Written by `bench/report.py --parts` "
             "from the runs of `bench/parts.sh`.", "",
             "Protocols: `actors` and `styles` as in [retrieval.md](retrieval.md) (new clips of a performer or style the library "
             f"lacks); {HALVES}.", "", "## mAP (mean over folds)", ""]
    cost = ["", "## Cost per pair, one thread, same run", "",
            "Microseconds per comparison over the largest timed gallery (its N), the fastest of the run's rounds.", "",
            "| run | fold | N | `<~>` retrained | `<~>` untrained | `<~>` tracked | DTW positions | DTW positions + velocities | DTW positions / `<~>` |",
            "|---|---|---|---|---|---|---|---|---|"]
    classes = ["", "## The halves by class", "",
               "Each class's mAP on the halves for the part's retrained `<~>`, and the most any method of the run reaches "
               "for that class (its name beside it). The last line weighs each class by its queries, as the mAP does: "
               "what a ranking would score that matched, class by class, the best of all these methods, which "
               "none of them does alone. The classes whose half barely moves (the legs of a throw or of raising a hand, the "
               "arms of a kick) score low under every method.", ""]
    for run in runs:
        r = json.loads((run / "retrieval.json").read_text())
        part = r.get("part") or "whole body"
        judged = f", halves judged by the {r['judge']} half" if r.get("judge") else ""
        lines += [f"### {run.name}: {part}{judged}", "", f"`{r['command']}` ({r['total_seconds']:.0f} s)", "",
                  "| protocol | " + " | ".join(label for key, label in PART_METHODS) + " |",
                  "|---|" + "---|" * len(PART_METHODS)]
        splits = []
        for f in r["folds"]:
            if split_of(f) not in splits:
                splits.append(split_of(f))
        for split in splits:
            fs = [f for f in r["folds"] if split_of(f) == split]
            cells = [f"{mean(f['quality'][key]['map'] for f in fs):.3f}" if key in fs[0]["quality"] else "-"
                     for key, _ in PART_METHODS]
            lines.append(f"| {split} | " + " | ".join(cells) + " |")
        lines.append("")
        classes += halves_by_class(run.name, r)
        for name, by_n in r["seconds_per_query"].items():
            n = max(by_n, key=int)
            t = by_n[n]
            us = lambda key: f"{t[key] / int(n) * 1e6:.1f}" if key in t else "-"  # noqa: E731
            cost.append(f"| {run.name} | {name} | {n} | {us('Cascade')} | {us('Untrained')} | {us('Tracked')} | {us('PositionDtw')} | "
                        f"{us('VelocityDtw')} | {t['PositionDtw'] / t['Cascade']:.1f} |")
    (RESULTS / "parts.md").write_text("\n".join(lines + classes + cost) + "\n")
    print(f"wrote {RESULTS / 'parts.md'}")


if __name__ == "__main__":
    parts_report() if "--parts" in sys.argv[1:] else main()
