#!/usr/bin/env bash
# Fuzzes the parsers that take untrusted input: motion_features text input and binary receive,
# the index keys a damaged page could hold,
# the BVH, ASF/AMC, FBX and glTF importers and the FBX array pass (cargo fuzz, libFuzzer,
# nightly Rust).
#   bash fuzz/run.sh [SECONDS_PER_TARGET]      default 120
# Each target starts from fuzz/seeds/<target> (fbx_arrays from the FBX seeds) and keeps what it
# finds in fuzz/corpus/<target> (not committed); a crash is written to fuzz/artifacts/<target>/
# and becomes a regression test.
# The summary (executions, corpus, crashes) goes first in bench/results/fuzz.md, above earlier runs.
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-120}"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
# ufbx's and libdeflate's C is built with the same coverage and address checks as the Rust.
export CC=clang CFLAGS="-fsanitize=fuzzer-no-link,address"
cargo +nightly fuzz build -O >/dev/null
out=../bench/results/fuzz.md
targets="${PGM_FUZZ_TARGETS:-text_input binary_receive bvh asf_amc fbx fbx_arrays gltf index_keys}"
# The targets run side by side, one job each, sharing the machine's cores.
fuzz_one() {
  local target=$1
  mkdir -p "corpus/$target" "artifacts/$target"
  # FBX files, even tiny ones, carry a 100 kB header of templates.
  local max_len=65536
  [ "${target%_arrays}" = fbx ] && max_len=262144
  # The FBX passes share the FBX seeds.
  cargo +nightly fuzz run -O "$target" "corpus/$target" "seeds/${target%_arrays}" -- \
    -max_total_time="$seconds" -max_len="$max_len" -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="artifacts/$target/" >"artifacts/$target/last.log" 2>&1
}
pids=()
for target in $targets; do
  fuzz_one "$target" &
  pids+=($!)
done
status=0
for pid in "${pids[@]}"; do
  wait "$pid" || status=1
done
# This run's section goes first in the log, above the runs before it.
earlier="$(awk 'found || /^`/ {found = 1; print}' "$out" 2>/dev/null || true)"
{
  echo "# Fuzzing"
  echo
  echo "Runs of \`bash fuzz/run.sh\` (cargo fuzz, libFuzzer; ufbx's C built with the same coverage and"
  echo "address checks as the Rust), newest first, each from the corpus the runs before it left. What a"
  echo "run finds becomes a regression test in \`tests/fixtures/fuzz/<target>/\`, fixed before the next run."
  echo
  echo "\`${PGM_FUZZ_TARGETS:+PGM_FUZZ_TARGETS=\"$targets\" }bash fuzz/run.sh $seconds\` on $(nproc) cores, $(date -u +%Y-%m-%d); the targets side by side, one job each, ${seconds} s."
  echo
  echo "| target | executions | executions/s | corpus | crashes |"
  echo "|---|---|---|---|---|"
} > "$out.new"
for target in $targets; do
  log="artifacts/$target/last.log"
  runs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | grep -o '[0-9]*$' || true)
  [ -n "$runs" ] || runs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  crashes=$(find "artifacts/$target" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | wc -l)
  corpus=$(find "corpus/$target" -type f | wc -l)
  echo "| $target | $runs | $(( ${runs:-0} / seconds )) | $corpus | $crashes |" >> "$out.new"
done
if [ -n "$earlier" ]; then
  printf '\n%s\n' "$earlier" >> "$out.new"
fi
mv "$out.new" "$out"
cat "$out"
exit $status
