#!/usr/bin/env sh
# Regenerates docs/RESULTS.md, docs/sweep.csv, docs/sweep-pareto.png and docs/sweep-extra.json
# in one run of `volslice sweep` (release build): the ct phantom 256^3 and the KmeansTest MRI
# head, 512x512 timed frames, errors at 256x256 against the CPU f64 reference at 0.25 voxel,
# sample distances 2, 1, 0.5, 0.25 voxel, all three framebuffer formats, median of 3.
# About 3 minutes on the project's 2-core lavapipe machines when they are idle (plus the build).
#
#   scripts/results.sh                       # the full run
#   scripts/results.sh --quick               # a smoke run (seconds); overwrites docs/ too
#   PEER_CSV=/tmp/volslice-peer/peer.csv scripts/results.sh   # quote scripts/vtk_peer.py's table
#
# Extra arguments go to `volslice sweep` (see `volslice sweep --help`). The hand-written
# interpretation between the markers in docs/RESULTS.md is kept.
set -eu
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin volslice
set -- --out docs --results docs/RESULTS.md "$@"
if [ -n "${PEER_CSV:-}" ]; then
    set -- "$@" --peer-csv "$PEER_CSV"
fi
NODEVICE_SELECT=1 exec ./target/release/volslice sweep "$@"
