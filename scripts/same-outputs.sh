#!/usr/bin/env bash
# Whether two iicurv binaries give the same outputs on every mesh of a directory (default
# ../shared/meshes), and whether NEW's outputs depend on the tiling (tiles of 192 and 24
# columns): per mesh, the number of CSV lines that differ. Exits non-zero if any differ.
# Usage: scripts/same-outputs.sh OLD_BIN NEW_BIN [MESH_DIR] (RADII="1%,3%" and ESTIMATORS=ball
# by default)
set -euo pipefail
old=$1 new=$2 dir=${3:-../shared/meshes}
radii=${RADII:-1%,3%}
estimators=${ESTIMATORS:-ball}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
differ() { paste -d'\n' "$1" "$2" | awk 'NR % 2 == 1 { a = $0 } NR % 2 == 0 && a != $0 { n++ } END { print n + 0 }'; }
bad=0
echo "| mesh | lines differing OLD vs NEW | NEW, tiles 192 vs 24 |"
echo "|---|---|---|"
for f in "$dir"/*.ply; do
  m=$(basename "$f" .ply)
  # A failed run leaves its exit status as the output, so that two failures compare equal.
  run() { "$1" curvature "$f" -o "$tmp/$2.csv" --format csv --radius "$radii" --estimator "$estimators" --progress none "${@:3}" 2>/dev/null || echo "exit $?" >"$tmp/$2.csv"; }
  run "$old" old
  run "$new" new
  run "$new" new24 --tile-columns 24
  d=$(differ "$tmp/old.csv" "$tmp/new.csv")
  t=$(differ "$tmp/new24.csv" "$tmp/new.csv")
  echo "| $m | $d | $t |"
  [ "$d" = 0 ] && [ "$t" = 0 ] || bad=1
done
exit $bad
