#!/usr/bin/env bash
# Load check of `POST /v1/allocate` over loopback keep-alive (issue 5's performance target):
# starts the release service on a free port with a fresh SQLite file, drives it with wrk
# (Debian package `wrk`) for DURATION seconds, stops it with SIGTERM and checks that every
# decision made it into the database.
#
#   benches/service_load.sh [DURATION_SECONDS] [CONNECTIONS] [POLICY] [ROBOTS]
#
# The body is one decision on layout A with a 10-task queue; by default MPDM and 100 robots
# (the issue's setting: N = 10, M = 100).
set -euo pipefail
cd "$(dirname "$0")/.."
duration="${1:-10}"
connections="${2:-16}"
policy="${3:-mpdm}"
fleet="${4:-100}"
command -v wrk > /dev/null || { echo "wrk not found: apt-get install wrk" >&2; exit 2; }
# DCMRTA_NO_BUILD=1 uses target/release/dcmrta as it is (e.g. as `cargo bench` left it).
[ -n "${DCMRTA_NO_BUILD:-}" ] || cargo build --release --quiet -p dcmrta
work="$(mktemp -d)"
trap 'kill "$server" 2> /dev/null || true; rm -rf "$work"' EXIT

target/release/dcmrta serve --listen 127.0.0.1:0 --database-url "sqlite://$work/load.db?mode=rwc" \
  > "$work/serve.out" 2> "$work/serve.err" &
server=$!
for _ in $(seq 100); do grep -q "listening on" "$work/serve.out" 2> /dev/null && break; sleep 0.1; done
url="$(sed -n 's/.*listening on \(http:\/\/[^ ]*\).*/\1/p' "$work/serve.out" | head -1)"
[ -n "$url" ] || { echo "the service did not start:" >&2; cat "$work/serve.err" >&2; exit 1; }

# Free rows of layout A (the shelves are rows 6–7, 14–15, …, 54–55).
rows=(1 3 10 12 18 26 34 42 50 58)
robots='[{"id":1,"position":{"x":1,"y":1},"remaining_time":0}'
for i in $(seq 2 "$fleet"); do robots="$robots,{\"id\":$i,\"position\":{\"x\":$((i % 64)),\"y\":${rows[$((i % 10))]}},\"remaining_time\":$((i % 17)).5}"; done
robots="$robots]"
queue='[{"id":100,"origin":{"x":5,"y":1},"destination":{"x":20,"y":1}}'
for i in $(seq 1 9); do queue="$queue,{\"id\":$((100 + i)),\"origin\":{\"x\":$((i * 6 + 3)),\"y\":${rows[$i]}},\"destination\":{\"x\":$((60 - i * 5)),\"y\":${rows[$((9 - i))]}}}"; done
queue="$queue]"
body="{\"layout\":\"A\",\"policy\":\"$policy\",\"free_robot\":1,\"robots\":$robots,\"queue\":$queue}"
curl -sS "$url/v1/allocate" -H 'content-type: application/json' -d "$body" | tee "$work/first.json" | grep -q decision_id || { echo "the request was refused:" >&2; cat "$work/first.json" >&2; echo >&2; exit 1; }

cat > "$work/post.lua" <<LUA
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
wrk.body = '$body'
done = function(summary, latency, requests)
  io.write(string.format("requests %d, errors %d (status %d), %.0f req/s, p50 %.2f ms, p99 %.2f ms\n",
    summary.requests, summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout,
    summary.errors.status, summary.requests / (summary.duration / 1e6),
    latency:percentile(50) / 1000, latency:percentile(99) / 1000))
end
LUA
wrk -t1 -c"$connections" -d"${duration}s" --latency -s "$work/post.lua" "$url/v1/allocate" | tail -1
# Status codes by route and the decision log's drop counter, from the service's own metrics.
curl -sS "$url/metrics" | grep -E '^dcmrta_(http_requests_total\{route="/v1/allocate"|decision_log_dropped_total)'
kill -TERM "$server"
wait "$server" || true
server=
rows="$(python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('select count(*) from decisions').fetchone()[0])" "$work/load.db")"
echo "decision rows in the database after SIGTERM: $rows (wrk counts completed requests only; the warm-up request and those in flight when wrk stopped are logged too)"
