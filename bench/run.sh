#!/usr/bin/env bash
# Every benchmark in one run, on the shared data, against the private cluster:
#   ingest throughput (and the importers alone), retrieval quality and speed (the cascade, DTW and
#   other baselines, honest protocols; and restricted to parts of the body), in-database speed of <~> against the all-joint baseline,
#   the GiST index against sequential scans at 10k, 100k and 1M rows (12 minutes and 3 GB of disk for that one alone), long
#   takes (as recorded, cutting against 0.6.0, ten hours), the viewer at 100k rows;
#   JSON, Markdown and PNG into bench/results/.
set -euo pipefail
source "$(dirname "$0")/../tools/env.sh"
cd "$PGM_REPO"
PGM_VIEWER=1 PGM_BROWSER=1 "$PGM_REPO/tools/setup.sh"
"$PGM_VENV/bin/python" bench/ingest.py
cargo run --release --no-default-features --example import -- --out bench/results
cargo run --release --no-default-features --example retrieval -- --default-model --uniform --sample-queries 200 --timing-queries 5 --out bench/results
bash bench/parts.sh
DATA="${PGM_SHARED_DATA:-$PGM_REPO/../shared/data}"
"$PGM_VENV/bin/python" tools/load_motions.py "$DATA/bandai2" "$DATA/hdm05" \
  --labels "$DATA/bandai2/clips.tsv" --labels "$DATA/hdm05/clips.tsv" --fps 30
"$PGM_VENV/bin/python" bench/similarity_sql.py --table motions
"$PGM_VENV/bin/python" bench/index.py --sizes 10000,100000,1000000 --queries 100
bash bench/takes.sh
"$PGM_VENV/bin/python" bench/takes_scale.py --hours 10 --queries 40
"$PGM_VENV/bin/python" bench/viewer.py --rows 100000 --queries 40 --out viewer_100k
"$PGM_VENV/bin/python" bench/report.py
