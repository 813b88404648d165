//! Multi-scale features (Section 3.1) on shapes with known creases: a rounded cube (ridges), the
//! same cube as a cavity in a ball (ravines), a sphere (nothing), the shared fandisk (sharp mesh
//! edges), and `iicurv features` end to end.
//!
//! Scoring at scale r: a crease vertex is on a rounded edge (away from the corners, where an
//! edge ends); recall is the share of them found with the right kind. The kernel cannot place a
//! crease closer than its size, so a found vertex counts as correct (precision) when it lies
//! within r/2 of the crease; vertices farther than r from every crease are smooth and must never
//! be found. Measured: see the printed table, copied to docs/method.md.
use super::util::{bin, shared_mesh, write_mesh};
use iicurv::features::{DEFAULT_THRESHOLD, Feature, FeatureValues};
use iicurv::integrate::Integrator;
use iicurv::job::{self, JobConfig};
use iicurv::mesh::Mesh;
use iicurv::mesh::shapes::Shape;
use std::process::Command;

const RADII: [f64; 3] = [0.1, 0.2, 0.3];
const HALF: f64 = 1.0;
const CREASE: f64 = 0.05;

fn cube() -> Shape {
    Shape::RoundedCube { half: HALF, radius: CREASE }
}

/// Classes per vertex and scale with the ball estimator at r/h = 16, at the vertices in `eval`.
fn classes(mesh: &Mesh, radii: &[f64], eval: &[bool]) -> Vec<Vec<Option<Feature>>> {
    let cfg = JobConfig::ball(radii.to_vec(), 16.0, Integrator::Columns, 192);
    let store = job::run_at(mesh, &cfg, eval, &|_, _, _| {}).0;
    let vals = FeatureValues::new(&store, radii, 0, 1, DEFAULT_THRESHOLD);
    (0..mesh.positions.len()).map(|v| vals.classes(v).collect()).collect()
}

/// Precision and recall at each scale, given each vertex's distance to the nearest crease
/// (`None`: don't care) and the kind that crease has; asserts that nothing is found on smooth
/// vertices and nothing of the wrong kind.
fn score(
    name: &str,
    cls: &[Vec<Option<Feature>>],
    dist: &[Option<f64>],
    kind: Feature,
    crease_band: f64,
    radii: &[f64],
) -> Vec<(f64, f64)> {
    radii
        .iter()
        .enumerate()
        .map(|(s, &r)| {
            let (mut crease, mut found_crease, mut found, mut found_near, mut smooth_found, mut wrong) = (0, 0, 0, 0, 0, 0);
            for (c, d) in cls.iter().zip(dist) {
                let (Some(class), Some(d)) = (c[s], *d) else { continue };
                let is_feature = class != Feature::Neither;
                wrong += (is_feature && class != kind) as usize;
                if d <= crease_band {
                    crease += 1;
                    found_crease += (class == kind) as usize;
                }
                if is_feature {
                    found += 1;
                    found_near += (d <= r / 2.0) as usize;
                }
                smooth_found += (d > r && is_feature) as usize;
            }
            let (precision, recall) = (found_near as f64 / found.max(1) as f64, found_crease as f64 / crease.max(1) as f64);
            eprintln!("| {name} | r {r} | crease vertices {crease} | found {found} | precision {:.1}% | recall {:.1}% | smooth found {smooth_found} | wrong kind {wrong} |", 100.0 * precision, 100.0 * recall);
            assert_eq!(smooth_found, 0, "{name} r {r}: smooth vertices found");
            assert_eq!(wrong, 0, "{name} r {r}: features of the wrong kind");
            assert!(crease > 100, "{name}: too few crease vertices to score");
            (precision, recall)
        })
        .collect()
}

/// Distance of each rounded-cube vertex to the nearest crease (the rounded edge's surface,
/// measured across the face), `None` within 0.3 of a corner (where edges end).
fn cube_distances(mesh: &Mesh, shape: &Shape) -> Vec<Option<f64>> {
    mesh.positions
        .iter()
        .map(|p| {
            let (d, corner) = shape.crease_distance(*p, 0.3).unwrap();
            (!corner).then(|| (d * d - CREASE * CREASE).max(0.0).sqrt())
        })
        .collect()
}

