# Shared settings of the pg_motion tools; sourced, not run.
# Override any of them in the environment: PG_CONFIG, PGM_PORT, PGM_CLUSTER_DIR, PGM_DB.

PGM_REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PG_CONFIG="${PG_CONFIG:-/usr/lib/postgresql/15/bin/pg_config}"
PG_BIN="${PG_BIN:-$("$PG_CONFIG" --bindir 2>/dev/null || echo /usr/lib/postgresql/15/bin)}"
# A port away from a system Postgres' 5432.
PGM_PORT="${PGM_PORT:-54329}"
PGM_DB="${PGM_DB:-pg_motion}"
PGM_VENV="${PGM_VENV:-$PGM_REPO/.venv}"
# Blender as a Python module (tests/requirements-blender.txt), for the tests that make FBX and
# glTF files with Blender's exporters: 1 GB installed, so kept outside the work tree, once a machine.
export PGM_BLENDER_VENV="${PGM_BLENDER_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/pg_motion/blender-venv}"

# The server runs as the `postgres` OS user when we are root (Postgres refuses root), as
# ourselves otherwise.
if [ "$(id -u)" = 0 ]; then
  PGM_OS_USER=postgres
  as_server_user() { runuser -u postgres -- "$@"; }
else
  PGM_OS_USER="$(id -un)"
  as_server_user() { "$@"; }
fi

# The cluster lives in the checkout when the server user can reach it, otherwise in a folder of
# this checkout's own under /tmp (CI may clone under a directory `postgres` cannot enter).
if [ -z "${PGM_CLUSTER_DIR:-}" ]; then
  if as_server_user test -x "$PGM_REPO" -a -r "$PGM_REPO" 2>/dev/null; then
    PGM_CLUSTER_DIR="$PGM_REPO/.cluster"
  else
    PGM_CLUSTER_DIR="/tmp/pg_motion-$(printf '%s' "$PGM_REPO" | md5sum | cut -c1-10)"
  fi
fi
PGM_DATA="$PGM_CLUSTER_DIR/data"
PGM_SOCKET="$PGM_CLUSTER_DIR/socket"
export PGM_LOG="$PGM_CLUSTER_DIR/server.log"

# What clients (psql, psycopg, the tests) use to connect.
export PGHOST="$PGM_SOCKET" PGPORT="$PGM_PORT" PGUSER="$PGM_OS_USER" PGDATABASE="$PGM_DB"

say() { printf '\033[1m[pg_motion]\033[0m %s\n' "$*" >&2; }
