#!/usr/bin/env bash
# Whether MeshLab (pymeshlab), ParaView's reader (VTK), trimesh, Open3D and plyfile read iicurv's output as curvature
# (scripts/viewers.py): makes a venv (VENV, default target/viewers-venv), installs them, runs
# `iicurv demo` and `iicurv curvature` on its output (binary PLY, ASCII PLY, CSV) and checks what
# each library sees. Open3D needs libusb-1.0, installed with apt-get when missing. Run by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${VENV:-target/viewers-venv}
if ! ldconfig -p | grep -q libusb-1.0.so.0; then
  if [ "$(id -u)" = 0 ]; then sudo=""; else sudo=sudo; fi
  $sudo apt-get install -y -q libusb-1.0-0 >/dev/null || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q libusb-1.0-0 >/dev/null; }
fi
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check numpy plyfile trimesh open3d pymeshlab vtk
cargo build --release --locked -q
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
bin=target/release/iicurv
"$bin" demo -o "$tmp/demo.ply" >/dev/null
for out in k.ply k-ascii.ply k.csv; do
  extra=()
  [ "$out" = k-ascii.ply ] && extra=(--ascii)
  "$bin" curvature "$tmp/demo.ply" -o "$tmp/$out" --radius 5%,10% --progress none "${extra[@]}" 2>/dev/null
done
"$venv/bin/python" scripts/viewers.py "$tmp/k.ply" "$tmp/k-ascii.ply" "$tmp/k.csv"
