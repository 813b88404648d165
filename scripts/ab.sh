#!/usr/bin/env bash
# A/B of two iicurv binaries in one sitting: each input at each radius, the two binaries
# alternating, best of N wall-clock times (whole process), and the ratio new/old.
# Usage: scripts/ab.sh OLD_BIN NEW_BIN "RADII" MESH... (N=3 by default: N=5 scripts/ab.sh ...)
set -euo pipefail
old=$1 new=$2 radii=$3
shift 3
n=${N:-3}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
best() {
  local bin=$1 mesh=$2 b=999999
  for _ in $(seq "$n"); do
    local t0 t1
    t0=$(date +%s.%N)
    "$bin" curvature "$mesh" -o "$tmp/o.ply" --radius "$radii" --progress none 2>/dev/null
    t1=$(date +%s.%N)
    b=$(awk -v a="$t0" -v c="$t1" -v b="$b" 'BEGIN { d = c - a; print (d < b) ? d : b }')
  done
  echo "$b"
}
echo "| mesh | radii | old s | new s | new/old |"
echo "|---|---|---|---|---|"
for m in "$@"; do
  a=$(best "$old" "$m")
  b=$(best "$new" "$m")
  printf '| %s | %s | %.3f | %.3f | %.2f |\n' "$(basename "$m")" "$radii" "$a" "$b" "$(awk -v a="$a" -v b="$b" 'BEGIN { print b / a }')"
done
