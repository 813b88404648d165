"""Accuracy and time of iicurv against MeshLab (APSS, scale-dependent quadric fitting, through
pymeshlab) and CGAL's jet fitting, side by side, on analytic shapes. Run by scripts/compare-peers,
which makes the venv, builds the jet program and iicurv, and passes their paths.

Shapes: implicit surfaces F = 0 (F < 0 inside), meshed by MeshLab's marching cubes, remeshed
isotropically to about 50k triangles, every vertex projected onto F = 0 by Newton's method. The
exact curvature at a vertex comes from the gradient and Hessian of F (central differences): the
shape operator is P H P / |grad F| with P the tangent projector, convex positive. Noise moves
each vertex along the exact normal by N(0, sigma^2), sigma a share of the bounding-box diagonal;
the truth is the clean surface at the undisplaced vertex.

Every tool runs over the same ladder of radii in mean edge lengths; its best radius is picked by
the truth (which favours every tool alike). Errors: RMS of k1 and k2 together and of H, in % of
max|k| over the shape; the mean angle of d1 from the exact direction where |k1 - k2| is above
20% of max|k| (umbilic points have no direction); NaN: vertices without a value (left out of the
errors). Time: one run at the best radius, wall clock on this machine.
"""

import argparse
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pymeshlab as ml

LADDER = [1.5, 3.0, 6.0, 12.0, 24.0]
NOISE = [0.0, 0.005, 0.02]
IICURV_ESTIMATORS = ["ball", "ball-robust", "ball-surface", "normal-field"]
# Those run again with the radius chosen per vertex (`--radius a..b`): the ones with offsets.
AUTO_ESTIMATORS = ["ball-surface", "normal-field"]


def torus_sdf(cx):
    return f"(sqrt((sqrt((x-({cx}))*(x-({cx}))+y*y)-0.6)*(sqrt((x-({cx}))*(x-({cx}))+y*y)-0.6)+z*z)-0.25)"


# name: (expression in x, y, z valid for both muparser and numpy, half-size of the box)
SHAPES = {
    "sphere": ("x*x+y*y+z*z-1", 1.2),
    "ellipsoid 1 x 0.7 x 0.5": ("x*x+y*y/0.49+z*z/0.25-1", 1.2),
    "torus 1 x 0.4": ("(x*x+y*y+z*z+1-0.16)*(x*x+y*y+z*z+1-0.16)-4*(x*x+y*y)", 1.5),
    # Two tori (0.6, 0.25) 0.04 apart, joined by the product of their distances: genus 2,
    # max|k| 4.5 at the saddles of the bridge.
    "genus 2 (two joined tori)": (f"{torus_sdf(-0.87)}*{torus_sdf(0.87)}-0.05", 1.9),
}


def implicit(expr):
    def f(p):
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        return eval(expr, {"sqrt": np.sqrt}, {"x": x, "y": y, "z": z})

    return f


def derivatives(f, p, h=1e-4):
    """Gradient and Hessian of f at points p (n x 3) by central differences."""
    e = np.eye(3) * h
    g = np.stack([(f(p + e[i]) - f(p - e[i])) / (2 * h) for i in range(3)], -1)
    f0 = f(p)
    hess = np.empty((len(p), 3, 3))
    for i in range(3):
        hess[:, i, i] = (f(p + e[i]) - 2 * f0 + f(p - e[i])) / (h * h)
        for j in range(i + 1, 3):
            v = (f(p + e[i] + e[j]) - f(p + e[i] - e[j]) - f(p - e[i] + e[j]) + f(p - e[i] - e[j])) / (4 * h * h)
            hess[:, i, j] = hess[:, j, i] = v
    return g, hess


