#!/usr/bin/env bash
# The index's new-clip top ten at one library size, this build against earlier releases, each in
# turn on one cluster, same clips, same queries, same script (bench/index_tail.py; with --scan,
# bench/index.py, the index against sequential scans).
#
#   bash bench/releases.sh [--rounds N] [--scan] VERSION=COMMIT... [-- index_tail.py or index.py options]
#   e.g. bash bench/releases.sh --rounds 3 0.6.0=a8f7ff0 0.12.0=921f671 -- --rows 100000 --queries 100 --repeat 3
#        bash bench/releases.sh --scan 0.13.0=610e913 -- --sizes 100000 --queries 100 --out index_100k_releases
#
# A commit of this build's own version is an arm too, where its install script makes the same
# objects as this build's (a change to the library alone, before it is released): its arm is
# named VERSION-COMMIT.
#
# Each release is built from its commit (tools/package_commit.sh, cached where the upgrade test
# caches it) and gets a database of its own, `pgm_release_<version>_<commit>`, made once: a fresh
# install of that release (its SQL, its library, its default model active), and the clips of this
# cluster's `motions` table (tools/run.sh loads them) with their features computed by that
# release. This build's arm is the same, from the build installed now, in
# `pgm_release_this_build`, made afresh at every run (the build may have changed since the last).
# Every round runs every arm in turn, the system's pg_motion.so swapped and the cluster restarted
# between arms (so nothing else may use the cluster meanwhile); the installed build is put back
# on exit. Writes
# bench/results/<out>_<arm>_<round>.{json,md} (index_tail.py's or index.py's; an arm is named by
# its version, dots as underscores) and bench/results/<out>.md,
# the table of every arm and round. Needs write access to PostgreSQL's library and extension
# folders, as the upgrade test does.
set -euo pipefail
cd "$(dirname "$0")/.."
source tools/env.sh
eval "$(bash tools/cluster.sh env)"

rounds=2
bench=index_tail
scan_flag=""
releases=()
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) rounds="$2"; shift 2 ;;
    --scan) bench=index; scan_flag=" --scan"; shift ;;
    --) shift; break ;;
    *=*) releases+=("$1"); shift ;;
    *) echo "releases.sh: expected VERSION=COMMIT, --rounds N, --scan or --, got '$1'" >&2; exit 2 ;;
  esac
