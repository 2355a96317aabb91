#!/usr/bin/env bash
# The WebSocket rows beside their anchor: benches/ws_roundtrip.rs against the release service
# (which it starts) and against the ceiling's echo (benches/ceiling.rs: the same axum
# WebSocket stack answering every message with itself), alternately, ROUNDS times each.
# Prints every run, then the medians and the ratios service / echo.
#
#   benches/ws_ceiling.sh [ROUNDS] [POLICY] [ROUND_TRIPS] [MESSAGES]
#
# (default: 3 mpdm 20000 full). MESSAGES `scene` sends scene updates on /v1/ws/scene
# (benches/ws_roundtrip.rs says what they hold); the echo gets the same messages.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-3}"
policy="${2:-mpdm}"
trips="${3:-20000}"
messages="${4:-full}"
executables() {
  cargo build --release --quiet -p dcmrta --bench ws_roundtrip --bench ceiling --message-format=json 2> /dev/null \
    | python3 -c 'import json,sys
for m in map(json.loads, sys.stdin):
    if m.get("executable"): print(m["target"]["name"], m["executable"])'
}
declare -A exe
while read -r name path; do exe[$name]="$path"; done < <(executables)
work="$(mktemp -d)"
"${exe[ceiling]}" 127.0.0.1:0 > "$work/ceiling.out" 2> "$work/ceiling.err" &
ceiling=$!
trap 'kill "$ceiling" 2> /dev/null || true; rm -rf "$work"' EXIT
for _ in $(seq 100); do grep -q "listening on" "$work/ceiling.out" 2> /dev/null && break; sleep 0.1; done
echo_url="$(sed -n 's/.*listening on http:\/\/\([^ ]*\).*/ws:\/\/\1\/v1\/ws/p' "$work/ceiling.out" | head -1)"
[ -n "$echo_url" ] || { echo "the ceiling did not start" >&2; exit 1; }
: > "$work/runs.txt"
for round in $(seq "$rounds"); do
  echo "round $round echo:"
  DCMRTA_WS_URL="$echo_url" DCMRTA_WS_ECHO=1 "${exe[ws_roundtrip]}" "$policy" "$trips" "$messages" | sed 's/^/  /' | tee -a "$work/echo.txt"
  echo "round $round service:"
  "${exe[ws_roundtrip]}" "$policy" "$trips" "$messages" | sed 's/^/  /' | tee -a "$work/service.txt"
done
python3 - "$work/echo.txt" "$work/service.txt" <<'PY'
import re, statistics, sys
def read(path):
    p50, pipe = [], []
    for line in open(path):
        m = re.search(r"p50 (\d+) µs", line)
        if m: p50.append(float(m.group(1)))
        m = re.search(r"([\d.]+) answers/s", line)
        if m: pipe.append(float(m.group(1)))
    return statistics.median(p50), statistics.median(pipe)
(e50, epipe), (s50, spipe) = read(sys.argv[1]), read(sys.argv[2])
print(f"median echo: p50 {e50:.0f} µs, {epipe:.0f} answers/s with 16 in flight")
print(f"median service: p50 {s50:.0f} µs, {spipe:.0f} answers/s with 16 in flight")
print(f"service / echo: p50 {s50 / e50:.2f}×, answers/s {spipe / epipe:.2f}×")
PY
