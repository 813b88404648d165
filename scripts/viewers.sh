#!/usr/bin/env bash
# Whether MeshLab (pymeshlab), ParaView's reader (VTK), trimesh, Open3D, plyfile, CloudCompare and
# Blender read iicurv's output as curvature (scripts/viewers.py, scripts/viewers_blender.py):
# makes two venvs (VENV, default target/viewers-venv, and VENV-blender for Blender's bpy module,
# which pins numpy below 2), installs them and CloudCompare (apt-get, with libusb-1.0 for Open3D,
# when missing), runs `iicurv demo` and `iicurv curvature` on its output (binary PLY, ASCII PLY,
# CSV, input colours kept, CloudCompare's field names) and checks what each one sees. Run by
# .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${VENV:-target/viewers-venv}
if [ "$(id -u)" = 0 ]; then sudo=""; else sudo=sudo; fi
need=()
ldconfig -p | grep -q libusb-1.0.so.0 || need+=(libusb-1.0-0)
command -v CloudCompare >/dev/null || need+=(cloudcompare)
if [ ${#need[@]} -gt 0 ]; then
  $sudo apt-get install -y -q "${need[@]}" >/dev/null || { $sudo apt-get update -q >/dev/null && $sudo apt-get install -y -q "${need[@]}" >/dev/null; }
fi
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install -q --no-cache-dir --disable-pip-version-check numpy plyfile trimesh open3d pymeshlab vtk
[ -x "$venv-blender/bin/python" ] || python3 -m venv "$venv-blender"
"$venv-blender/bin/pip" install -q --no-cache-dir --disable-pip-version-check bpy "numpy<2"
cargo build --release --locked -q
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
bin=target/release/iicurv
"$bin" demo -o "$tmp/demo.ply" >/dev/null
for out in k.ply k-ascii.ply k.csv k-cc.ply; do
  extra=()
  [ "$out" = k-ascii.ply ] && extra=(--ascii)
  [ "$out" = k-cc.ply ] && extra=(--scalar-prefix)
  "$bin" curvature "$tmp/demo.ply" -o "$tmp/$out" --radius 5%,10% --progress none "${extra[@]}" 2>/dev/null
done
"$bin" curvature "$tmp/k.ply" -o "$tmp/kept.ply" --radius 5% --keep color --progress none 2>/dev/null
QT_QPA_PLATFORM=offscreen CloudCompare -SILENT -AUTO_SAVE OFF -O "$tmp/k-cc.ply" -EXTRACT_VERTICES \
  -C_EXPORT_FMT ASC -PREC 8 -SEP SPACE -ADD_HEADER -SAVE_CLOUDS FILE "$tmp/cc.asc" >"$tmp/cc.log" 2>&1 ||
  { cat "$tmp/cc.log"; exit 1; }
"$venv/bin/python" scripts/viewers.py "$tmp/k.ply" "$tmp/k-ascii.ply" "$tmp/k.csv" "$tmp/kept.ply" "$tmp/cc.asc" "$tmp/rgb.npy"
"$venv-blender/bin/python" scripts/viewers_blender.py "$tmp/k.ply" "$tmp/k.csv" "$tmp/rgb.npy"