def exact_curvature(f, p):
    """k1 >= k2 (convex positive), d1 and the outward normal at points p on f = 0."""
    g, hess = derivatives(f, p)
    gn = np.linalg.norm(g, axis=1)
    n = g / gn[:, None]
    proj = np.eye(3)[None] - n[:, :, None] * n[:, None, :]
    shape = proj @ hess @ proj / gn[:, None, None]
    w, v = np.linalg.eigh(shape)
    # The eigenvalue along n is 0; the other two are the curvatures.
    along = np.abs(np.einsum("nij,ni->nj", v, n))
    order = np.argsort(along, axis=1)[:, :2]
    k = np.take_along_axis(w, order, 1)
    dirs = np.take_along_axis(v, order[:, None, :].repeat(3, 1), 2)
    big = np.argmax(k, axis=1)
    k1 = k[np.arange(len(p)), big]
    k2 = k[np.arange(len(p)), 1 - big]
    d1 = dirs[np.arange(len(p)), :, big]
    return k1, k2, d1, n


def project(f, p, iters=6):
    for _ in range(iters):
        g, _ = derivatives(f, p)
        p = p - (f(p) / np.sum(g * g, axis=1))[:, None] * g
    return p


def make_shape(expr, half, triangles):
    ms = ml.MeshSet()
    ms.create_implicit_surface(expr=expr, voxelsize=half / 40, minx=-half, miny=-half, minz=-half, maxx=half, maxy=half, maxz=half)
    m = ms.current_mesh()
    v, t = m.vertex_matrix(), m.face_matrix()
    area = 0.5 * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
    edge = np.sqrt(area / (triangles * np.sqrt(3) / 4))
    ms.meshing_isotropic_explicit_remeshing(iterations=6, targetlen=ml.PureValue(edge))
    m = ms.current_mesh()
    genus = ms.get_topological_measures()["genus"]
    v = project(implicit(expr), m.vertex_matrix().copy())
    return v, m.face_matrix().copy(), genus


def mean_edge(v, t):
    e = np.concatenate([v[t[:, 0]] - v[t[:, 1]], v[t[:, 1]] - v[t[:, 2]], v[t[:, 2]] - v[t[:, 0]]])
    return np.linalg.norm(e, axis=1).mean()


def vertex_normals(v, t):
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, t[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]


def write_ply(path, v, t):
    with open(path, "wb") as out:
        out.write(
            (
                "ply\nformat binary_little_endian 1.0\n"
                f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
                f"element face {len(t)}\nproperty list uchar int vertex_indices\nend_header\n"
            ).encode()
        )
        out.write(np.ascontiguousarray(v, "<f8").tobytes())
        faces = np.zeros(len(t), dtype=[("n", "u1"), ("i", "<i4", 3)])
        faces["n"], faces["i"] = 3, t
        out.write(faces.tobytes())


class Truth:
    def __init__(self, k1, k2, d1):
        self.k1, self.k2, self.d1 = k1, k2, d1
        self.kmax = max(np.abs(k1).max(), np.abs(k2).max())
        self.directional = np.abs(k1 - k2) > 0.2 * self.kmax

    def errors(self, k1, k2, d1=None):
        ok = np.isfinite(k1) & np.isfinite(k2)
        if ok.sum() == 0:
            return dict(k=np.inf, H=np.inf, dir=None, nan=1.0)
        ek = np.sqrt(np.mean(((k1 - self.k1)[ok] ** 2 + (k2 - self.k2)[ok] ** 2) / 2)) / self.kmax
        eh = np.sqrt(np.mean(((k1 + k2 - self.k1 - self.k2)[ok] / 2) ** 2)) / self.kmax
        out = dict(k=100 * ek, H=100 * eh, dir=None, nan=1.0 - ok.mean())
        if d1 is not None:
            sel = ok & self.directional & np.all(np.isfinite(d1), axis=1)
            if sel.any():
                d = d1[sel] / np.maximum(np.linalg.norm(d1[sel], axis=1), 1e-300)[:, None]
                # The angle of the lines in the tangent plane (d1 has no sign).
                c = np.abs(np.sum(d * self.d1[sel], axis=1)).clip(0, 1)
                out["dir"] = float(np.degrees(np.arccos(c)).mean())
        return out


