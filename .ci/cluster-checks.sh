#!/usr/bin/env bash
# Three replicas sharing one Redis, behind nginx (docker/nginx.conf), all on
# loopback, with the real servers: installs Debian's redis-server and
# nginx-light when they are missing. Then:
#   1. 20 sessions stream a noisy sequence; one replica is killed with
#      SIGKILL mid-stream; every client reconnects through nginx and
#      finishes; the resumed sessions must agree with runs that were never
#      interrupted.
#   2. A smoothed job's worker is killed; the job is taken again and done.
#      An image job queued through nginx gives the joints `track` gives.
#   3. Redis is restarted under load: tracking goes on, /readyz and the
#      metrics say the store is unreachable meanwhile, and afterwards a
#      killed replica's sessions still move.
#   4. A session created on one replica is found through a second and
#      deleted through a third, for good.
#   5. A replica drained with SIGTERM mid-stream hands its sessions over:
#      their clients reconnect at once, and a resumed session tracks as if
#      the replica had never stopped.
# Usage: .ci/cluster-checks.sh target/release/glovetrack
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="$(realpath "$1")"

WORK="$(mktemp -d)"
# shellcheck source=../scripts/cluster.sh
. scripts/cluster.sh
trap 'stop_cluster; rm -rf "$WORK"' EXIT
fail() { echo "FAILED: $1"; exit 1; }
install_servers

start_redis
for n in 1 2 3; do start_replica "$n"; done
start_nginx 3

"$BIN" synth --frames 900 --fps 30 --noise 1.5 --occlusion --drop 0.05 --motion normal \
  --seed 31 -o "$WORK/drill.json"

echo "== 1. a replica killed mid-stream"
"$BIN" loadtest --addr "127.0.0.1:$NGINX_PORT" --sessions 20 --seconds 15 --reconnect 30 \
  --compare --sequence "$WORK/drill.json" --json >"$WORK/kill.json" &
load=$!
sleep 5
kill_busiest_replica
wait $load
python3 - "$WORK/kill.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
print(json.dumps(r, indent=1))
after = r["after_reconnecting"]
assert r["reconnects"] >= 1, "no session was on the killed replica"
assert r["errors"] == 0, r["errors"]
assert r["lost"] <= 2 * r["reconnects"], f"{r['lost']} frames lost in {r['reconnects']} reconnections"
assert r["reconnect_p99_ms"] < 5000, r["reconnect_p99_ms"]
assert after["frames"] > 0
# The failover itself: a resumed session tracks as it would have without it.
assert after["from_same_frames_mm"]["p95"] < 0.5, after
# With the frames skipped while reconnecting: within the tracker's own error.
own, resumed = after["uninterrupted_error_mm"], after["resumed_error_mm"]
assert resumed["p50"] <= 1.2 * own["p50"] + 0.5, (resumed, own)
print(f"reconnections {r['reconnects']}: p50 {r['reconnect_p50_ms']:.0f} ms, p99 {r['reconnect_p99_ms']:.0f} ms; "
      f"frames lost {r['lost']}; error from the truth after the gap p50 {resumed['p50']:.2f} mm "
      f"(uninterrupted {own['p50']:.2f} mm)")
EOF
start_replica "$victim"

echo "== 2. a job's worker killed"
python3 - "$WORK/drill.json" "$WORK/job.json" <<'EOF'
import json, sys
d = json.load(open(sys.argv[1]))
d["frames"] = [{"t": i / 30, "markers": d["frames"][i % len(d["frames"])]["markers"]}
               for i in range(4 * len(d["frames"]))]
json.dump(d, open(sys.argv[2], "w"))
EOF
job=$(curl -sf -XPOST "127.0.0.1:$NGINX_PORT/v1/sequences?smooth=true" \
  -H 'content-type: application/json' --data-binary @"$WORK/job.json" | python3 -c 'import json,sys; print(json.load(sys.stdin)["job"])')
worker=""
for _ in $(seq 100); do
  worker=$(redis-cli -p $REDIS_PORT --raw hget glovetrack:jobs:taken "$job")
  [ -n "$worker" ] && break
  sleep 0.05
