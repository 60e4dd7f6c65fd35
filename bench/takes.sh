#!/usr/bin/env bash
# Long takes as they are recorded, on the development data (bench/takes.py, 2 to 3 minutes): clips
# joined with no two neighbours of one class, in a plain random order, and as runs of three to ten
# repetitions back to back; each with the model retrained on the takes' clips and with the
# installed default model. Then cutting against 0.6.0 (bench/cutting.py, 1 minute). Writes
# bench/results/takes*.md and cutting.md (and their JSON).
set -euo pipefail
source "$(dirname "$0")/../tools/env.sh"
cd "$PGM_REPO"
eval "$(bash tools/cluster.sh env)"
for arrangement in distinct shuffled runs; do
  for model in retrained default; do
    out=takes
    [ "$arrangement" = distinct ] || out="${out}_$arrangement"
    [ "$model" = retrained ] || out="${out}_$model"
    "$PGM_VENV/bin/python" bench/takes.py --arrangement "$arrangement" --model "$model" --out "$out" >/dev/null
    grep -h "HDM05 mean" "bench/results/$out.md" | sed "s/^/$arrangement, $model: /"
  done
done
"$PGM_VENV/bin/python" bench/cutting.py --rounds 9 >/dev/null
grep -h "times as fast" bench/results/cutting.md