def run_iicurv(binary, ply, radii, estimators, workdir, extra=(), parse=True):
    """One `iicurv curvature` run: its CSV (None without `parse`) and its wall clock."""
    out = os.path.join(workdir, "iicurv.csv")
    spec = ",".join(r if isinstance(r, str) else f"{r:.9g}" for r in radii)
    cmd = [binary, "curvature", ply, "-o", out, "--radius", spec, "--estimator", ",".join(estimators), "--progress", "none", "--summary", "json", *extra]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    secs = time.perf_counter() - t
    d = np.genfromtxt(out, delimiter=",", names=True) if parse else None
    os.remove(out)
    return d, secs


def iicurv_tool(binary, ply, truth, radii, workdir):
    d, _ = run_iicurv(binary, ply, radii, IICURV_ESTIMATORS, workdir)
    results = []
    for est in IICURV_ESTIMATORS:
        pre = est.replace("-", "")
        trials = []
        for s, mult in enumerate(LADDER):
            col = lambda f: d[f"{pre}_{f}_r{s}"]
            trials.append((mult, truth.errors(col("k1"), col("k2"), np.stack([col("d1x"), col("d1y"), col("d1z")], 1)), None))
        best = best_of(f"iicurv {est}", trials)
        if best is not None:
            tool, mult, e, _ = best
            _, secs = run_iicurv(binary, ply, [radii[LADDER.index(mult)]], [est], workdir)
            results.append((tool, mult, e, secs))
    # The automatic scale over the same span (a ladder √2 apart), one run each.
    edge = radii[0] / LADDER[0]
    for est in AUTO_ESTIMATORS:
        pre = est.replace("-", "")
        d, secs = run_iicurv(binary, ply, [f"{radii[0]:.9g}..{radii[-1]:.9g}"], [est], workdir)
        col = lambda f: d[f"{pre}_{f}_auto"]
        e = truth.errors(col("k1"), col("k2"), np.stack([col("d1x"), col("d1y"), col("d1z")], 1))
        results.append((f"iicurv {est}, --radius auto", float(np.nanmedian(col("radius"))) / edge, e, secs))
    return results


def meshlab(v, t, filters, timed=False):
    """Runs pymeshlab filters on the mesh (v, t) in a child process, which MeshLab's APSS can
    crash (a double free on noisy meshes at small scales): each filter is (name, kwargs), and
    the result is the vertex scalar and the two principal directions after each (`timed`: the
    filters' seconds instead), or None when the child died."""
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)

    def work():
        os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # MeshLab prints to stdout
        ms = ml.MeshSet()
        ms.add_mesh(ml.Mesh(v, t))
        out = []
        t0 = time.perf_counter()
        for name, kwargs in filters:
            getattr(ms, name)(**kwargs)
            if not timed:
                m = ms.current_mesh()
                out.append((m.vertex_scalar_array().copy(), m.vertex_curvature_principal_dir1_matrix().copy(), m.vertex_curvature_principal_dir2_matrix().copy()))
        child.send(time.perf_counter() - t0 if timed else out)

    proc = ctx.Process(target=work)
    proc.start()
    child.close()
    try:
        out = parent.recv()
    except EOFError:
        out = None
    proc.join()
    return out if proc.exitcode == 0 else None


def best_of(tool, trials):
    """The trial (ladder rung, errors, seconds) with the smallest k error among those with at
    most 1% NaN; None when there is none."""
    ok = [x for x in trials if x[1]["nan"] <= 0.01]
    if not ok:
        return None
    mult, e, secs = min(ok, key=lambda x: x[1]["k"])
    return (tool, mult, e, secs)


