#!/usr/bin/env bash
# Scale benchmark (issue 3, not a test): Loop subdivision of ../shared/meshes/armadillo.ply with
# seeded normal noise (SCALE_NOISE x the mean edge length, default 0.25) to ~1.4M, 5.5M, 22M (and with SCALE_LEVELS=2,3,4,5,
# 88M) triangles; each runs `iicurv curvature --radius 1% --memory 1GiB` at r/h = 16 and the
# table row gives wall time, vertices/s, peak RSS (/usr/bin/time) and peak anonymous memory
# (RssAnon sampled at every tile by iicurv itself), plus the time outside the tile stage.
# Usage: scripts/scale.sh [WORKDIR]   (default /tmp/iicurv-scale; needs ~25 GB for level 5)
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-/tmp/iicurv-scale}
LEVELS=${SCALE_LEVELS:-2,3,4}
NOISE=${SCALE_NOISE:-0.25}
ARM=../shared/meshes/armadillo.ply
[ -f "$ARM" ] || { echo "SKIPPED: $ARM is absent" >&2; exit 0; }
mkdir -p "$W"
cargo build --release --benches --bins >&2
GEN=$(ls -t target/release/deps/subdivide-* | grep -v '\.d$' | head -1)
echo "| triangles | vertices | wall s | tiles s | outside tiles % | vertices/s | peak RSS MiB | peak anon MiB |"
echo "|---|---|---|---|---|---|---|---|"
for L in ${LEVELS//,/ }; do
  M="$W/arm-l$L-n$NOISE.ply"
  [ -f "$M" ] || "$GEN" "$ARM" "$M" "$L" "$NOISE" 7 >&2
  rm -rf "$W/job-l$L"
  /usr/bin/time -f "%e %M" -o "$W/time-l$L" ./target/release/iicurv curvature "$M" -o "$W/out-l$L.ply" \
    --radius 1% --memory 1GiB --job "$W/job-l$L" --progress json 2> "$W/log-l$L"
  read -r WALL RSS_KB < "$W/time-l$L"
  NV=$(grep -o '^iicurv: [0-9]* vertices' "$W/log-l$L" | grep -o '[0-9]*')
  NT=$(grep -a -m1 -o 'element face [0-9]*' "$M" | grep -o '[0-9]*$')
  ANON=$(grep -o '[0-9]* MiB anonymous' "$W/log-l$L" | grep -o '^[0-9]*')
  # Tile stage: from the first to the last "tiles" progress line.
  TILES=$(grep '"stage":"tiles"' "$W/log-l$L" | sed -n '1p;$p' | grep -o '"elapsed_s":[0-9.]*' | cut -d: -f2 | paste -sd' ' | awk '{print $2-$1}')
  awk -v t="$NT" -v v="$NV" -v w="$WALL" -v ts="$TILES" -v r="$RSS_KB" -v a="$ANON" 'BEGIN { printf "| %d | %d | %.1f | %.1f | %.0f%% | %.0f | %.0f | %s |\n", t, v, w, ts, 100*(w-ts)/w, v/w, r/1024, a }'
  rm -rf "$W/job-l$L" "$W/out-l$L.ply"
done
