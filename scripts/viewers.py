"""Whether MeshLab (pymeshlab), ParaView's reader (VTK's vtkPLYReader), trimesh, Open3D, plyfile
and CloudCompare read iicurv's PLY output as curvature: each must see the standard properties
(normals, quality, colours) with the values of the fields they come from, and, where it reads
custom properties, every named field with the values of the CSV output of the same job; and
whether input colours kept with `--keep color` reach each of them.

Usage: viewers.py RESULT.ply RESULT-ascii.ply RESULT.csv KEPT.ply CLOUDCOMPARE.asc RGB.npy
KEPT.ply is a job on RESULT.ply with `--keep color`; CLOUDCOMPARE.asc is CloudCompare's ASCII
export of a job written with `--scalar-prefix`; the colours found are saved to RGB.npy for the
Blender check (viewers_blender.py).
"""
import sys

import numpy as np

ply_bin, ply_ascii, csv_path, kept_path, cc_path, rgb_out = sys.argv[1:7]
failures = []


def check(what, ok, detail=""):
    print(f"{'ok  ' if ok else 'FAIL'} {what}{': ' + detail if detail and not ok else ''}")
    if not ok:
        failures.append(what)


def same(a, b, tol=0.0):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return False
    nan = np.isnan(a) | np.isnan(b)
    return bool(np.all(np.isnan(a) == np.isnan(b)) and np.all(np.abs(a[~nan] - b[~nan]) <= tol))


csv = np.genfromtxt(csv_path, delimiter=",", names=True, dtype=np.float64)
names = [n for n in csv.dtype.names if n not in ("vertex", "x", "y", "z")]
xyz = np.stack([csv["x"], csv["y"], csv["z"]], axis=1)
normal = np.stack([csv["ball_nx_r0"], csv["ball_ny_r0"], csv["ball_nz_r0"]], axis=1)
normal[~np.all(np.isfinite(normal), axis=1)] = 0.0
# The CSV prints f32 values exactly (shortest round trip), so the comparisons are exact.
f32 = lambda a: np.asarray(a, dtype=np.float32)

import plyfile

STOPS = np.array([[59, 76, 192], [141, 176, 254], [221, 221, 221], [244, 154, 123], [180, 4, 38]], dtype=np.float64)
rgbs = []
for path in (ply_bin, ply_ascii):
    ply = plyfile.PlyData.read(path)
    v = ply["vertex"].data
    tag = f"plyfile {path.rsplit('/', 1)[-1]}"
    check(f"{tag}: every named field", all(same(f32(v[n]), f32(csv[n])) for n in names), str([n for n in names if not same(f32(v[n]), f32(csv[n]))]))
    check(f"{tag}: nx ny nz = ball_n*_r0", same(np.stack([v["nx"], v["ny"], v["nz"]], 1), f32(normal)))
    check(f"{tag}: quality = ball_H_r0", same(f32(v["quality"]), f32(csv["ball_H_r0"])))
    rgbs.append(np.stack([v["red"], v["green"], v["blue"]], axis=1).astype(np.int64))
    # The colours are the documented map of H over the range the header states.
    line = next(c for c in ply.comments if c.startswith("red green blue: ball_H_r0 from -"))
    rng = float(line.split(" from -")[1].split(" ")[0])
    u = (np.clip(f32(csv["ball_H_r0"]) / np.float32(rng), -1, 1) + 1) * 2
    i = np.minimum(np.floor(u).astype(int), 3)
    want = STOPS[i] + (u - i)[:, None] * (STOPS[i + 1] - STOPS[i])
    flagged = f32(csv["ball_cover_r0"]) < 0.999
    want[flagged | np.isnan(u)] = 128
    check(f"{tag}: colours are the cool-warm map of H over +-{rng}", same(rgbs[-1], np.rint(want), 1.0))
check("binary and ASCII colours agree", same(rgbs[0], rgbs[1]))
ok_rgb = rgbs[0]
np.save(rgb_out, ok_rgb)
kv = plyfile.PlyData.read(kept_path)["vertex"].data
check("plyfile --keep color: the input's colours, as uchar", same(np.stack([kv["red"], kv["green"], kv["blue"]], 1), ok_rgb) and kv["red"].dtype == np.uint8)

import trimesh