def apss_tool(v, t, truth):
    trials = []
    for fs in LADDER:
        tm = time.perf_counter()
        out = meshlab(v, t, [("compute_curvature_and_color_apss_per_vertex", dict(filterscale=fs, curvaturetype=c)) for c in ["K1", "K2"]])
        secs = time.perf_counter() - tm
        if out is None:
            print(f"  MeshLab APSS crashed at filter scale {fs}", file=sys.stderr)
            continue
        # MeshLab's first direction is that of the smaller curvature in iicurv's sign convention.
        (a, _, d2), (b, _, _) = out
        trials.append((fs, truth.errors(np.maximum(a, b), np.minimum(a, b), d2), secs))
    return best_of("MeshLab APSS", trials)


def quadric_tool(v, t, truth, edge):
    trials = []
    for mult in LADDER:
        tm = time.perf_counter()
        kw = dict(method="Scale Dependent Quadric Fitting", scale=ml.PureValue(mult * edge), autoclean=False)
        out = meshlab(v, t, [("compute_curvature_principal_directions_per_vertex", dict(kw, curvcolormethod=c)) for c in ["Max Curvature", "Min Curvature"]])
        secs = time.perf_counter() - tm
        if out is None:
            print(f"  MeshLab quadric fitting crashed at scale {mult} edges", file=sys.stderr)
            continue
        (a, d1, d2), (b, _, _) = out
        d = np.where((a >= b)[:, None], d2, d1)
        trials.append((mult, truth.errors(np.maximum(a, b), np.minimum(a, b), d), secs))
    return best_of("MeshLab quadric fit", trials)


def write_jet_input(path, v, t):
    """The jet program's input: the vertex count, then positions and outward normals."""
    with open(path, "wb") as out:
        out.write(np.uint64(len(v)).tobytes())
        out.write(np.ascontiguousarray(np.hstack([v, vertex_normals(v, t)]), "<f8").tobytes())


def jet_tool(jet, v, t, truth, edge, degree, workdir):
    src = os.path.join(workdir, "jet.in")
    dst = os.path.join(workdir, "jet.out")
    write_jet_input(src, v, t)
    trials = []
    for mult in LADDER:
        tm = time.perf_counter()
        subprocess.run([jet, src, dst, f"{mult * edge:.9g}", str(degree)], check=True)
        secs = time.perf_counter() - tm
        r = np.fromfile(dst, "<f8").reshape(-1, 5)
        trials.append((mult, truth.errors(r[:, 0], r[:, 1], r[:, 2:5]), secs))
    return best_of(f"CGAL jet, degree {degree}", trials)


def speed(a):
    """Throughput in one run on a remeshed unit sphere of about 500k triangles at r = 0.1, one
    thread: iicurv's whole process (`ball` and `ball-surface`, r/h = 16), the peers' compute
    (MeshLab's filters timed in their child process, the jet program's whole process)."""
    expr, half = SHAPES["sphere"]
    clean, tris, _ = make_shape(expr, half, a.triangles)
    edge = mean_edge(clean, tris)
    r = 0.1
    print(f"# sphere: {len(clean)} vertices, {len(tris)} triangles, mean edge {edge:.4g}, r = {r} ({r / edge:.1f} edges)", file=sys.stderr)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        ply = os.path.join(work, "sphere.ply")
        write_ply(ply, clean, tris)
        for est in ["ball", "ball-surface"]:
            _, secs = run_iicurv(a.iicurv, ply, [r], [est], work, extra=["--threads", "1"], parse=False)
            rows.append((f"iicurv `{est}`, r/h = 16 (whole process)", secs))
        os.environ["OMP_NUM_THREADS"] = "1"
        for name, filters in [
            ("MeshLab 1-ring quadric fitting", [("compute_curvature_principal_directions_per_vertex", dict(method="Quadric Fitting", autoclean=False))]),
            (f"MeshLab APSS, filter scale {r / edge:.1f}", [("compute_curvature_and_color_apss_per_vertex", dict(filterscale=r / edge, curvaturetype="K1"))]),
        ]:
            out = meshlab(clean, tris, filters, timed=True)
            rows.append((name, out if out is not None else float("nan")))
        src = os.path.join(work, "jet.in")
        write_jet_input(src, clean, tris)
        t = time.perf_counter()
        subprocess.run([a.jet, src, os.path.join(work, "jet.out"), f"{r:.9g}", "2"], check=True)
        rows.append(("CGAL jet fitting, degree 2 (whole process)", time.perf_counter() - t))
    print("| tool | time (s) | vertices/s |")
    print("|---|---|---|")
    for name, secs in rows:
        print(f"| {name} | {secs:.2f} | {len(clean) / secs:.0f} |")


