#!/usr/bin/env bash
# The tests, in two tiers (CONTRIBUTING.md, "Tests"):
#   bash tools/test.sh          the fast tier: the method's cargo tests, and the end-to-end tests
#                               against the private cluster but the slow and the Citus ones
#   bash tools/test.sh --all    every test: the fast tier, then the slow tests (an update of the
#                               previous release's database, million-frame takes, ...) and the
#                               Citus ones (Citus is built first where it is missing)
# Sets everything up first when needed (tools/setup.sh). Other arguments go to pytest.
set -euo pipefail
source "$(dirname "$0")/env.sh"
cd "$PGM_REPO"
tier=fast
if [ "${1:-}" = --all ]; then
  tier=all
  shift
fi
# Both tiers test the viewer in a real browser: its three.js and Chromium are set up too.
if [ "$tier" = all ]; then
  PGM_CITUS=1 PGM_VIEWER=1 PGM_BROWSER=1 PGM_BLENDER=1 "$PGM_REPO/tools/setup.sh"
else
  PGM_VIEWER=1 PGM_BROWSER=1 "$PGM_REPO/tools/setup.sh"
fi
say "cargo test (the method, without Postgres)"
cargo test --release --no-default-features
if [ "$tier" = all ]; then
  say "cargo check of the fuzzing harness (fuzz/, its own workspace; bash fuzz/run.sh runs it)"
  cargo check --quiet --manifest-path fuzz/Cargo.toml --bins
  say "pytest, every test (the extension, against the running server)"
  "$PGM_VENV/bin/python" -m pytest -q tests "$@"
else
  say "pytest, the fast tier (bash tools/test.sh --all runs the slow and Citus tests too)"
  "$PGM_VENV/bin/python" -m pytest -q tests -m "not slow and not citus" "$@"
fi
