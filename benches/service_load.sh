#!/usr/bin/env bash
# Load check of `POST /v1/allocate` over loopback keep-alive: starts the release service on a
# free port with a fresh SQLite file, drives it with wrk (Debian package `wrk`) for DURATION
# seconds, stops it with SIGTERM and checks that every answered decision is in the database.
#
#   benches/service_load.sh [DURATION_SECONDS] [CONNECTIONS] [POLICY] [ROBOTS]
#
# The body is one decision on layout A with a 10-task queue; by default MPDM and 100 robots
# (N = 10, M = 100).
#
# Environment:
#   DCMRTA_LOG_MODE=async|sync   the decision log's mode (default async)
#   DCMRTA_PRESEED_ROWS=N        rows written into the decision table before the run, so the
#                                run measures a large table (e.g. 1000000)
#   DCMRTA_NO_BUILD=1            use target/release/dcmrta as it is
#   DCMRTA_PG_URL=postgres://...  run against a fresh database created on this PostgreSQL
#                                server (and dropped afterwards) instead of a SQLite file; psql
#                                must reach it
#   DCMRTA_BIN=PATH              run this binary instead (e.g. another commit's build, to
#                                compare; with DCMRTA_LOG_MODE= empty no --log-mode is passed)
#   DCMRTA_CEILING=ROUNDS        also start the ceiling (benches/ceiling.rs: minimal axum +
#                                serde_json, the same typed body, a straight-line argmin) and
#                                run wrk against it and the service alternately, ROUNDS times
#                                each, DURATION seconds per run; prints every run, the medians
#                                and the ratio service / ceiling
#
# Answered decisions are the service's own count of 200 answers on /v1/allocate (the warm-up
# request included); logged ones are the table's rows less the preseeded ones. The script fails
# if any answered decision is missing.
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

db_url="sqlite://$work/load.db?mode=rwc"
pg_base="${DCMRTA_PG_URL:-}"
if [ -n "$pg_base" ]; then
  pg_db="dcmrta_load_$$"
  psql -q "$pg_base" -c "CREATE DATABASE $pg_db"
  db_url="${pg_base%/*}/$pg_db"
  trap 'kill "$server" 2> /dev/null || true; psql -q "$pg_base" -c "DROP DATABASE IF EXISTS $pg_db WITH (FORCE)" || true; rm -rf "$work"' EXIT
fi
count_rows() {
  if [ -n "$pg_base" ]; then
    psql -tA "$db_url" -c 'SELECT count(*) FROM decisions'
  else
    python3 -c "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute('select count(*) from decisions').fetchone()[0])" "$work/load.db"
  fi
}
mode="${DCMRTA_LOG_MODE-async}"
bin="${DCMRTA_BIN:-target/release/dcmrta}"
mode_args=()
[ -z "$mode" ] || mode_args=(--log-mode "$mode")
preseed="${DCMRTA_PRESEED_ROWS:-0}"
if [ "$preseed" -gt 0 ]; then
  # The schema comes from the service's own migrations: start it once, then fill the table
  # with time-ordered ids (as the service writes them) older than the run.
  "$bin" serve --listen 127.0.0.1:0 --database-url "$db_url" \
    > "$work/seed.out" 2> "$work/seed.err" &
  seeder=$!
  for _ in $(seq 100); do grep -q "listening on" "$work/seed.out" 2> /dev/null && break; sleep 0.1; done
  kill -TERM "$seeder"; wait "$seeder" || true
  if [ -n "$pg_base" ]; then
    psql -q "$db_url" -c "INSERT INTO decisions (id, decided_at_ms, layout, policy, version, \
      free_robot, task_id, candidates, latency_us) SELECT lpad(to_hex(g), 12, '0') || \
      '-0000-7000-8000-' || lpad(to_hex(g), 12, '0'), g, 'A', 'mpdm', '0', 1, 1, 10, 5 \
      FROM generate_series(1, $preseed) AS g"
    echo "preseeded $preseed decision rows"
  else
    python3 - "$work/load.db" "$preseed" <<'PY'
import sqlite3, sys, time
db, n = sys.argv[1], int(sys.argv[2])
con = sqlite3.connect(db)
t0 = int(time.time() * 1000) - n
rows = ((f"{t0 + i:012x}-0000-7000-8000-{i:012x}", t0 + i, "A", "mpdm", "0", 1, 1, 10, 5)
        for i in range(n))
