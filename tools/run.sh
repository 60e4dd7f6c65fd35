#!/usr/bin/env bash
# The main job: set everything up, load motions (the shared real data where it exists, otherwise
# clips the project generates), and answer a query on them.
set -euo pipefail
source "$(dirname "$0")/env.sh"
"$PGM_REPO/tools/setup.sh"

DATA="${PGM_SHARED_DATA:-$PGM_REPO/../shared/data}"
if [ -d "$DATA/bandai2" ] && [ -d "$DATA/hdm05" ]; then
  say "loading the real motions of $DATA (Bandai Namco BVH and HDM05 ASF/AMC)"
  "$PGM_VENV/bin/python" "$PGM_REPO/tools/load_motions.py" "$DATA/bandai2" "$DATA/hdm05" \
    --labels "$DATA/bandai2/clips.tsv" --labels "$DATA/hdm05/clips.tsv" --fps 30
else
  GENERATED="$PGM_CLUSTER_DIR/generated"
  say "no shared data at $DATA: generating walk, run, jump, kick, punch and wave clips in $GENERATED"
  python3 "$PGM_REPO/tools/generate_motions.py" "$GENERATED" --per-class 20 --seed 1
  "$PGM_VENV/bin/python" "$PGM_REPO/tools/load_motions.py" "$GENERATED" --labels "$GENERATED/labels.tsv"
fi
"$PG_BIN/psql" -v ON_ERROR_STOP=1 -q -f "$PGM_REPO/tools/main_job.sql"