done
tail_args=("$@")
if [ ${#tail_args[@]} -eq 0 ]; then
  if [ "$bench" = index ]; then tail_args=(--sizes 100000 --queries 100); else tail_args=(--rows 100000 --queries 100 --repeat 3); fi
fi
out=index_releases
for ((i = 0; i < ${#tail_args[@]}; i++)); do
  [ "${tail_args[$i]}" = --out ] && out="${tail_args[$((i + 1))]}"
done

libdir="$("$PG_CONFIG" --pkglibdir)"
extdir="$("$PG_CONFIG" --sharedir)/extension"
cache="${PGM_RELEASE_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/pg_motion/releases}"
current_version="$(sed -n "s/^default_version = '\(.*\)'/\1/p" "$extdir/pg_motion.control")"
installed="$(mktemp -d)"
cp "$libdir/pg_motion.so" "$installed/pg_motion.so"
added_scripts=()

use_library() {
  bash tools/cluster.sh stop >/dev/null
  cp "$1" "$libdir/.pg_motion.so.new"
  mv "$libdir/.pg_motion.so.new" "$libdir/pg_motion.so"
  bash tools/cluster.sh start >/dev/null 2>&1
}

restore() {
  use_library "$installed/pg_motion.so"
  for s in "${added_scripts[@]}"; do rm -f "$s"; done
  rm -rf "$installed"
}
trap restore EXIT

# Whether two install scripts make the same objects: pgrx notes where each one is defined (`--
# src/FILE:LINE`) and may order independent ones otherwise, so they are compared without those
# notes, line for line in any order.
same_sql() {
  cmp -s <(grep -v '^-- src/' "$1" | LC_ALL=C sort) <(grep -v '^-- src/' "$2" | LC_ALL=C sort)
}

# The arms: version, name, library and database, this build last.
versions=()
names=()
libraries=()
databases=()
for r in "${releases[@]}"; do
  version="${r%%=*}"
  commit="${r#*=}"
  bash tools/package_commit.sh "$commit" "$cache/$commit"
  script="$extdir/pg_motion--$version.sql"
  name="$version"
  if [ "$version" = "$current_version" ]; then
    if ! same_sql "$cache/$commit/extension/pg_motion--$version.sql" "$script"; then
      echo "releases.sh: $commit's install script of $version is not this build's; name releases, or a build of this version with this build's SQL" >&2
      exit 2
    fi
    name="$version-${commit:0:7}"
  elif [ ! -e "$script" ]; then
    cp "$cache/$commit/extension/pg_motion--$version.sql" "$script"
    added_scripts+=("$script")
  fi
  versions+=("$version")
  names+=("$name")
  libraries+=("$cache/$commit/lib/pg_motion.so")
  databases+=("pgm_release_${version//./_}_${commit:0:7}")
done
versions+=("$current_version")
names+=("$current_version")
libraries+=("$installed/pg_motion.so")
databases+=(pgm_release_this_build)
PGOPTIONS="-c client_min_messages=warning" psql -d postgres -qc "DROP DATABASE IF EXISTS pgm_release_this_build WITH (FORCE)"

clips="$(mktemp)"
psql -qc "\\copy (SELECT id, name, label, meta, fps, joints FROM public.motions) TO '$clips'"
chmod a+r "$clips"
for ((a = 0; a < ${#versions[@]}; a++)); do
  db="${databases[$a]}"
  if ! psql -d postgres -qAtc "SELECT 1 FROM pg_catalog.pg_database WHERE datname = '$db'" | grep -q 1; then
    use_library "${libraries[$a]}"
    psql -d postgres -qc "CREATE DATABASE $db"
    psql -d "$db" -v ON_ERROR_STOP=1 -q <<SQL
CREATE EXTENSION pg_motion VERSION '${versions[$a]}';
CREATE TABLE public.motions (id bigint PRIMARY KEY, name text NOT NULL, label text, meta jsonb NOT NULL,
                             fps real NOT NULL, joints real[] NOT NULL, features public.motion_features);
\\copy public.motions (id, name, label, meta, fps, joints) FROM '$clips'
UPDATE public.motions SET features = public.motion_features(joints, fps);
VACUUM ANALYZE public.motions;
SQL
  fi
done
rm -f "$clips"

# Where index_tail.py writes `--out NAME`: bench/results/NAME, or NAME itself where absolute.
results() {
  case "$1" in
    /*) echo "$1" ;;
    *) echo "bench/results/$1" ;;
  esac
}
summary="$(results "$out").md"
{
  echo "# The index, this build against earlier releases"
  echo
  echo "Command: \`bash bench/releases.sh --rounds $rounds$scan_flag ${releases[*]} -- ${tail_args[*]}\` (each arm a fresh install"
  echo "of its release with its default model, the same clips, the same new-clip queries; arms in turn each round)."
  echo
  if [ "$bench" = index ]; then
    echo "| round | release | new clips p50 ms, index / sequential scan | times | library rows, the same | times | index entries a query | same answers |"
    echo "|---|---|---|---|---|---|---|---|"
  else
    echo "| round | release | p50 ms | p95 ms | entries bounded p50 | entries p95 | index MB |"
    echo "|---|---|---|---|---|---|---|"
  fi
} > "$summary"
for ((round = 1; round <= rounds; round++)); do
  for ((a = 0; a < ${#versions[@]}; a++)); do
    v="${names[$a]}"
    name="${out}_${v//./_}_$round"
    use_library "${libraries[$a]}"
    if [ "$bench" = index ]; then
      PGDATABASE="${databases[$a]}" .venv/bin/python bench/index.py "${tail_args[@]}" --out "$name" >/dev/null
    else
      PGDATABASE="${databases[$a]}" .venv/bin/python bench/index_tail.py --keep "${tail_args[@]}" --out "$name" >/dev/null
    fi
    .venv/bin/python - "$(results "$name").json" "$round" "$v" >> "$summary" <<'PY'
import json, sys
path, round_, version = sys.argv[1:]
d = json.load(open(path))
if "runs" in d:  # bench/index.py: its first library size
    r = d["runs"][0]
    n, l = r["new_clips"], r["library_rows"]
    print(f"| {round_} | {version} | {n['index_scan']['p50_ms']:.2f} / {n['sequential_scan']['p50_ms']:.0f} | "
          f"{n['latency_ratio_p50']}x | {l['index_scan']['p50_ms']:.2f} / {l['sequential_scan']['p50_ms']:.0f} | "
          f"{l['latency_ratio_p50']}x | {n['index_scan']['index_entries_per_query']:,.0f} | "
          f"{n['identical_answers']} of {n['queries']} |")
else:
    print(f"| {round_} | {version} | {d['latency_ms']['p50']:.2f} | {d['latency_ms']['p95']:.2f} | "
          f"{d['entries']['p50']:,} | {d['entries']['p95']:,} | {d['index_mb']} |")
PY
    tail -1 "$summary"
  done
done
echo "wrote $summary"
