#!/usr/bin/env bash
# Builds the extension as a past commit had it (a release users may still run), for the upgrade
# test: its library and install script, without installing them.
#   tools/package_commit.sh COMMIT OUT_DIR
# Writes OUT_DIR/lib/pg_motion.so and OUT_DIR/extension/pg_motion--VERSION.sql (and the control
# file); a second call with the same OUT_DIR returns at once.
set -euo pipefail
source "$(dirname "$0")/env.sh"
commit="$1"
out="$2"
[ -s "$out/commit" ] && [ "$(cat "$out/commit")" = "$commit" ] && exit 0
src="$(mktemp -d)"
trap 'rm -rf "$src"' EXIT
git -C "$PGM_REPO" archive "$commit" | tar -x -C "$src"
# A target folder of its own: builds of one crate name share output paths, so a shared folder
# would mix this build's library and SQL with the checkout's.
CARGO_TARGET_DIR="$out.target" cargo pgrx package --manifest-path "$src/Cargo.toml" \
  --pg-config "$PG_CONFIG" --out-dir "$src/package" >/dev/null
rm -rf "$out"
mkdir -p "$out/lib" "$out/extension"
cp "$(find "$src/package" -name 'pg_motion.so' | head -1)" "$out/lib/"
find "$src/package" -path '*/extension/*' -name 'pg_motion*' -exec cp {} "$out/extension/" \;
echo "$commit" > "$out/commit"
