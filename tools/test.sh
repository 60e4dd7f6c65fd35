#!/usr/bin/env bash
# Runs every test: the plain-Rust unit tests (no Postgres) and the end-to-end tests against the
# private cluster (set up first if needed). Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "$0")/env.sh"
cd "$PGM_REPO"
"$PGM_REPO/tools/setup.sh"
say "cargo test (the method, without Postgres)"
cargo test --release --no-default-features
say "pytest (the extension, against the running server)"
"$PGM_VENV/bin/python" -m pytest -q tests "$@"
