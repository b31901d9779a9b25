# Shell functions that run glovetrack replicas sharing one Redis behind
# nginx (docker/nginx.conf) on loopback, with the real servers. Sourced by
# .ci/cluster-checks.sh and scripts/cluster-scale.sh after they set BIN (the
# glovetrack binary) and WORK (a scratch folder), from the repository root.

REDIS_PORT=${REDIS_PORT:-16390}
NGINX_PORT=${NGINX_PORT:-18100}
replica_port() { echo $((NGINX_PORT + $1)); }

# Installs Debian's redis-server and nginx-light when they are missing.
install_servers() {
  if ! command -v redis-server >/dev/null || ! command -v nginx >/dev/null; then
    local sudo=""
    if [ "$(id -u)" != 0 ]; then sudo="sudo"; fi
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends redis-server nginx-light >/dev/null
  fi
  export PATH="$PATH:/usr/sbin"
}

cluster_pids=()
declare -A replica_pid

stop_cluster() {
  for p in "${cluster_pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  cluster_pids=()
  if [ -f "$WORK/nginx.pid" ]; then kill "$(cat "$WORK/nginx.pid")" 2>/dev/null || true; fi
  rm -f "$WORK/nginx.pid"
  redis-cli -p "$REDIS_PORT" shutdown nosave >/dev/null 2>&1 || true
}

start_redis() {
  redis-server --port "$REDIS_PORT" --bind 127.0.0.1 --save '' --appendonly no \
    --daemonize yes --logfile "$WORK/redis.log" --dir "$WORK"
  for _ in $(seq 50); do redis-cli -p "$REDIS_PORT" ping >/dev/null 2>&1 && return; sleep 0.1; done
  echo "redis did not start"; exit 1
}

# start_replica N [FLAGS...]: replica rN on its port, in the store.
start_replica() {
  local n=$1
  shift
  GLOVETRACK_LOG_JSON=true "$BIN" serve --addr "127.0.0.1:$(replica_port "$n")" \
    --store "redis://127.0.0.1:$REDIS_PORT/" --replica "r$n" --trusted-proxies 127.0.0.1 \
    --job-dir "$WORK" "$@" >"$WORK/r$n.log" 2>&1 &
  replica_pid[$n]=$!
  cluster_pids+=($!)
  for _ in $(seq 100); do
    curl -sf "127.0.0.1:$(replica_port "$n")/readyz" >/dev/null && return
    sleep 0.1
  done
  echo "replica r$n did not start"; cat "$WORK/r$n.log"; exit 1
}

# start_nginx N: nginx on NGINX_PORT in front of replicas 1..N.
start_nginx() {
  local n=$1
  local servers=""
  for i in $(seq "$n"); do
    servers+="        server 127.0.0.1:$(replica_port "$i") max_fails=1 fail_timeout=2s;\n"
  done
  # The upstream block's servers are replaced by the running replicas.
  awk -v servers="$servers" '
    /^ *server glovetrack-1:8080/ { printf "%s", servers; next }
    /^ *server glovetrack-[0-9]+:8080/ { next }
    { print }' docker/nginx.conf |
    sed -e "s/listen 8080;/listen 127.0.0.1:$NGINX_PORT;/" \
        -e "s#^pid .*#pid $WORK/nginx.pid;#" \
        -e "s#/tmp/glovetrack-nginx#$WORK/nginx#" >"$WORK/nginx.conf"
  nginx -c "$WORK/nginx.conf" -e stderr
  for _ in $(seq 50); do curl -sf "127.0.0.1:$NGINX_PORT/readyz" >/dev/null && return; sleep 0.1; done
  echo "nginx did not start"; exit 1
}

# The live replica with the most streams open.
busiest_replica() {
  for n in "${!replica_pid[@]}"; do
    streams=$(curl -sf -m 5 "127.0.0.1:$(replica_port "$n")/metrics" |
      awk '/^glovetrack_stream_connections/ {print $2}') || continue
    echo "${streams:-0} $n"
  done | sort -rn | awk 'NR == 1 {print $2}'
}

# SIGKILL to the busiest replica; its number is left in `victim`.
kill_busiest_replica() {
  victim=$(busiest_replica)
  kill -9 "${replica_pid[$victim]}"
  echo "killed r$victim"
}