m = trimesh.load(ply_bin, process=False)
check("trimesh: vertices", same(m.vertices, f32(xyz), 1e-6))
check("trimesh: vertex normals are nx ny nz", same(m.vertex_normals, normal, 1e-5))
check("trimesh: vertex colours", same(m.visual.vertex_colors[:, :3], ok_rgb))
raw = m.metadata["_ply_raw"]["vertex"]["data"]
check("trimesh: named fields in metadata['_ply_raw']", all(same(f32(raw[n]), f32(csv[n])) for n in names))
check("trimesh --keep color: the input's colours", same(trimesh.load(kept_path, process=False).visual.vertex_colors[:, :3], ok_rgb))

import open3d as o3d

om = o3d.io.read_triangle_mesh(ply_bin)
check("Open3D: vertex normals", om.has_vertex_normals() and same(np.asarray(om.vertex_normals), normal, 1e-6))
check("Open3D: vertex colours", om.has_vertex_colors() and same(np.rint(np.asarray(om.vertex_colors) * 255), ok_rgb))
tm = o3d.t.io.read_triangle_mesh(ply_bin)
check("Open3D --keep color: the input's colours", same(np.rint(np.asarray(o3d.io.read_triangle_mesh(kept_path).vertex_colors) * 255), ok_rgb))
check("Open3D tensor: normals and colours", same(tm.vertex.normals.numpy(), normal, 1e-6) and same(np.rint(tm.vertex.colors.numpy() * 255), ok_rgb))

import vtk
from vtk.util.numpy_support import vtk_to_numpy

r = vtk.vtkPLYReader()
r.SetFileName(ply_bin)
r.Update()
pd = r.GetOutput().GetPointData()
check("VTK (ParaView): normals", pd.GetNormals() is not None and same(vtk_to_numpy(pd.GetNormals()), normal, 1e-6))
check("VTK (ParaView): colours", pd.GetScalars() is not None and same(vtk_to_numpy(pd.GetScalars()), ok_rgb))
r.SetFileName(kept_path)
r.Update()
check("VTK (ParaView) --keep color: the input's colours", same(vtk_to_numpy(r.GetOutput().GetPointData().GetScalars()), ok_rgb))

import pymeshlab

for path in (ply_bin, ply_ascii):
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(path)
    mm = ms.current_mesh()
    tag = f"MeshLab {path.rsplit('/', 1)[-1]}"
    check(f"{tag}: vertices", same(mm.vertex_matrix(), f32(xyz), 1e-6))
    check(f"{tag}: quality = ball_H_r0", same(mm.vertex_scalar_array(), f32(csv["ball_H_r0"]), 1e-6))
    check(f"{tag}: normals", same(mm.vertex_normal_matrix(), normal, 1e-6))
    check(f"{tag}: colours", same(np.rint(mm.vertex_color_matrix()[:, :3] * 255), ok_rgb))
ms = pymeshlab.MeshSet()
ms.load_new_mesh(kept_path)
check("MeshLab --keep color: the input's colours", same(np.rint(ms.current_mesh().vertex_color_matrix()[:, :3] * 255), ok_rgb))

# CloudCompare's ASCII export: "//X Y Z R G B <scalar fields> Nx Ny Nz", 8 decimals; it loads
# the scalar_-prefixed properties as scalar fields (named without the prefix) and keeps
# normals in its own compressed form (measured: up to 2.3e-3 off).
with open(cc_path) as f:
    head = f.readline().lstrip("/").split()
cc = np.loadtxt(cc_path, comments="//")
col = {n: cc[:, i] for i, n in enumerate(head)}
fields = [n for n in head if n not in ("X", "Y", "Z", "R", "G", "B", "Nx", "Ny", "Nz")]
check("CloudCompare: every named field is a scalar field", sorted(fields) == sorted(names), f"{fields}")
check("CloudCompare: field values", all(same(col[n], f32(csv[n]), 1e-8) for n in fields if n in names))
check("CloudCompare: vertices", same(np.stack([col["X"], col["Y"], col["Z"]], 1), f32(xyz), 1e-8))
check("CloudCompare: colours", same(np.stack([col["R"], col["G"], col["B"]], 1), ok_rgb))
check("CloudCompare: normals", same(np.stack([col["Nx"], col["Ny"], col["Nz"]], 1), normal, 5e-3))

if failures:
    sys.exit(f"{len(failures)} viewer checks failed: {failures}")
print("every viewer check passed")
