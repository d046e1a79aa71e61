#!/usr/bin/env bash
# Runs the interactive viewer's tests (cargo feature `viewer`): a headless brightness check of
# the quality drop while moving, and the window self-test under Xvfb on Vulkan (lavapipe) and
# GL (llvmpipe). Installs Xvfb and Mesa's Vulkan driver when missing (Debian; needs root).
#
# It builds into its own target dir (target/viewer, or $CARGO_TARGET_DIR): the test runs the
# `volslice` binary, and a build without the feature in the same dir would replace it.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v xvfb-run >/dev/null 2>&1 || ! dpkg -s mesa-vulkan-drivers >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb xauth mesa-vulkan-drivers >/dev/null
    else
        echo "viewer_test.sh: xvfb-run or mesa-vulkan-drivers missing and cannot apt-get install them;" \
             "the window test will be ignored" >&2
    fi
fi

# Mesa's device-select layer complains without it (harmless).
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/viewer}"
exec cargo test --release --features viewer --test viewer -- --nocapture "$@"
