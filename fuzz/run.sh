#!/usr/bin/env bash
# Fuzzes the parsers that take untrusted input: motion_features text input and binary receive,
# the BVH importer and the ASF/AMC importer (cargo fuzz, libFuzzer, nightly Rust).
#   bash fuzz/run.sh [SECONDS_PER_TARGET]      default 120
# Each target starts from fuzz/seeds/<target> and keeps what it finds in fuzz/corpus/<target>
# (not committed); a crash is written to fuzz/artifacts/<target>/ and becomes a regression test.
# The summary (executions, corpus, crashes) goes to bench/results/fuzz.md.
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-120}"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
cargo +nightly fuzz build -O >/dev/null
out=../bench/results/fuzz.md
{
  echo "# Fuzzing"
  echo
  echo "\`bash fuzz/run.sh $seconds\` on $(nproc) cores, $(date -u +%Y-%m-%d); one job a target, ${seconds} s each."
  echo
  echo "| target | executions | executions/s | corpus | crashes |"
  echo "|---|---|---|---|---|"
} > "$out"
status=0
for target in text_input binary_receive bvh asf_amc; do
  mkdir -p "corpus/$target" "artifacts/$target"
  log="artifacts/$target/last.log"
  set +e
  cargo +nightly fuzz run -O "$target" "corpus/$target" "seeds/$target" -- \
    -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
    -artifact_prefix="artifacts/$target/" >"$log" 2>&1
  rc=$?
  set -e
  runs=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | grep -o '[0-9]*$' || true)
  [ -n "$runs" ] || runs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  crashes=$(find "artifacts/$target" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' \) | wc -l)
  corpus=$(find "corpus/$target" -type f | wc -l)
  echo "| $target | $runs | $(( ${runs:-0} / seconds )) | $corpus | $crashes |" >> "$out"
  [ "$rc" = 0 ] || status=1
done
cat "$out"
exit $status