def fmt(e, key, digits=2):
    x = e[key]
    return "—" if x is None else f"{x:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--iicurv", required=True)
    ap.add_argument("--jet", required=True)
    ap.add_argument("--triangles", type=int, default=50000)
    ap.add_argument("--shapes", default=",".join(SHAPES), help="comma-separated shape names (default: all)")
    ap.add_argument("--noise", default=",".join(str(s) for s in NOISE), help="noise levels, shares of the diagonal")
    ap.add_argument("--tools", default="iicurv,apss,quadric,jet", help="comma-separated: iicurv, apss, quadric, jet")
    ap.add_argument("--speed", action="store_true", help="the throughput table instead (a sphere of --triangles, default 500k here)")
    a = ap.parse_args()
    if a.speed:
        if a.triangles == 50000:
            a.triangles = 500000
        return speed(a)
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for name in a.shapes.split(","):
            expr, half = SHAPES[name]
            f = implicit(expr)
            clean, tris, genus = make_shape(expr, half, a.triangles)
            k1, k2, d1, n = exact_curvature(f, clean)
            truth = Truth(k1, k2, d1)
            edge = mean_edge(clean, tris)
            diag = np.linalg.norm(clean.max(0) - clean.min(0))
            print(f"# {name}: {len(clean)} vertices, {len(tris)} triangles, genus {genus}, mean edge {edge:.4g}, max|k| {truth.kmax:.3g}, |F| <= {np.abs(f(clean)).max():.1e}", file=sys.stderr)
            for sigma in [float(s) for s in a.noise.split(",")]:
                rng = np.random.default_rng(17)
                v = clean + n * (sigma * diag * rng.standard_normal(len(clean)))[:, None]
                ply = os.path.join(work, "shape.ply")
                write_ply(ply, v, tris)
                case = f"{name}, " + ("clean" if sigma == 0 else f"σ {100 * sigma:g}%")
                tools = a.tools.split(",")
                results = iicurv_tool(a.iicurv, ply, truth, [m * edge for m in LADDER], work) if "iicurv" in tools else []
                results += [apss_tool(v, tris, truth)] if "apss" in tools else []
                results += [quadric_tool(v, tris, truth, edge)] if "quadric" in tools else []
                results += [jet_tool(a.jet, v, tris, truth, edge, d, work) for d in (2, 4)] if "jet" in tools else []
                for tool, mult, e, secs in filter(None, results):
                    rows.append((case, tool, mult, e, secs))
                    print(f"{case} | {tool} | {mult:g} | k {e['k']:.2f}% H {e['H']:.2f}% dir {fmt(e, 'dir', 1)} NaN {100 * e['nan']:.2f}% | {secs:.2f} s", file=sys.stderr)
    print("| case | tool | best r (mean edges; auto: the median chosen) | RMS k1, k2 (% of max abs k) | RMS H (%) | d1 error (°) | NaN | time at best r (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for case, tool, mult, e, secs in rows:
        print(f"| {case} | {tool} | {mult:g} | {e['k']:.2f} | {e['H']:.2f} | {fmt(e, 'dir', 1)} | {100 * e['nan']:.2f}% | {secs:.2f} |")


if __name__ == "__main__":
    main()
