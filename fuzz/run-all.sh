#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each (default 600), two at a time, and prints
# libFuzzer's final statistics (executions, coverage) per target.
#   bash fuzz/run-all.sh [SECONDS]
set -u
cd "$(dirname "$0")"
secs=${1:-600}
targets=(decoders input_stage candump config envelope_cbor pipeline)
mkdir -p logs
run() {
  mkdir -p "corpus/$1"
  cargo +nightly fuzz run -O "$1" "corpus/$1" -- -max_total_time="$secs" -print_final_stats=1 \
    -rss_limit_mb=4096 > "logs/$1.log" 2>&1
  echo "$1 exit $?" >> logs/summary.txt
}
: > logs/summary.txt
for ((i = 0; i < ${#targets[@]}; i += 2)); do
  run "${targets[i]}" &
  if (( i + 1 < ${#targets[@]} )); then run "${targets[i+1]}" & fi
  wait
done
for t in "${targets[@]}"; do
  printf '%-14s ' "$t"
  grep -E "^stat::number_of_executed_units|^stat::average_exec_per_sec|^#[0-9]+.*DONE" "logs/$t.log" | tr '\n' ' '
  grep -oE "cov: [0-9]+ ft: [0-9]+" "logs/$t.log" | tail -1
done
cat logs/summary.txt