#[test]
fn rounded_cube_ridges_at_every_scale() {
    let shape = cube();
    let mesh = shape.mesh(0.02);
    let all = vec![true; mesh.positions.len()];
    let cls = classes(&mesh, &RADII, &all);
    let dist = cube_distances(&mesh, &shape);
    for (p, r) in score("rounded cube", &cls, &dist, Feature::Ridge, 1e-9, &RADII) {
        assert!(r >= 0.99 && p >= 0.95, "precision {p} recall {r}");
    }
}

#[test]
fn cube_cavity_gives_ravines() {
    // A ball of radius 2 with the rounded cube cut out: its edges are concave, ravines.
    let shape = cube();
    let inner = shape.mesh(0.02);
    let outer = Shape::Sphere { radius: 2.0 }.mesh(0.1);
    let n = inner.positions.len() as u32;
    let mut positions = inner.positions.clone();
    positions.extend(&outer.positions);
    let mut triangles: Vec<[u32; 3]> = inner.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
    triangles.extend(outer.triangles.iter().map(|t| t.map(|v| v + n)));
    let mesh = Mesh::from_triangles(positions, triangles);
    let eval: Vec<bool> = (0..mesh.positions.len()).map(|v| v < n as usize).collect();
    let cls = classes(&mesh, &RADII, &eval);
    let mut dist = cube_distances(&inner, &shape);
    dist.resize(mesh.positions.len(), None);
    for (p, r) in score("cube cavity", &cls, &dist, Feature::Ravine, 1e-9, &RADII) {
        assert!(r >= 0.99 && p >= 0.95, "precision {p} recall {r}");
    }
}

#[test]
fn nothing_on_a_sphere() {
    let mesh = Shape::Sphere { radius: 1.0 }.mesh(0.02);
    let all = vec![true; mesh.positions.len()];
    let cls = classes(&mesh, &RADII, &all);
    let found = cls.iter().flatten().filter(|c| **c != Some(Feature::Neither)).count();
    assert_eq!(found, 0, "features found on a sphere");
    assert!(cls.iter().flatten().all(|c| c.is_some()));
}

/// The shared fandisk: creases are its sharp mesh edges (dihedral angle above 30°), ridges where
/// convex, ravines where concave. Scored per kind, at 1%, 2% and 3% of the diagonal.
#[test]
fn fandisk_sharp_edges() {
    let Some(path) = shared_mesh("fandisk.ply") else { return };
    let (mesh, _) = iicurv::mesh::ply_read::read_ply(&path).unwrap();
    let mesh = Mesh::from_triangles(mesh.positions, mesh.triangles);
    let diag = mesh.bbox_diagonal();
    let radii: Vec<f64> = [0.01, 0.02, 0.03].iter().map(|f| f * diag).collect();
    // Sharp edges from the dihedral angle, with the sign from the face orientation (outward:
    // the signed volume is positive).
    let vol: f64 = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let sign = vol.signum();
    let normal = |t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
        (b - a).cross(c - a).normalize() * sign
    };
    let mut faces_of: std::collections::HashMap<(u32, u32), Vec<usize>> = Default::default();
    for (f, t) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            faces_of.entry((a.min(b), a.max(b))).or_default().push(f);
        }
    }
    let mut sharp: [Vec<(glam::DVec3, glam::DVec3)>; 2] = Default::default();
    for (&(a, b), fs) in &faces_of {
        let [f, g] = fs[..] else { continue };
        let (nf, ng) = (normal(&mesh.triangles[f]), normal(&mesh.triangles[g]));
        if nf.dot(ng) > 30f64.to_radians().cos() {
            continue;
        }
        // Convex when the other face's far corner lies behind this face's plane.
        let other = mesh.triangles[g].iter().copied().find(|&v| v != a && v != b).unwrap();
        let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        let convex = nf.dot(mesh.positions[other as usize] - pa) < 0.0;
        sharp[if convex { 0 } else { 1 }].push((pa, pb));
    }
    let seg = |p: glam::DVec3, (a, b): (glam::DVec3, glam::DVec3)| {
        let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
        (p - a - t * (b - a)).length()
    };
    let all = vec![true; mesh.positions.len()];
    let cls = classes(&mesh, &radii, &all);
    for (k, kind) in [Feature::Ridge, Feature::Ravine].into_iter().enumerate() {
        eprintln!("fandisk: {} sharp {} edges", sharp[k].len(), ["convex", "concave"][k]);
        let dist: Vec<Option<f64>> = mesh.positions.iter().map(|&p| sharp[k].iter().map(|&s| seg(p, s)).reduce(f64::min)).collect();
        // Only this kind is scored; vertices near the other kind's creases are don't-care.
        let other: Vec<f64> =
            mesh.positions.iter().map(|&p| sharp[1 - k].iter().map(|&s| seg(p, s)).fold(f64::INFINITY, f64::min)).collect();
        let mut per_kind: Vec<Vec<Option<Feature>>> = cls.clone();
        for (c, o) in per_kind.iter_mut().zip(&other) {
            for (s, x) in c.iter_mut().enumerate() {
                if *o <= radii[s] {
                    *x = None;
                }
            }
        }
        let scores = fandisk_score(&format!("fandisk {kind:?}"), &per_kind, &dist, kind, &radii);
        for (p, r) in scores {
            assert!(r >= 0.8, "fandisk {kind:?} recall {r}");
            assert!(p >= 0.45, "fandisk {kind:?} precision {p}");
        }
    }
}

