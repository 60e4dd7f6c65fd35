#!/usr/bin/env bash
# The private Postgres cluster of this checkout.
#   tools/cluster.sh start    create (first time) and start it, create the database and extension
#   tools/cluster.sh stop     stop it
#   tools/cluster.sh status   is it running, and where
#   tools/cluster.sh psql     open psql on the database (extra arguments go to psql)
#   tools/cluster.sh env      print the PG* variables, for `eval "$(tools/cluster.sh env)"`
#   tools/cluster.sh crash    stop it as a crash would (immediate shutdown, no checkpoint) and start
#                             it again, so that it recovers from its WAL (the tests use it)
set -euo pipefail
source "$(dirname "$0")/env.sh"

running() { as_server_user "$PG_BIN/pg_ctl" -D "$PGM_DATA" status >/dev/null 2>&1; }

start() {
  if [ ! -s "$PGM_DATA/PG_VERSION" ]; then
    say "creating a cluster in $PGM_DATA (port $PGM_PORT)"
    mkdir -p "$PGM_CLUSTER_DIR"
    [ "$(id -u)" = 0 ] && chown "$PGM_OS_USER" "$PGM_CLUSTER_DIR"
    as_server_user mkdir -p "$PGM_SOCKET"
    as_server_user "$PG_BIN/initdb" -D "$PGM_DATA" -U "$PGM_OS_USER" --auth=trust \
      --encoding=UTF8 --locale=C >/dev/null
    cat <<CONF | as_server_user tee -a "$PGM_DATA/postgresql.conf" >/dev/null
# pg_motion's private cluster (its port is given at each start: PGM_PORT, tools/env.sh)
listen_addresses = ''
unix_socket_directories = '$PGM_SOCKET'
shared_buffers = 512MB
work_mem = 64MB
maintenance_work_mem = 512MB
max_parallel_workers_per_gather = 2
fsync = on
CONF
  fi
  if ! running; then
    # Without RUST_BACKTRACE: with it, errors raised through Rust frames carry a backtrace in DETAIL.
    as_server_user env -u RUST_BACKTRACE -u RUST_LIB_BACKTRACE \
      "$PG_BIN/pg_ctl" -D "$PGM_DATA" -l "$PGM_LOG" -o "-p $PGM_PORT" -w -t 60 start >/dev/null
    say "server started on port $PGM_PORT, socket $PGM_SOCKET"
  fi
  if ! "$PG_BIN/psql" -d postgres -Atqc "SELECT 1 FROM pg_database WHERE datname = '$PGM_DB'" | grep -q 1; then
    "$PG_BIN/createdb" "$PGM_DB"
  fi
  "$PG_BIN/psql" -q -v ON_ERROR_STOP=1 -c "CREATE EXTENSION IF NOT EXISTS pg_motion" >/dev/null
}

case "${1:-status}" in
  start) start ;;
  stop)
    if running; then as_server_user "$PG_BIN/pg_ctl" -D "$PGM_DATA" -m fast -w stop >/dev/null; say "stopped"; else say "not running"; fi ;;
  restart)
    if running; then as_server_user "$PG_BIN/pg_ctl" -D "$PGM_DATA" -m fast -w stop >/dev/null; fi
    start ;;
  status)
    if running; then say "running: data $PGM_DATA, socket $PGM_SOCKET, port $PGM_PORT, database $PGM_DB"; else say "not running (data $PGM_DATA)"; exit 3; fi ;;
  crash)
    as_server_user "$PG_BIN/pg_ctl" -D "$PGM_DATA" -m immediate -w stop >/dev/null
    start ;;
  psql) shift; exec "$PG_BIN/psql" "$@" ;;
  env) printf 'export PGHOST=%q PGPORT=%q PGUSER=%q PGDATABASE=%q\n' "$PGHOST" "$PGPORT" "$PGUSER" "$PGDATABASE" ;;
  *) echo "usage: $0 start|stop|restart|status|psql|env|crash" >&2; exit 2 ;;
esac
