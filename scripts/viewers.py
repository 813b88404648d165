"""Whether MeshLab (pymeshlab), ParaView's reader (VTK's vtkPLYReader), trimesh, Open3D and plyfile read iicurv's PLY output as
curvature: each must see the standard properties (normals, quality, colours) with the values of
the fields they come from, and, where it reads custom properties, every named field with the
values of the CSV output of the same job. Usage: viewers.py RESULT.ply RESULT-ascii.ply RESULT.csv
"""
import sys

import numpy as np

ply_bin, ply_ascii, csv_path = sys.argv[1:4]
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

import trimesh

m = trimesh.load(ply_bin, process=False)
check("trimesh: vertices", same(m.vertices, f32(xyz), 1e-6))
check("trimesh: vertex normals are nx ny nz", same(m.vertex_normals, normal, 1e-5))
check("trimesh: vertex colours", same(m.visual.vertex_colors[:, :3], ok_rgb))
raw = m.metadata["_ply_raw"]["vertex"]["data"]
check("trimesh: named fields in metadata['_ply_raw']", all(same(f32(raw[n]), f32(csv[n])) for n in names))

import open3d as o3d

om = o3d.io.read_triangle_mesh(ply_bin)
check("Open3D: vertex normals", om.has_vertex_normals() and same(np.asarray(om.vertex_normals), normal, 1e-6))
check("Open3D: vertex colours", om.has_vertex_colors() and same(np.rint(np.asarray(om.vertex_colors) * 255), ok_rgb))
tm = o3d.t.io.read_triangle_mesh(ply_bin)
check("Open3D tensor: normals and colours", same(tm.vertex.normals.numpy(), normal, 1e-6) and same(np.rint(tm.vertex.colors.numpy() * 255), ok_rgb))

import vtk
from vtk.util.numpy_support import vtk_to_numpy

r = vtk.vtkPLYReader()
r.SetFileName(ply_bin)
r.Update()
pd = r.GetOutput().GetPointData()
check("VTK (ParaView): normals", pd.GetNormals() is not None and same(vtk_to_numpy(pd.GetNormals()), normal, 1e-6))
check("VTK (ParaView): colours", pd.GetScalars() is not None and same(vtk_to_numpy(pd.GetScalars()), ok_rgb))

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

if failures:
    sys.exit(f"{len(failures)} viewer checks failed: {failures}")
print("every viewer check passed")
