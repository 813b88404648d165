"""Whether Blender (the bpy module, its PLY importer) reads iicurv's PLY output as curvature: every
named field and the quality as a point attribute with the values of the CSV output of the same
job, the normals as its custom normals, the colours as its colour attribute. Run by
scripts/viewers.sh with Blender's Python module.

Usage: viewers_blender.py RESULT.ply RESULT.csv RGB.npy (the colours viewers.py found)
"""
import sys

import bpy
import numpy as np

ply, csv_path, rgb_path = sys.argv[1:4]
failures = []


def check(what, ok):
    print(f"{'ok  ' if ok else 'FAIL'} Blender: {what}")
    if not ok:
        failures.append(what)


def read(coll, attr, width, n, dtype=np.float32):
    buf = np.empty(n * width, dtype=dtype)
    coll.foreach_get(attr, buf)
    return buf.reshape(n, width) if width > 1 else buf


csv = np.genfromtxt(csv_path, delimiter=",", names=True, dtype=np.float64)
names = [n for n in csv.dtype.names if n not in ("vertex", "x", "y", "z")]
bpy.ops.wm.ply_import(filepath=ply)
me = bpy.context.selected_objects[0].data
n = len(me.vertices)
check("vertices", n == len(csv) and np.allclose(read(me.vertices, "co", 3, n), np.stack([csv["x"], csv["y"], csv["z"]], 1), atol=1e-6))
f32 = lambda a: np.asarray(a, dtype=np.float32)
missing = [k for k in names if k not in me.attributes]
check(f"every named field is a point attribute (missing: {missing})", not missing)
wrong = [k for k in names if k in me.attributes and not np.array_equal(read(me.attributes[k].data, "value", 1, n), f32(csv[k]), equal_nan=True)]
check(f"field values (wrong: {wrong})", not wrong)
check("quality = ball_H_r0", np.array_equal(read(me.attributes["quality"].data, "value", 1, n), f32(csv["ball_H_r0"]), equal_nan=True))
# Colours come in as linear floats: back through the sRGB curve to bytes.
lin = read(me.color_attributes[0].data, "color", 4, n)[:, :3]
srgb = np.where(lin <= 0.0031308, lin * 12.92, 1.055 * np.power(lin, 1 / 2.4) - 0.055)
check("colours", np.array_equal(np.rint(srgb * 255), np.load(rgb_path)))
# Custom normals are stored per corner in a 16-bit encoding (about 1e-2).
corners = len(me.loops)
cn = read(me.corner_normals, "vector", 3, corners)
cv = read(me.loops, "vertex_index", 1, corners, np.int32)
normal = np.stack([csv["ball_nx_r0"], csv["ball_ny_r0"], csv["ball_nz_r0"]], 1)
check("normals are the custom normals", me.has_custom_normals and np.abs(cn - normal[cv]).max() < 2e-2)
if failures:
    sys.exit(f"{len(failures)} Blender checks failed: {failures}")
print("every Blender check passed")