done
[ -n "$worker" ] || { echo "no replica took the job"; exit 1; }
kill -9 "${replica_pid[${worker#r}]}"
echo "killed $worker, which ran job $job"
state=""
for _ in $(seq 600); do
  state=$(curl -sf "127.0.0.1:$NGINX_PORT/v1/jobs/$job" | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')
  [ "$state" = done ] || [ "$state" = failed ] && break
  sleep 0.2
done
lines=$(curl -sf "127.0.0.1:$NGINX_PORT/v1/jobs/$job/descriptors" | wc -l)
attempts=$(redis-cli -p $REDIS_PORT --raw hget "glovetrack:job:$job" attempts)
echo "job $state after $attempts runs, $lines descriptors"
[ "$state" = done ] && [ "$lines" = 3600 ] && [ "$attempts" -ge 2 ] || fail "the job did not survive its worker"
start_replica "${worker#r}"

echo "== 2b. an image job through the queue"
"$BIN" synth --frames 12 --seed 32 --images "$WORK/images" -o "$WORK/images/sequence.json"
python3 - "$WORK/images" "$WORK/images.json" <<'EOF'
import base64, json, sys
d = json.load(open(f"{sys.argv[1]}/sequence.json"))
for f in d["frames"]:
    f["image_base64"] = base64.b64encode(open(f"{sys.argv[1]}/{f.pop('image')}", "rb").read()).decode()
json.dump(d, open(sys.argv[2], "w"))
EOF
job=$(curl -sf -XPOST "127.0.0.1:$NGINX_PORT/v1/sequences" \
  -H 'content-type: application/json' --data-binary @"$WORK/images.json" | python3 -c 'import json,sys; print(json.load(sys.stdin)["job"])')
for _ in $(seq 600); do
  state=$(curl -sf "127.0.0.1:$NGINX_PORT/v1/jobs/$job" | python3 -c 'import json,sys; print(json.load(sys.stdin)["state"])')
  [ "$state" = done ] || [ "$state" = failed ] && break
  sleep 0.2
done
curl -sf "127.0.0.1:$NGINX_PORT/v1/jobs/$job/descriptors" >"$WORK/images.jsonl"
"$BIN" track "$WORK/images/sequence.json" >"$WORK/images-track.jsonl"
python3 - "$WORK/images.jsonl" "$WORK/images-track.jsonl" <<'EOF' || fail "the image job differs from track"
import json, sys
job, track = ([json.loads(l)["joints"] for l in open(p)] for p in sys.argv[1:])
print(f"image job done: {len(job)} descriptors, joints as track's: {job == track}")
sys.exit(0 if len(job) == 12 and job == track else 1)
EOF

echo "== 3. Redis restarted under load"
"$BIN" loadtest --addr "127.0.0.1:$NGINX_PORT" --sessions 10 --seconds 14 --reconnect 30 \
  --sequence "$WORK/drill.json" --json >"$WORK/redis.json" &
load=$!
sleep 3
redis-cli -p $REDIS_PORT shutdown nosave >/dev/null 2>&1 || true
sleep 1.5
ready=$(curl -s -m 5 -o /dev/null -w '%{http_code}' "127.0.0.1:$(replica_port 1)/readyz")
reachable=$(curl -s -m 5 "127.0.0.1:$(replica_port 1)/metrics" | awk '/^glovetrack_store_reachable/ {print $2}')
echo "store down: /readyz $ready, glovetrack_store_reachable $reachable"
[ "$ready" = 503 ] && [ "$reachable" = 0 ] || fail "the store's absence went unreported"
start_redis
sleep 2.5
ready=$(curl -s -m 5 -o /dev/null -w '%{http_code}' "127.0.0.1:$(replica_port 1)/readyz")
echo "store back: /readyz $ready"
[ "$ready" = 200 ] || fail "not ready with the store back"
# Sessions wrote their snapshots again: a replica may still die.
kill_busiest_replica
wait $load
python3 - "$WORK/redis.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
print(json.dumps(r))
assert r["errors"] == 0, r
assert r["descriptors"] >= 0.9 * r["sent"], r
assert r["reconnects"] >= 1, "no session was on the killed replica"
EOF
start_replica "$victim"

echo "== 4. a session deleted through another replica"
settings='{"camera": {"fx": 500, "fy": 500, "cx": 320, "cy": 240, "width": 640, "height": 480}}'
id=$(curl -sf -XPOST "127.0.0.1:$(replica_port 1)/v1/sessions" -H 'content-type: application/json' \
  -d "$settings" | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
code() { curl -s -o /dev/null -w '%{http_code}' "$@"; }
held=$(code "127.0.0.1:$(replica_port 2)/v1/sessions/$id")
deleted=$(code -XDELETE "127.0.0.1:$(replica_port 3)/v1/sessions/$id")
after=$(code "127.0.0.1:$(replica_port 1)/v1/sessions/$id")
again=$(code -XDELETE "127.0.0.1:$(replica_port 1)/v1/sessions/$id")
echo "found through another replica $held, deleted through a third $deleted, then $after, deleted again $again"
[ "$held" = 200 ] && [ "$deleted" = 204 ] && [ "$after" = 404 ] && [ "$again" = 404 ] ||
  fail "the session was not deleted everywhere"
echo "== 5. a replica drained with SIGTERM mid-stream"
"$BIN" loadtest --addr "127.0.0.1:$NGINX_PORT" --sessions 20 --seconds 10 --reconnect 30 \
  --compare --sequence "$WORK/drill.json" --json >"$WORK/drain.json" &
load=$!
sleep 4
victim=$(busiest_replica)
kill -TERM "${replica_pid[$victim]}"
echo "SIGTERM to r$victim"
wait $load
python3 - "$WORK/drain.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
same = r["after_reconnecting"]["from_same_frames_mm"]
print(f"reconnections {r['reconnects']}: p50 {r['reconnect_p50_ms']:.0f} ms, p99 {r['reconnect_p99_ms']:.0f} ms; "
      f"frames lost {r['lost']}, not sent while reconnecting {r['skipped']}; from the same frames max {same['max']:.3f} mm")
assert r["reconnects"] >= 1 and r["errors"] == 0, r
# A drained replica hands its sessions over: no lease to wait out, and
# nothing lost but a frame sent while the close was on its way.
assert r["reconnect_p99_ms"] < 500, r
assert r["lost"] <= r["reconnects"], r
assert same["max"] < 0.01, same
EOF
echo "cluster checks passed"