con.executemany("INSERT INTO decisions (id, decided_at_ms, layout, policy, version, free_robot, "
                "task_id, candidates, latency_us) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
con.commit()
print(f"preseeded {n} decision rows")
PY
  fi
fi
"$bin" serve --listen 127.0.0.1:0 --database-url "$db_url" \
  "${mode_args[@]}" > "$work/serve.out" 2> "$work/serve.err" &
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
echo "$bin, log mode ${mode:-default}, $connections connections, ${duration} s, policy $policy, $fleet robots"
rounds="${DCMRTA_CEILING:-0}"
if [ "$rounds" -gt 0 ]; then
  ceiling_bin="$(cargo build --release --quiet -p dcmrta --bench ceiling --message-format=json 2> /dev/null \
    | python3 -c 'import json,sys; print(*[m["executable"] for m in map(json.loads, sys.stdin) if m.get("executable") and m["target"]["name"] == "ceiling"])')"
  # By name: the package's `dcmrta` binary is built for the bench too, in no fixed order.
  [ -x "$ceiling_bin" ] || { echo "the ceiling bench did not build" >&2; exit 1; }
  "$ceiling_bin" 127.0.0.1:0 > "$work/ceiling.out" 2> "$work/ceiling.err" &
  ceiling=$!
  trap 'kill "$server" "$ceiling" 2> /dev/null || true; rm -rf "$work"' EXIT
  for _ in $(seq 100); do grep -q "listening on" "$work/ceiling.out" 2> /dev/null && break; sleep 0.1; done
  ceiling_url="$(sed -n 's/.*listening on \(http:\/\/[^ ]*\).*/\1/p' "$work/ceiling.out" | head -1)"
  curl -sS "$ceiling_url/v1/allocate" -H 'content-type: application/json' -d "$body" | grep -q task_id \
    || { echo "the ceiling did not answer; its stderr:" >&2; cat "$work/ceiling.err" >&2; exit 1; }
  : > "$work/runs.txt"
  for round in $(seq "$rounds"); do
    for who in ceiling service; do
      target="$url"; [ "$who" = service ] || target="$ceiling_url"
      line="$(wrk -t1 -c"$connections" -d"${duration}s" --latency -s "$work/post.lua" "$target/v1/allocate" | tail -1)"
      echo "round $round $who: $line"
      echo "$who $line" >> "$work/runs.txt"
    done
  done
  python3 - "$work/runs.txt" <<'PY'
import re, statistics, sys
runs = {"ceiling": [], "service": []}
for line in open(sys.argv[1]):
    who = line.split()[0]
    m = re.search(r"([\d.]+) req/s, p50 ([\d.]+) ms, p99 ([\d.]+) ms", line)
    runs[who].append(tuple(float(x) for x in m.groups()))
med = {w: [statistics.median(r[i] for r in v) for i in range(3)] for w, v in runs.items()}
for w in ("ceiling", "service"):
    print(f"median {w}: {med[w][0]:.0f} req/s, p50 {med[w][1]:.2f} ms, p99 {med[w][2]:.2f} ms")
print(f"service / ceiling: {med['service'][0] / med['ceiling'][0]:.2f} of the req/s")
PY
  kill "$ceiling" 2> /dev/null || true
else
  wrk -t1 -c"$connections" -d"${duration}s" --latency -s "$work/post.lua" "$url/v1/allocate" | tail -1
fi
# Answers by status and the decision log's counters, from the service's own metrics.
curl -sS "$url/metrics" > "$work/metrics.txt"
grep -E '^dcmrta_(http_requests_total\{route="/v1/allocate"|decision_log_(refused|dropped|lost)_total)' "$work/metrics.txt"
answered="$(sed -n 's/^dcmrta_http_requests_total{route="\/v1\/allocate",status="200"} //p' "$work/metrics.txt")"
kill -TERM "$server"
wait "$server" || true
server=
rows="$(count_rows)"
logged=$((rows - preseed))
echo "answered decisions: ${answered:-0}; logged after SIGTERM: $logged; table rows: $rows"
if [ "$logged" -lt "${answered:-0}" ]; then
  echo "FAIL: $((answered - logged)) answered decisions are not in the database" >&2
  exit 1
fi
echo "every answered decision is in the database"
