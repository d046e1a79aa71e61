#!/usr/bin/env bash
# The Python package's CI: on a machine with Rust and Python 3 (3.9 or later), a fresh virtual
# environment, maturin from PyPI, the abi3 wheel built (`maturin build --release`) and installed
# into it, then the pytest suite against the `volslice` binary of the same tree (the CLI-equality
# tests compare with its EXR files). Installs python3-venv with apt where `python3 -m venv` is
# missing (CI runs as root). Exit status: pytest's (5, no test ran, is a failure too).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/.." && pwd)
cd "$here"

# One target folder for the wheel and the command line: the main crate's (its dependencies, built
# by `cargo test --release` before this in .ci/run, are reused where their features agree).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$repo/target}"
python3 -c 'import sys; assert sys.version_info >= (3, 9), sys.version' \
  || { echo "python ci: Python 3.9 or later is needed"; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if ! python3 -m venv "$work/venv" >/dev/null 2>&1; then
  echo "python ci: installing python3-venv"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  # Debian names the package after the minor version on some releases (python3.11-venv).
  ver=$(python3 -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
  apt-get install -y -qq python3-venv >/dev/null 2>&1 || apt-get install -y -qq "python${ver}-venv" >/dev/null
  rm -rf "$work/venv"
  python3 -m venv "$work/venv"
fi
py="$work/venv/bin/python"
"$py" -m pip install -q --upgrade pip
"$py" -m pip install -q maturin
"$py" -m maturin --version

start=$(date +%s)
"$py" -m maturin build --release --out "$work/dist"
end=$(date +%s)
wheel=$(ls "$work"/dist/volslice-*.whl)
echo "python ci: built $(basename "$wheel") in $((end - start)) s"
"$py" -m pip install -q "$wheel"
"$py" -m pip install -q pytest numpy
# The nibabel recipe of the README is tested where nibabel installs (skipped otherwise).
"$py" -m pip install -q nibabel || echo "python ci: nibabel did not install; its test is skipped"

# The command line of the same tree, for the CLI-equality tests (built already by `cargo test
# --release` in .ci/run; a no-op then).
(cd "$repo" && cargo build --release --bin volslice)
export VOLSLICE_CLI="$CARGO_TARGET_DIR/release/volslice"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 700 "$XDG_RUNTIME_DIR"

# From the tests folder: the source package in python/volslice/ must not shadow the installed
# wheel (it has no extension module).
cd "$here/tests"
set +e
"$work/venv/bin/pytest" -q -p no:cacheprovider --durations=5 .
status=$?
set -e
[ "$status" = 5 ] && echo "python ci: pytest ran no test"
exit "$status"
