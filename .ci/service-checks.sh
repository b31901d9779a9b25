#!/usr/bin/env bash
# Service conformance checks, called by .ci/run after the release build:
#
#   .ci/service-checks.sh [BINARY]      (default: target/release/glovetrack,
#                                        else target/debug/glovetrack)
#
# Installs schemathesis, kosoku, requests and websockets from PyPI into a
# virtualenv, starts `BINARY serve` on a free loopback port, then runs
#   1. schemathesis against the served /openapi.json with every check
#      (settings and their reasons: .ci/schemathesis.toml),
#   2. the Autobahn WebSocket cases (kosoku) against the stream route of a
#      fresh session in echo mode (`?echo=true`: the stream's own socket
#      handling, answering each message with itself as Autobahn expects), and
#   3. the Python example examples/python/stream.py, as a user would run it.
# Exits non-zero when any finds a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

binary="${1:-}"
if [ -z "$binary" ]; then
  binary=target/release/glovetrack
  [ -x "$binary" ] || binary=target/debug/glovetrack
fi
[ -x "$binary" ] || { echo "service-checks: no binary at $binary" >&2; exit 2; }

venv="${SERVICE_CHECKS_VENV:-target/service-checks-venv}"
if [ ! -x "$venv/bin/schemathesis" ] || [ ! -x "$venv/bin/kosoku" ] \
    || ! "$venv/bin/python" -c 'import requests, websockets.sync.client' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --upgrade pip
  "$venv/bin/pip" install --quiet schemathesis kosoku==0.1.0 requests 'websockets>=13'
fi
venv="$(realpath "$venv")"

port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')"
base="http://127.0.0.1:$port"
log="$(mktemp)"
# The fuzzer creates thousands of sessions; the session cap itself is tested
# in tests/service.rs, so it is raised here rather than hit.
"$binary" serve --addr "127.0.0.1:$port" --max-sessions 100000 --max-sessions-per-client 100000 \
  --max-jobs-per-client 100000 >"$log" 2>&1 &
server=$!
stop() {
  kill "$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
}
trap stop EXIT

for _ in $(seq 100); do
  if python3 -c "import urllib.request, sys; urllib.request.urlopen(sys.argv[1], timeout=1)" "$base/healthz" 2>/dev/null; then
    break
  fi
  sleep 0.2
done

status=0
echo "== schemathesis ($base/openapi.json, all checks)"
# Run from a scratch directory: schemathesis keeps its example database in the
# working directory.
config="$PWD/.ci/schemathesis.toml"
scratch="$(mktemp -d)"
(cd "$scratch" && "$venv/bin/schemathesis" --config-file "$config" run "$base/openapi.json" --checks all) || status=1

echo "== Autobahn WebSocket cases (kosoku)"
session="$(python3 - "$base" <<'PY'
import json, sys, urllib.request
body = json.dumps({"camera": {"fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}}).encode()
request = urllib.request.Request(sys.argv[1] + "/v1/sessions", data=body, headers={"content-type": "application/json"})
print(json.load(urllib.request.urlopen(request, timeout=5))["id"])
PY
)"
reports="$(mktemp -d)"
# 12.* and 13.* need permessage-deflate, which the service does not offer.
# 9.1.5, 9.1.6, 9.2.5 and 9.2.6 send 8 and 16 MiB messages, above the
# documented 4 MiB stream limit: the service closes those with 1009 by design
# (tests/service.rs checks that).
if ! "$venv/bin/kosoku" "ws://127.0.0.1:$port/v1/sessions/$session/stream?echo=true" \
    -x '12.*' -x '13.*' -x '9.1.5' -x '9.1.6' -x '9.2.5' -x '9.2.6' -p 2 -o "$reports" | tee "$reports/summary.txt"; then
  status=1
fi
if grep -q "cases failed" "$reports/summary.txt"; then
  status=1
fi

echo "== Python example (examples/python/stream.py)"
# 30 demo frames in two layouts; each must come back as a descriptor and the
# hand be found within them.
for layout in native webxr; do
  out="$(mktemp)"
  if "$venv/bin/python" examples/python/stream.py --url "$base" --layout "$layout" --frames 30 >"$out" 2>&1 \
      && [ "$(grep -c '^frame .* wrist ' "$out")" = 30 ] && tail -n 1 "$out" | grep -q ' tracking '; then
    echo "stream.py --layout $layout: 30 descriptors, $(grep -c ' tracking ' "$out") tracking"
  else
    echo "service-checks: stream.py --layout $layout failed:" >&2
    cat "$out" >&2
    status=1
  fi
done
# With a token file: the example's --token opens the session and its stream;
# without it the service refuses (401) and the example says so.
token="example-$(python3 -c 'import secrets; print(secrets.token_hex(16))')"
tokens="$(mktemp)"
echo "$token" >"$tokens"
guarded_port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1]); s.close()')"
guarded_log="$(mktemp)"
"$binary" serve --addr "127.0.0.1:$guarded_port" --token-file "$tokens" >"$guarded_log" 2>&1 &
guarded=$!
trap 'stop; kill "$guarded" 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  python3 -c "import urllib.request, sys; urllib.request.urlopen(sys.argv[1], timeout=1)" "http://127.0.0.1:$guarded_port/healthz" 2>/dev/null && break
  sleep 0.2
done
out="$(mktemp)"
if "$venv/bin/python" examples/python/stream.py --url "http://127.0.0.1:$guarded_port" --token "$token" --frames 30 >"$out" 2>&1 \
    && [ "$(grep -c '^frame .* wrist ' "$out")" = 30 ]; then
  echo "stream.py --token: 30 descriptors"
else
  echo "service-checks: stream.py --token failed:" >&2
  cat "$out" >&2
  status=1
fi
if "$venv/bin/python" examples/python/stream.py --url "http://127.0.0.1:$guarded_port" --frames 3 >"$out" 2>&1 \
    || ! grep -q '401' "$out"; then
  echo "service-checks: stream.py without the token should fail with 401:" >&2
  cat "$out" >&2
  status=1
else
  echo "stream.py without the token: $(tail -n 1 "$out")"
fi
kill "$guarded" 2>/dev/null || true
wait "$guarded" 2>/dev/null || true
cat "$guarded_log" >>"$log"

if grep -qi "panicked" "$log"; then
  echo "service-checks: the server panicked:" >&2
  grep -i -A3 "panicked" "$log" >&2
  status=1
fi
exit "$status"
