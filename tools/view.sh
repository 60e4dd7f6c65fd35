#!/usr/bin/env bash
# The viewer in the browser, against this checkout's cluster (after tools/run.sh):
#   bash tools/view.sh                      read-only, table motions; prints the address to open
#   bash tools/view.sh --port 9000 --allow-store --table studio.clips
# Other arguments go to pg-motion-view (docs/viewer.md); Ctrl-C stops it. Sets up what it needs
# first (tools/setup.sh with the viewer's three.js).
set -euo pipefail
source "$(dirname "$0")/env.sh"
PGM_VIEWER=1 "$PGM_REPO/tools/setup.sh"
exec "$PGM_VENV/bin/pg-motion-view" "dbname=$PGM_DB" "$@"
