// CGAL's jet fitting (Cazals & Pouget, Monge_via_jet_fitting) at every vertex of a point set,
// for scripts/compare-peers: the neighbours within a radius of each vertex are fitted with a
// jet of degree d, and the Monge form gives k1 >= k2 and the direction of k1, oriented by the
// vertex normal and converted to iicurv's convention (convex positive, outward normals).
//
// Usage: jet IN OUT RADIUS DEGREE. IN: u64 n, then n records of 6 f64 (position, outward
// normal). OUT: n records of 5 f64 (k1, k2, d1), NaN where the ball has too few points.
#include <CGAL/Monge_via_jet_fitting.h>
#include <CGAL/Simple_cartesian.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <unordered_map>
#include <vector>

typedef CGAL::Simple_cartesian<double> K;
typedef CGAL::Monge_via_jet_fitting<K> Fitting;

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: jet IN OUT RADIUS DEGREE\n");
    return 2;
  }
  const double r = std::atof(argv[3]);
  const int degree = std::atoi(argv[4]);
  FILE* in = std::fopen(argv[1], "rb");
  if (!in) { std::perror(argv[1]); return 1; }
  std::uint64_t n = 0;
  if (std::fread(&n, 8, 1, in) != 1) { std::fprintf(stderr, "%s: no header\n", argv[1]); return 1; }
  std::vector<double> pn(6 * n);
  if (std::fread(pn.data(), 8, pn.size(), in) != pn.size()) { std::fprintf(stderr, "%s: short\n", argv[1]); return 1; }
  std::fclose(in);
  // Uniform grid of cell r: the ball's neighbours are in the 27 cells around its centre.
  auto cell = [&](double x) { return (std::int64_t)std::floor(x / r); };
  auto key = [](std::int64_t i, std::int64_t j, std::int64_t k) {
    return (std::uint64_t)((i & 0x1fffff) | ((j & 0x1fffff) << 21) | ((k & 0x1fffff) << 42));
  };
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> grid;
  for (std::uint64_t v = 0; v < n; ++v)
    grid[key(cell(pn[6 * v]), cell(pn[6 * v + 1]), cell(pn[6 * v + 2]))].push_back((std::uint32_t)v);
  const std::size_t needed = (degree + 1) * (degree + 2) / 2;
  std::vector<double> out(5 * n, NAN);
  std::vector<K::Point_3> pts;
  for (std::uint64_t v = 0; v < n; ++v) {
    const double* p = &pn[6 * v];
    pts.clear();
    pts.push_back(K::Point_3(p[0], p[1], p[2]));  // the fitting's origin is the first point
    for (int di = -1; di <= 1; ++di)
      for (int dj = -1; dj <= 1; ++dj)
        for (int dk = -1; dk <= 1; ++dk) {
          auto it = grid.find(key(cell(p[0]) + di, cell(p[1]) + dj, cell(p[2]) + dk));
          if (it == grid.end()) continue;
          for (std::uint32_t w : it->second) {
            const double* q = &pn[6 * w];
            double d2 = (q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]) + (q[2] - p[2]) * (q[2] - p[2]);
            if (w != v && d2 <= r * r) pts.push_back(K::Point_3(q[0], q[1], q[2]));
          }
        }
    if (pts.size() < needed + 2) continue;
    Fitting fitting;
    Fitting::Monge_form monge = fitting(pts.begin(), pts.end(), degree, 2);
    monge.comply_wrt_given_normal(K::Vector_3(p[3], p[4], p[5]));
    // CGAL's curvatures are positive where the surface bends towards the normal: with an
    // outward normal that is concave, so iicurv's k1 = -CGAL's minimal one, along its d2.
    const double ka = monge.principal_curvatures(0), kb = monge.principal_curvatures(1);
    K::Vector_3 d = ka <= kb ? monge.maximal_principal_direction() : monge.minimal_principal_direction();
    out[5 * v] = -std::min(ka, kb);
    out[5 * v + 1] = -std::max(ka, kb);
    out[5 * v + 2] = d.x();
    out[5 * v + 3] = d.y();
    out[5 * v + 4] = d.z();
  }
  FILE* o = std::fopen(argv[2], "wb");
  if (!o || std::fwrite(out.data(), 8, out.size(), o) != out.size() || std::fclose(o) != 0) {
    std::perror(argv[2]);
    return 1;
  }
  return 0;
}
