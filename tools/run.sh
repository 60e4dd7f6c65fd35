#!/usr/bin/env bash
# The main job: set everything up, then compute features of a bundled clip and show them.
set -euo pipefail
source "$(dirname "$0")/env.sh"
"$PGM_REPO/tools/setup.sh"
"$PG_BIN/psql" -v ON_ERROR_STOP=1 -q -f "$PGM_REPO/tools/main_job.sql" \
  -v fixture="$PGM_REPO/tests/fixtures/walk_clip.json"
