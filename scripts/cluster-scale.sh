#!/usr/bin/env bash
# How many sessions at 30 Hz 1, 2 and 3 replicas hold through nginx, and
# what the snapshots cost next to the fits. First, as the baseline, one
# service without a store and without nginx; then for each replica count
# and each session count: `glovetrack loadtest` through nginx, then the
# replicas' metrics (mean fit, snapshot encode and write times, bytes a
# snapshot). Prints one JSON line per run (replicas 0: the baseline).
# Usage: scripts/cluster-scale.sh target/release/glovetrack [SESSIONS...]
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="$(realpath "$1")"
shift
counts=("${@:-20 40 60}")
WORK="$(mktemp -d)"
# shellcheck source=cluster.sh
. scripts/cluster.sh
trap 'stop_cluster; rm -rf "$WORK"' EXIT
install_servers

"$BIN" synth --frames 900 --fps 30 --noise 1 --occlusion --motion normal --seed 41 \
  -o "$WORK/scale.json"

# Sum and count of a metric over the replicas 1..N.
metric_sum() {
  local name=$1 n=$2
  for i in $(seq "$n"); do
    curl -sf "127.0.0.1:$(replica_port "$i")/metrics" | awk -v m="$name" '$1 == m {print $2}'
  done | awk '{s += $1} END {print s + 0}'
}

for sessions in ${counts[*]}; do
  "$BIN" serve --addr "127.0.0.1:$(replica_port 0)" >"$WORK/alone.log" 2>&1 &
  alone=$!
  for _ in $(seq 100); do curl -sf "127.0.0.1:$(replica_port 0)/readyz" >/dev/null && break; sleep 0.1; done
  summary=$("$BIN" loadtest --addr "127.0.0.1:$(replica_port 0)" --sessions "$sessions" \
    --seconds 10 --sequence "$WORK/scale.json" --json)
  kill "$alone"
  wait "$alone" || true
  python3 -c 'import json, sys; r = json.loads(sys.argv[1]); print(json.dumps({"replicas": 0,
    "sessions": r["sessions"], "p50_ms": round(r["p50_ms"], 2), "p99_ms": round(r["p99_ms"], 2),
    "dropped": r["dropped"], "fps": round(r["fps"], 1)}))' "$summary"
done

for replicas in 1 2 3; do
  for sessions in ${counts[*]}; do
    start_redis
    for i in $(seq "$replicas"); do start_replica "$i"; done
    start_nginx "$replicas"
    summary=$("$BIN" loadtest --addr "127.0.0.1:$NGINX_PORT" --sessions "$sessions" \
      --seconds 10 --sequence "$WORK/scale.json" --json)
    fit_sum=$(metric_sum glovetrack_fit_seconds_sum "$replicas")
    fit_count=$(metric_sum glovetrack_fit_seconds_count "$replicas")
    encode_sum=$(metric_sum glovetrack_snapshot_encode_seconds_sum "$replicas")
    encode_count=$(metric_sum glovetrack_snapshot_encode_seconds_count "$replicas")
    write_sum=$(metric_sum glovetrack_snapshot_write_seconds_sum "$replicas")
    write_count=$(metric_sum glovetrack_snapshot_write_seconds_count "$replicas")
    bytes=$(metric_sum glovetrack_snapshot_bytes_total "$replicas")
    python3 - "$summary" "$replicas" "$fit_sum" "$fit_count" "$encode_sum" "$encode_count" \
      "$write_sum" "$write_count" "$bytes" <<'PY'
import json, sys
r = json.loads(sys.argv[1])
fit_s, fit_n, enc_s, enc_n, wr_s, wr_n, b = map(float, sys.argv[3:])
per = lambda s, n: s / n * 1e6 if n else float("nan")
print(json.dumps({
    "replicas": int(sys.argv[2]), "sessions": r["sessions"], "p50_ms": round(r["p50_ms"], 2),
    "p99_ms": round(r["p99_ms"], 2), "dropped": r["dropped"], "fps": round(r["fps"], 1),
    "fit_us": round(per(fit_s, fit_n), 1), "snapshot_encode_us": round(per(enc_s, enc_n), 1),
    "snapshot_write_us": round(per(wr_s, wr_n), 1),
    "snapshot_bytes": round(b / wr_n) if wr_n else None,
}))
PY
    stop_cluster
  done
done
