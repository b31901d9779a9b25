#!/usr/bin/env bash
# The web page in a real headless browser, called by .ci/run after the
# release build:
#
#   .ci/browser-checks.sh [BINARY]      (default: target/release/glovetrack,
#                                        else target/debug/glovetrack)
#
# Installs Debian's chromium when it is missing (apt-get; root or sudo), then
# the locked playwright-core (npm ci in web/tests; it downloads no browser),
# and runs web/tests/page.test.mjs: the demo, dropped uploads (markers and
# images) and the webcam (Chromium's synthetic camera) against `BINARY serve`;
# and web/tests/client.test.mjs: the client module imported by pages of other
# origins (tokens, origins, a stream that reconnects over a failing network),
# the webxr layout joint by joint, and a job's BVH read by three.js's loader;
# and web/tests/typings.test.mjs: the module's typings against TypeScript.
# Screenshots land in $SCREENSHOT_DIR (default target/browser-screenshots).
set -euo pipefail
cd "$(dirname "$0")/.."

binary="${1:-}"
if [ -z "$binary" ]; then
  binary=target/release/glovetrack
  [ -x "$binary" ] || binary=target/debug/glovetrack
fi
[ -x "$binary" ] || { echo "browser-checks: no binary at $binary" >&2; exit 2; }
binary="$(realpath "$binary")"

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi
}
missing=()
[ -x "${CHROMIUM:-/usr/bin/chromium}" ] || missing+=(chromium)
command -v npm >/dev/null || missing+=(nodejs npm)
if [ "${#missing[@]}" -gt 0 ]; then
  echo "== apt-get install ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

export SCREENSHOT_DIR="${SCREENSHOT_DIR:-$PWD/target/browser-screenshots}"
cd web/tests
npm ci --no-audit --no-fund --loglevel=error
GLOVETRACK_BINARY="$binary" node --test
