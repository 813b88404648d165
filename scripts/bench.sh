#!/usr/bin/env bash
# Throughput/accuracy benchmark of both integrators (see bench/throughput.rs), of the columns
# kernel alone (bench/columns.rs) and of the occupancy builder (bench/occupancy.rs). Appends a
# dated record with the machine and version to bench/runs/.
# Usage: scripts/bench.sh            (all r/h, all cores)
#        IICURV_BENCH_N=16 IICURV_BENCH_THREADS=1 scripts/bench.sh
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p bench/runs
out="bench/runs/$(date -u +%Y-%m-%d)-throughput.md"
{
  echo "# $(date -u) $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
  echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem/{print $2}') GiB"
  cargo bench --bench ply_read
  cargo bench --bench columns
  cargo bench --bench occupancy
  cargo bench --bench throughput
  cargo bench --bench estimators
  cargo bench --bench curves
} | tee -a "$out"
