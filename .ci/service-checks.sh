#!/usr/bin/env bash
# Service conformance checks, called by .ci/run after the release build:
#
#   .ci/service-checks.sh [BINARY]      (default: target/release/glovetrack,
#                                        else target/debug/glovetrack)
#
# Installs schemathesis and kosoku from PyPI into a virtualenv, starts
# `BINARY serve` on a free loopback port, then runs
#   1. schemathesis against the served /openapi.json with every check
#      (settings and their reasons: .ci/schemathesis.toml), and
#   2. the Autobahn WebSocket cases (kosoku) against the stream route of a
#      fresh session in echo mode (`?echo=true`: the stream's own socket
#      handling, answering each message with itself as Autobahn expects).
# Exits non-zero when either finds a failure.
set -euo pipefail
cd "$(dirname "$0")/.."

binary="${1:-}"
if [ -z "$binary" ]; then
  binary=target/release/glovetrack
  [ -x "$binary" ] || binary=target/debug/glovetrack
fi
[ -x "$binary" ] || { echo "service-checks: no binary at $binary" >&2; exit 2; }

venv="${SERVICE_CHECKS_VENV:-target/service-checks-venv}"
if [ ! -x "$venv/bin/schemathesis" ] || [ ! -x "$venv/bin/kosoku" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --upgrade pip
  "$venv/bin/pip" install --quiet schemathesis kosoku==0.1.0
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

if grep -qi "panicked" "$log"; then
  echo "service-checks: the server panicked:" >&2
  grep -i -A3 "panicked" "$log" >&2
  status=1
fi
exit "$status"
