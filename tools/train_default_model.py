#!/usr/bin/env python3
"""Rebuilds sql/install/default_model.sql: the model CREATE EXTENSION installs, so that <~> works before
any retrain.

    bash tools/setup.sh && eval "$(bash tools/cluster.sh env)"
    .venv/bin/python tools/train_default_model.py [--data ../shared/data]
    bash tools/setup.sh   # reinstall the extension with the new model

It loads the development data (Bandai Namco dataset 2 and HDM05, resampled to 30 fps) into a
scratch database, learns a tree with motion_retrain's defaults over all their labels, and writes
the tree as one call of motion.store_model.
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
            tree = conn.execute(
                # NULL parameters: motion_retrain's defaults, which the tree reports back.
                f"SELECT motion.train_model(array_agg(features ORDER BY {order}), array_agg(label ORDER BY {order}),"
                " NULL, NULL, NULL, NULL, NULL, NULL, NULL) FROM dev_motions").fetchone()[0]
    finally:
        with psycopg.connect(dbname="postgres", autocommit=True) as admin:
            admin.execute(f"DROP DATABASE IF EXISTS {SCRATCH} WITH (FORCE)")
    tree.pop("seconds", None)  # keeps the file the same from one rebuild to the next
    params = tree.pop("params")
    source = "default model: Bandai Namco dataset 2 and HDM05 at 30 fps, all labels (tools/train_default_model.py)"
    text = (
        "-- The default model, installed with the extension so that <~> works before any retrain.\n"
        "-- Written by tools/train_default_model.py (rerun it to rebuild): an LSID3 tree learnt with\n"
        f"-- motion_retrain's defaults {json.dumps(params)} from {tree['motions']} motions in\n"
        f"-- {tree['classes']} classes; held-out accuracy {tree['held_out_accuracy']:.3f}, {tree['tree_leaves']} leaves.\n"
        f"SELECT motion.store_model($model${json.dumps(tree, sort_keys=True)}$model$::jsonb,\n"
        f"    '{source}', '{json.dumps(params)}'::jsonb, true);\n"
    )
    (ROOT / "sql" / "install" / "default_model.sql").write_text(text)
    print(f"wrote sql/install/default_model.sql: {tree['tree_leaves']} leaves, held-out accuracy {tree['held_out_accuracy']:.3f}, "
          f"joint order {' > '.join(tree['joint_order'])}")


if __name__ == "__main__":
    main()
