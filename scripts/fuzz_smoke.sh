#!/usr/bin/env bash
# Fuzz smoke for CI: runs each reader's fuzz target (fuzz/, cargo-fuzz + libFuzzer with
# AddressSanitizer) for a short time, from its seeds, the findings kept in fuzz/regressions and
# the corpus of earlier runs, and fails on a crash, a timeout or an out-of-memory. Without the
# nightly toolchain it says that fuzzing was not run and exits 0.
#
#   scripts/fuzz_smoke.sh                    # every target, 20 s each
#   VOLSLICE_FUZZ_SECS=600 scripts/fuzz_smoke.sh raw nifti   # chosen targets, 10 min each
#
# One job per target and one target at a time (libFuzzer's default): fits a 2-core machine.
# Limits: -rss_limit_mb=2048 (and the same per allocation), -max_len=65536 (a 64 KiB .nii.gz
# inflates to at most ~64 MiB, which a real volume may; a larger input could legitimately ask
# for more than the RSS limit), -timeout=10 s per input (inputs run in milliseconds; the
# largest legitimate ones, 64 MiB of gzip drained past the samples, in about a second under
# ASan). A crash leaves its input in fuzz/artifacts/<target>/ and this script exits 1; the
# fix's regression input goes into fuzz/regressions/<target>/ (replayed by
# tests/files/fuzz_regressions.rs).
set -euo pipefail
cd "$(dirname "$0")/.."

secs="${VOLSLICE_FUZZ_SECS:-20}"
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz_smoke: fuzzing was not run: no nightly toolchain (cargo +nightly); rustup toolchain install nightly enables it"
  exit 0
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  echo "fuzz_smoke: installing cargo-fuzz (about 2 minutes)"
  if ! timeout 600 cargo +nightly install cargo-fuzz --locked --quiet; then
    echo "fuzz_smoke: fuzzing was not run: cargo-fuzz could not be installed"
    exit 0
  fi
fi

targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo +nightly fuzz list)
fi
dict_of() {
  case "$1" in
    nrrd_*) echo fuzz/dicts/nrrd.dict ;;
    nifti*) echo fuzz/dicts/nifti.dict ;;
    raw) echo fuzz/dicts/raw.dict ;;
    transfer_json) echo fuzz/dicts/json.dict ;;
    vti) echo fuzz/dicts/vti.dict ;;
    dicom) echo fuzz/dicts/dicom.dict ;;
  esac
}

echo "fuzz_smoke: building ${#targets[@]} target(s)"
cargo +nightly fuzz build 2>&1 | tail -n 3
mkdir -p fuzz/logs
failed=()
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/artifacts/$t"
  dirs=("fuzz/corpus/$t" "fuzz/seeds/$t")
  [ -d "fuzz/regressions/$t" ] && dirs+=("fuzz/regressions/$t")
  dict=$(dict_of "$t")
  log="fuzz/logs/$t.log"
  echo "fuzz_smoke: $t for ${secs} s (log: $log)"
  set +e
  cargo +nightly fuzz run "$t" "${dirs[@]}" -- \
    -max_total_time="$secs" -rss_limit_mb=2048 -max_len=65536 -timeout=10 \
    -print_final_stats=1 ${dict:+-dict="$dict"} >"$log" 2>&1
  status=$?
  set -e
  grep -E '^#[0-9]+[[:space:]]+DONE' "$log" | tail -n 1 || true
  grep -E '^stat::number_of_executed_units' "$log" || true
  if [ "$status" != 0 ]; then
    echo "fuzz_smoke: $t FAILED (exit $status); the end of its log:"
    tail -n 40 "$log"
    failed+=("$t")
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz_smoke: ${#failed[@]} target(s) failed: ${failed[*]}"
  exit 1
fi
echo "fuzz_smoke: ${#targets[@]} target(s) ran ${secs} s each without a crash, timeout or out-of-memory"
