#!/usr/bin/env bash
# Queries by part of the body, on the shared data (bench/retrieval.rs with --part): the held-out
# protocols (HDM05 across actors, Bandai-2 across styles) with queries restricted to the arms, the
# legs, and the head and hands, against DTW over the same joints; and `halves`, clips stitched
# from an upper body of one class and legs of another, judged by the half a part query asks for,
# with the whole-body query judged both ways for comparison; the head and hands' queries also as
# three tracked points. One JSON a run into
# bench/results/parts/, then bench/results/parts.md (bench/report.py --parts). About 15 minutes
# on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
out=bench/results/parts
common=(--default-model --sample-queries 100 --timing-queries 5)
run() {
  local name=$1
  shift
  cargo run --release --no-default-features --example retrieval -- "${common[@]}" "$@" --out "$out/$name"
}
for part in arms legs; do
  run "$part" --protocols actors,styles,halves --part "$part"
done
# The head and hands also as three tracked points (the query's head and wrists alone).
run head_hands --protocols actors,styles,halves --part head_hands --tracked
run whole_body_upper --protocols actors,styles,halves --judge upper
run whole_body_lower --protocols halves --judge lower
"${PGM_VENV:-.venv}/bin/python" bench/report.py --parts
