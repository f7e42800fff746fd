#!/usr/bin/env bash
# Checks the units with systemd's own tools: `systemd-analyze verify` (with ExecStart
# pointed at the freshly built binaries, since nothing is installed here) and the
# offline security exposure score (target ≤ 2.0 for every unit), and that the daemon
# and the display share a private /dev/shm while the daemon keeps no capability.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=${1:?usage: check-units.sh TARGET_DIR (e.g. target/debug)}
bin=$(cd "$bin" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for u in rollwatchd.service rollwatch-display.service rollwatch-fleet.service rollwatch-web.service rollwatch-vcan@.service; do
  sed -e "s#/usr/bin/rollwatchd#$bin/rollwatchd#" -e "s#/usr/bin/rollwatch-display#$bin/rollwatch-display#" -e "s#/usr/bin/rollwatch-fleet#$bin/rollwatch-fleet#" -e "s#/usr/bin/rollwatch-web#$bin/rollwatch-web#" -e "s#/usr/bin/rollwatch #$bin/rollwatch #" "$here/$u" > "$tmp/$u"
done
cp "$tmp/rollwatch-vcan@.service" "$tmp/rollwatch-vcan@vcan0.service"
out=$(cd "$tmp" && systemd-analyze verify --man=no ./rollwatchd.service ./rollwatch-display.service ./rollwatch-fleet.service ./rollwatch-web.service ./rollwatch-vcan@vcan0.service 2>&1 || true)
# Only complaints about our own units count (not about the host's).
bad=$(printf '%s\n' "$out" | grep -E '^rollwatch' || true)
if [ -n "$bad" ]; then
  printf 'systemd-analyze verify:\n%s\n' "$bad" >&2
  exit 1
fi
echo "systemd-analyze verify: ok"
fail=0
# The trust model's part in the units: the daemon and the display share a /dev/shm of
# rollwatch's own; the daemon keeps no capability.
for u in rollwatchd.service rollwatch-display.service rollwatch-fleet.service rollwatch-web.service; do
  grep -qx 'BindPaths=/run/rollwatch-ipc:/dev/shm' "$here/$u" || { echo "$u: no private /dev/shm" >&2; fail=1; }
done
grep -qx 'CapabilityBoundingSet=' "$here/rollwatchd.service" || { echo "rollwatchd.service keeps capabilities" >&2; fail=1; }
if grep -q '^AmbientCapabilities=.' "$here/rollwatchd.service"; then echo "rollwatchd.service has ambient capabilities" >&2; fail=1; fi
grep -q '^d /run/rollwatch-ipc 0700 rollwatch rollwatch' "$here/tmpfiles.d/rollwatch.conf" || { echo "tmpfiles.d: no /run/rollwatch-ipc" >&2; fail=1; }
# iceoryx2's root path: rollwatch's own directory in /run, never the shared /tmp.
grep -q '^d /run/rollwatch-iox 0700 rollwatch rollwatch' "$here/tmpfiles.d/rollwatch.conf" || { echo "tmpfiles.d: no /run/rollwatch-iox" >&2; fail=1; }
for u in rollwatchd.service rollwatch-display.service rollwatch-fleet.service rollwatch-web.service; do
  grep -qx 'ReadWritePaths=/run/rollwatch-iox' "$here/$u" || { echo "$u: iceoryx2's root path not writable" >&2; fail=1; }
  if grep -q '/tmp/iceoryx2' "$here/$u"; then echo "$u: names the shared /tmp/iceoryx2" >&2; fail=1; fi
done
echo "private /dev/shm and no capabilities: $([ $fail = 0 ] && echo ok || echo FAILED)"
for u in rollwatchd.service rollwatch-display.service rollwatch-vcan@vcan0.service rollwatch-fleet.service rollwatch-web.service; do
  target=2.0
  score=$(cd "$tmp" && systemd-analyze security --offline=yes "./$u" 2>/dev/null | sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
  echo "$u: exposure $score (target <= $target)"
  awk -v s="$score" -v t="$target" 'BEGIN { exit !(s != "" && s <= t) }' || fail=1
done
exit $fail
