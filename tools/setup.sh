#!/usr/bin/env bash
# Sets everything up from nothing; quick and harmless to run again.
#   Debian packages (server headers, clang for bindgen), cargo-pgrx 0.18.1, pgrx initialised against
#   the system pg_config, the extension built (release) and installed, a Python venv with the main
#   job's packages, the private cluster started and a database with the extension in it. With
#   PGM_VIEWER=1 the viewer's three.js and the tests' Python packages too; with PGM_BROWSER=1
#   Chromium for the browser tests as well; with PGM_CITUS=1 Citus; with PGM_BLENDER=1 Blender as a
#   Python module, for the tests that export FBX and glTF files.
set -euo pipefail
source "$(dirname "$0")/env.sh"
cd "$PGM_REPO"

PGRX_VERSION=0.18.1
APT_PACKAGES=(postgresql-15 postgresql-server-dev-15 libclang-dev clang python3-venv pkg-config)

if [ "$(id -u)" = 0 ]; then SUDO=(); else SUDO=(sudo); fi
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  "${SUDO[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null 2>&1; then
  [ -x "$HOME/.cargo/bin/cargo" ] && export PATH="$HOME/.cargo/bin:$PATH"
fi
command -v cargo >/dev/null 2>&1 || { say "cargo (Rust 1.95) is needed and not installed"; exit 1; }

if ! cargo pgrx --version 2>/dev/null | grep -q "$PGRX_VERSION"; then
  # An unoptimised build: it compiles in 2 minutes instead of 5 on two cores, and `cargo pgrx
  # install` takes as long with it (the work is the extension's own build).
  say "installing cargo-pgrx $PGRX_VERSION (about 2 minutes, once)"
  cargo install cargo-pgrx --version "$PGRX_VERSION" --locked --debug >/dev/null
fi
if ! grep -qs '^pg15' "${PGRX_HOME:-$HOME/.pgrx}/config.toml"; then
  say "initialising pgrx against $PG_CONFIG"
  cargo pgrx init --pg15 "$PG_CONFIG" >/dev/null
fi

say "building and installing the extension (release)"
if [ "$(id -u)" = 0 ]; then
  cargo pgrx install --release --pg-config "$PG_CONFIG" >/dev/null
else
  cargo pgrx install --release --sudo --pg-config "$PG_CONFIG" >/dev/null
fi

# Citus, for the scale-out tests and bench/citus.py, only when asked (PGM_CITUS=1, as
# `tools/test.sh --all` does): built from the vendored source by ../shared/tools/build_citus.sh
# (about 10 minutes, once per machine, as root). The main job and the fast tests never use it.
citus_tools="${PGM_CITUS_TOOLS:-$PGM_REPO/../shared/tools}"
if [ "${PGM_CITUS:-0}" = 1 ] && [ ! -f "$("$PG_CONFIG" --pkglibdir)/citus.so" ]; then
  if [ -f "$citus_tools/build_citus.sh" ] && [ "$(id -u)" = 0 ]; then
    say "building Citus 13.2.2 into $("$PG_CONFIG" --pkglibdir) (about 10 minutes, once)"
    PG_CONFIG="$PG_CONFIG" bash "$citus_tools/build_citus.sh"
  else
    say "Citus is not installed (no $citus_tools/build_citus.sh run as root): the scale-out tests will skip"
  fi
fi

if [ ! -x "$PGM_VENV/bin/python" ]; then
  say "creating the Python environment in $PGM_VENV"
  python3 -m venv "$PGM_VENV"
fi
# Python packages, pinned: what the main job uses (tools/requirements.txt), and with PGM_VIEWER=1
# or PGM_BROWSER=1 what the viewer and the tests use too (tests/requirements.txt); installed
# again when a list changes.
requirements="$PGM_REPO/tools/requirements.txt"
if [ "${PGM_VIEWER:-0}" = 1 ] || [ "${PGM_BROWSER:-0}" = 1 ]; then
  requirements="$PGM_REPO/tests/requirements.txt"
fi
want_py="$(cat "$requirements" "$PGM_REPO/tools/requirements.txt" | md5sum)"
if ! grep -qxF "$want_py" "$PGM_VENV/requirements.md5" 2>/dev/null; then
  say "installing the Python packages of ${requirements#"$PGM_REPO/"}"
  "$PGM_VENV/bin/pip" install -q --disable-pip-version-check -r "$requirements"
  echo "$want_py" >> "$PGM_VENV/requirements.md5"
fi
# The Python client (python/), installed from the checkout as a user would, editable so that the
# tests run the checkout's code (its dependencies are pinned above); again when pyproject.toml changes.
want="$(md5sum < "$PGM_REPO/python/pyproject.toml")"
if [ "$(cat "$PGM_VENV/pg_motion.md5" 2>/dev/null)" != "$want" ]; then
  "$PGM_VENV/bin/pip" install -q --disable-pip-version-check --no-deps -e "$PGM_REPO/python"
  echo "$want" > "$PGM_VENV/pg_motion.md5"
