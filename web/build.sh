#!/usr/bin/env bash
# Builds the page's wasm module into web/pkg, installing what that needs: the
# wasm32-unknown-unknown target and the wasm-bindgen-cli whose version equals the
# wasm-bindgen crate's (pinned in web/Cargo.toml). Exits 3 when those cannot be installed.
set -euo pipefail
cd "$(dirname "$0")"
version=$(sed -nE 's/^wasm-bindgen = "=([^"]+)".*/\1/p' Cargo.toml)
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  rustup target add wasm32-unknown-unknown || { echo "build.sh: cannot install the wasm32 target" >&2; exit 3; }
fi
if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$version" ]; then
  # Not --locked: the CLI's own lock file pins crates some registry mirrors lack.
  cargo install wasm-bindgen-cli --version "$version" \
    || { echo "build.sh: cannot install wasm-bindgen-cli $version" >&2; exit 3; }
fi
cargo build --release --target wasm32-unknown-unknown
target_dir=${CARGO_TARGET_DIR:-target}
wasm-bindgen --target web --no-typescript --out-dir pkg \
  "$target_dir/wasm32-unknown-unknown/release/volslice_web.wasm"
echo "web/pkg: $(du -k pkg/volslice_web_bg.wasm | cut -f1) KiB of wasm"
