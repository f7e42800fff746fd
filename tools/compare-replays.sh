#!/usr/bin/env bash
# Behaviour unchanged? Replays every log offline with two `rollwatch` binaries and compares
# the outputs byte for byte: every replay/ scenario, shared/real-logs, a 500 000-frame log
# and five hostile inputs (binary, CRLF, no final newline, a 100 kB line, garbage lines), as
# CSV, JSON lines and CBOR, on standard output too, with the messages and exit statuses
# (the timing in the summary line left out). Prints "all identical" or each difference.
#
#   git worktree add /tmp/before <rev> && (cd /tmp/before && cargo build --release --bin rollwatch)
#   cargo build --release --bin rollwatch
#   bash tools/compare-replays.sh /tmp/before/target/release/rollwatch target/release/rollwatch
set -uo pipefail
[ $# -eq 2 ] || { echo "usage: $0 OLD_ROLLWATCH NEW_ROLLWATCH" >&2; exit 2; }
old=$(realpath "$1") new=$(realpath "$2")
cd "$(dirname "$0")/.."
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT

for i in $(seq 1 57); do cat replay/fast-turn-flat.log; done | head -500000 > "$work/big.log"
head -c 20000 /dev/urandom > "$work/binary.log"
sed 's/$/\r/' replay/contour-15.log > "$work/crlf.log"
head -c -1 replay/dropout-slope.log > "$work/no-final-newline.log"
{ head -100 replay/contour-15.log
  printf '(1.0) can0 %s#\n' "$(head -c 100000 /dev/zero | tr '\0' 'A')"
  tail -n +101 replay/contour-15.log; } > "$work/long-line.log"
awk 'NR%7==0{print "garbage line here"} {print}' replay/downhill-25.log > "$work/garbage.log"

logs=(replay/*.log)
[ -d ../shared/real-logs ] && logs+=(../shared/real-logs/*.log)
logs+=("$work"/*.log)

run() { # BIN LOG OUT-EXT TAG
  local out="$work/$4.$3"
  rm -f "$out"
  "$1" replay "$2" --offline --out "$out" > "$work/$4.stdout" 2> "$work/$4.stderr"
  echo "exit $?" >> "$work/$4.stderr"
  sed -E -i 's/in [0-9.]+ s \([0-9.]+ M frames\/s\)//' "$work/$4.stderr"
  "$1" replay "$2" --offline --format "$3" > "$work/$4.piped" 2> /dev/null
}
fail=0
for log in "${logs[@]}"; do
  for ext in csv jsonl cbor; do
    run "$old" "$log" "$ext" old
    run "$new" "$log" "$ext" new
    for part in "$ext" stdout stderr piped; do
      a="$work/old.$part" b="$work/new.$part"
      [ -e "$a" ] || [ -e "$b" ] || continue
      cmp -s "$a" "$b" || { echo "differs: $log ($ext, $part)"; fail=1; }
    done
  done
done
[ "$fail" = 0 ] && echo "all identical (${#logs[@]} logs × csv, jsonl, cbor)"
exit "$fail"