fi

# The viewer's JavaScript (three.js, pinned by package-lock.json), for tools/view.sh and the
# tests (PGM_VIEWER=1): npm ci, again when the lock changes. The browser tests' Chromium and
# chromedriver, from Debian (PGM_BROWSER=1, as tools/test.sh does).
viewer_dir="$PGM_REPO/python/pg_motion/viewer"
if [ "${PGM_VIEWER:-0}" = 1 ] || [ "${PGM_BROWSER:-0}" = 1 ]; then
  want_js="$(md5sum < "$viewer_dir/package-lock.json")"
  if [ "$(cat "$viewer_dir/node_modules/.lock.md5" 2>/dev/null)" != "$want_js" ]; then
    if ! command -v npm >/dev/null 2>&1; then
      say "installing Node.js and npm (Debian packages), for the viewer's three.js"
      "${SUDO[@]}" apt-get update -qq
      DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq nodejs npm >/dev/null
    fi
    say "installing the viewer's JavaScript (npm ci in $viewer_dir)"
    (cd "$viewer_dir" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
    echo "$want_js" > "$viewer_dir/node_modules/.lock.md5"
  fi
fi
if [ "${PGM_BROWSER:-0}" = 1 ]; then
  missing=()
  for p in chromium chromium-driver; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    say "installing ${missing[*]} (Debian packages), for the viewer's browser tests"
    "${SUDO[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq "${missing[@]}" >/dev/null
  fi
fi

# Blender (bpy, Python 3.11 wheels) in an environment of its own outside the work tree, for the
# tests that make FBX and glTF files with its exporters (PGM_BLENDER=1, as tools/test.sh --all
# does); again when its list changes.
if [ "${PGM_BLENDER:-0}" = 1 ]; then
  blender_list="$PGM_REPO/tests/requirements-blender.txt"
  want_bpy="$(md5sum < "$blender_list")"
  if [ "$(cat "$PGM_BLENDER_VENV/requirements.md5" 2>/dev/null)" != "$want_bpy" ]; then
    command -v python3.11 >/dev/null 2>&1 || { say "Blender's Python module needs python3.11"; exit 1; }
    say "installing Blender as a Python module in $PGM_BLENDER_VENV"
    rm -rf "$PGM_BLENDER_VENV"
    python3.11 -m venv "$PGM_BLENDER_VENV"
    "$PGM_BLENDER_VENV/bin/pip" install -q --disable-pip-version-check -r "$blender_list"
    echo "$want_bpy" > "$PGM_BLENDER_VENV/requirements.md5"
  fi
fi

# A server started before this install keeps the old library loaded: restart it (a cluster made
# now gets the extension this install just wrote).
new_cluster=0
[ -s "$PGM_DATA/PG_VERSION" ] || new_cluster=1
"$PGM_REPO/tools/cluster.sh" restart

# A database made by an earlier release is updated in place (ALTER EXTENSION ... UPDATE runs the
# upgrade scripts in sql/, keeping every table, index and model). Only a development build whose
# install script changed without a new version makes the extension anew in the main database
# (dropping its motion_features columns, so the main job's table goes too; tools/run.sh loads it
# again).
version="$(sed -n "s/^default_version = '\(.*\)'/\1/p" "$("$PG_CONFIG" --sharedir)/extension/pg_motion.control")"
installed="$("$PG_BIN/psql" -Atqc "SELECT extversion FROM pg_extension WHERE extname = 'pg_motion'")"
# What the install script is made of: the hand-written SQL and the order schema.rs gives it
# (pgrx's generated script orders its parts differently from build to build).
stamp="$PGM_CLUSTER_DIR/extension.md5"
now="$version $(cat "$PGM_REPO/src/postgres/schema.rs" "$PGM_REPO"/sql/install/*.sql | md5sum | cut -d' ' -f1)"
if [ "$new_cluster" = 1 ]; then
  echo "$now" > "$stamp"
elif [ -n "$installed" ] && [ "$installed" != "$version" ]; then
  say "updating the extension in database $PGM_DB from $installed to $version"
  "$PG_BIN/psql" -q -v ON_ERROR_STOP=1 -c "ALTER EXTENSION pg_motion UPDATE" >/dev/null
  echo "$now" > "$stamp"
elif [ "$(cat "$stamp" 2>/dev/null)" != "$now" ]; then
  say "the extension's SQL changed within version $version: making it anew in database $PGM_DB (and dropping its table motions)"
  "$PG_BIN/psql" -q -v ON_ERROR_STOP=1 -c "DROP TABLE IF EXISTS motions" \
    -c "DROP EXTENSION IF EXISTS pg_motion CASCADE" -c "CREATE EXTENSION pg_motion" >/dev/null
  echo "$now" > "$stamp"
fi
say "ready: tools/cluster.sh psql opens psql on database $PGM_DB"
