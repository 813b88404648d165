#!/usr/bin/env bash
# Coverage-guided fuzzing (cargo-fuzz, libFuzzer) of the mesh readers and of the whole curvature
# path, SECONDS each (default 900), growing the corpus in tests/fuzz/corpus/. cargo-fuzz needs
# nightly features; RUSTC_BOOTSTRAP=1 lets the stable toolchain provide them. Crashes land in
# tests/fuzz/artifacts/; minimise one with
#   RUSTC_BOOTSTRAP=1 cargo fuzz tmin --fuzz-dir tests/fuzz TARGET ARTIFACT
# and add it to the corpus, which tests/all/fuzz.rs replays in every CI run.
# Usage: scripts/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-900}
shift || true
TARGETS=${*:-read_mesh curvature}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
export RUSTC_BOOTSTRAP=1
status=0
for t in $TARGETS; do
  mkdir -p "tests/fuzz/corpus/$t"
  # -fork=1 -ignore_crashes=1: keep fuzzing after a crash (each lands in artifacts/).
  cargo fuzz run --fuzz-dir tests/fuzz --sanitizer none "$t" "tests/fuzz/corpus/$t" -- \
    -max_total_time="$SECS" -max_len=65536 -rss_limit_mb=4096 -timeout=30 -print_final_stats=1 \
    -fork=1 -ignore_crashes=1 || status=1
done
if find tests/fuzz/artifacts -type f 2>/dev/null | grep .; then
  echo "fuzz: crashes found (above)"
  status=1
fi
exit $status