/// The fandisk's smooth parts include tight fillets that are ridges at coarse scales by the
/// rule (curvature radius below r/τ), so there the smooth-vertex check is a count, not zero.
fn fandisk_score(name: &str, cls: &[Vec<Option<Feature>>], dist: &[Option<f64>], kind: Feature, radii: &[f64]) -> Vec<(f64, f64)> {
    radii
        .iter()
        .enumerate()
        .map(|(s, &r)| {
            let (mut crease, mut found_crease, mut found, mut found_near) = (0, 0, 0, 0);
            for (c, d) in cls.iter().zip(dist) {
                let (Some(class), Some(d)) = (c[s], *d) else { continue };
                if d <= 1e-9 {
                    crease += 1;
                    found_crease += (class == kind) as usize;
                }
                if class == kind {
                    found += 1;
                    found_near += (d <= r / 2.0) as usize;
                }
            }
            let (p, rc) = (found_near as f64 / found.max(1) as f64, found_crease as f64 / crease.max(1) as f64);
            eprintln!(
                "| {name} | r {r:.4} | crease vertices {crease} | found {found} | precision {:.1}% | recall {:.1}% |",
                100.0 * p,
                100.0 * rc
            );
            (p, rc)
        })
        .collect()
}

/// `iicurv features` writes the classes and the persistence: 3 on the cube's edges, 0 on the
/// middle of its faces.
#[test]
fn features_command_writes_persistence() {
    let d = tempfile::tempdir().unwrap();
    let shape = cube();
    let mesh = shape.mesh(0.04);
    let input = d.path().join("cube.ply");
    write_mesh(&mesh, &input, false);
    let out = d.path().join("f.csv");
    let st = Command::new(bin())
        .args(["features"])
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .args(["--radius", "0.1,0.2,0.3", "--format", "csv", "--progress", "none"])
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &head[4..],
        [
            "feature_r0",
            "strength_r0",
            "developable_r0",
            "feature_r1",
            "strength_r1",
            "developable_r1",
            "feature_r2",
            "strength_r2",
            "developable_r2",
            "ridge_persistence",
            "ravine_persistence"
        ]
    );
    let (mut edge, mut middle) = (0, 0);
    for (v, line) in lines.enumerate() {
        let f: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let (dist, corner) = shape.crease_distance(mesh.positions[v], 0.3).unwrap();
        assert_eq!(f[14], 0.0, "no ravines on a convex cube");
        if dist <= CREASE + 1e-9 && !corner {
            assert_eq!(f[13], 3.0, "edge vertex {v}: {line}");
            edge += 1;
        } else if dist > 0.5 {
            assert_eq!(f[13], 0.0, "face vertex {v}: {line}");
            middle += 1;
        }
    }
    assert!(edge > 100 && middle > 100, "{edge} {middle}");
    let bad = Command::new(bin())
        .args(["features"])
        .arg(&input)
        .arg("-o")
        .arg(&out)
        .args(["--radius", "0.1", "--threshold", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("--threshold"));
}
