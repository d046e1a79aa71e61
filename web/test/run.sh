#!/usr/bin/env bash
# The browser test (web/test/browser_test.mjs), with everything it needs: the command line and
# image_diff (native frames to compare with), the page's wasm (web/build.sh: the wasm32 target
# and wasm-bindgen-cli), Debian's chromium and playwright-core (npm). Exits 0 when every check
# passes, 1 when one fails, 2 (after saying so) when the browser, node or the wasm toolchain
# cannot be installed on this machine, so that the caller can say the test did not run.
set -euo pipefail
cd "$(dirname "$0")/../.."

not_run() {
  echo "browser test: NOT RUN: $*" >&2
  exit 2
}

if ! command -v chromium >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "browser test: installing chromium"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } \
      || not_run "chromium could not be installed (apt-get install chromium failed)"
  else
    not_run "no chromium, and installing it needs root and apt-get"
  fi
fi
command -v node >/dev/null && command -v npm >/dev/null || not_run "node and npm are missing"
rustup target list --installed | grep -qx wasm32-unknown-unknown \
  || rustup target add wasm32-unknown-unknown \
  || not_run "the wasm32-unknown-unknown target could not be installed"

cargo build --release --bin volslice --example image_diff
status=0
bash web/build.sh || status=$?
[ "$status" = 3 ] && not_run "the wasm toolchain could not be installed (web/build.sh)"
[ "$status" = 0 ] || exit 1
(cd web/test && npm ci --no-audit --no-fund --loglevel=error) \
  || not_run "npm could not install playwright-core"
node web/test/browser_test.mjs
