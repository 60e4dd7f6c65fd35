#!/usr/bin/env python3
"""Rebuilds the models CREATE EXTENSION installs, so that <~> works before any retrain:
sql/install/default_model.sql (model 1, the whole body) and sql/install/default_part_models.json
(one model for each part of motion_part_names(), numbered -1, -2, ... in that order).

    bash tools/setup.sh && eval "$(bash tools/cluster.sh env)"
    .venv/bin/python tools/train_default_model.py [--data ../shared/data]
    bash tools/setup.sh   # reinstall the extension with the new model

It loads the development data (Bandai Namco dataset 2 and HDM05, resampled to 30 fps) into a
scratch database, learns a tree with motion_retrain's defaults over all their labels for the whole
body and for each named part, and writes the whole body's tree as one call of motion.store_model
and the parts' trees as the list motion.install_default_part_models() reads.
"""

import argparse
import json
import pathlib
import sys

import psycopg

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import load_motions  # noqa: E402

SCRATCH = "pg_motion_default_model"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    args = ap.parse_args()
    data = pathlib.Path(args.data)
    if not (data / "bandai2").is_dir() or not (data / "hdm05").is_dir():
        sys.exit(f"the development data is not at {data}")
    with psycopg.connect(dbname="postgres", autocommit=True) as admin:
        admin.execute(f"DROP DATABASE IF EXISTS {SCRATCH} WITH (FORCE)")
        admin.execute(f"CREATE DATABASE {SCRATCH}")
    try:
        with psycopg.connect(dbname=SCRATCH, autocommit=True) as conn:
            conn.execute("CREATE EXTENSION pg_motion")
            s = load_motions.load(conn, [data / "bandai2", data / "hdm05"], table="dev_motions",
                                  labels=[data / "bandai2" / "clips.tsv", data / "hdm05" / "clips.tsv"],
                                  target_fps=30, out=sys.stderr)
            print(f"loaded {s['loaded']} motions", file=sys.stderr)
            order = "label, md5(motion_features_send(features))"
            # NULL parameters: motion_retrain's defaults, which the tree reports back.
            train = (f"SELECT motion.train_model(array_agg(features ORDER BY {order}), array_agg(label ORDER BY {order}),"
                     " NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, %s) FROM dev_motions")
            tree = conn.execute(train, (None,)).fetchone()[0]
            parts = []
            for (part,) in conn.execute("SELECT part FROM motion_part_names()").fetchall():
                parts.append((part, conn.execute(train, (part,)).fetchone()[0]))
                print(f"trained part {part}", file=sys.stderr)
    finally:
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f"DROP DATABASE IF EXISTS {SCRATCH} WITH (FORCE)")
    corpus = "Bandai Namco dataset 2 and HDM05 at 30 fps, all labels (tools/train_default_model.py)"
    for t in [tree] + [t for _, t in parts]:
        t.pop("seconds", None)  # keeps the files the same from one rebuild to the next
    params = tree.pop("params")
    text = (
        "-- The default model, installed with the extension so that <~> works before any retrain.\n"
        "-- Written by tools/train_default_model.py (rerun it to rebuild): an LSID3 tree learnt with\n"
        f"-- motion_retrain's defaults {json.dumps(params)} from {tree['motions']} motions in\n"
        f"-- {tree['classes']} classes; held-out accuracy {tree['held_out_accuracy']:.3f}, {tree['tree_leaves']} leaves.\n"
        f"SELECT motion.store_model($model${json.dumps(tree, sort_keys=True)}$model$::jsonb,\n"
        f"    'default model: {corpus}', '{json.dumps(params)}'::jsonb, true);\n"
        "-- And one model for each named part, from sql/install/default_part_models.json.\n"
        "SELECT motion.install_default_part_models();\n"
    )
    (ROOT / "sql" / "install" / "default_model.sql").write_text(text)
    print(f"wrote sql/install/default_model.sql: {tree['tree_leaves']} leaves, held-out accuracy {tree['held_out_accuracy']:.3f}, "
          f"joint order {' > '.join(tree['joint_order'])}")
    # One model a line, in motion_part_names() order; a part's number is fixed by that order.
    lines = []
    for number, (part, t) in enumerate(parts, start=1):
        # As a retrain would: in use only where it ranks the held-out motions no worse than the
        # part's untrained ranking (motion.install_default_part_models reads the same check).
        check = t["check"]
        better = check["precision_at_10"] >= check["compared_precision_at_10"]
        t["activation"] = (f"default model: not worse than the untrained ranking of part {part} on the held-out motions,"
                           " so active where the database has no model of its own for the part" if better else
                           f"default model: worse than the untrained ranking of part {part} on the held-out motions,"
                           " so installed inactive")
        model = {"model_id": -number, "part": part, "source": f"default model of part {part}: {corpus}",
                 "params": t.pop("params"), "tree": t}
        lines.append(json.dumps(model, sort_keys=True))
        print(f"part {part} (model {-number}): {t['tree_leaves']} leaves, held-out precision at 10 "
              f"{check['precision_at_10']:.3f} against {check['compared_precision_at_10']:.3f} untrained"
              f"{'' if better else ', inactive'}")
    (ROOT / "sql" / "install" / "default_part_models.json").write_text("[\n" + ",\n".join(lines) + "\n]\n")
    print("wrote sql/install/default_part_models.json")


if __name__ == "__main__":
    main()
