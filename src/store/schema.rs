//! The result schema, in one place: the fields of a record and their units, the output property
//! names, the header comments of a result file (written by [`ResultHeader::comments`], read back
//! by [`ResultHeader::parse_scales`]), and reading a result file back as a field ([`read_result`]).
//!
//! A record is [`RECORD`] `f32` values per vertex, scale and estimator: [`FIELDS`] in order, the
//! fifth being the estimator's own ([`crate::estimate::Estimate::fifth_field`]). Output names are
//! `<estimator>_<field>_r<scale>`.
//!
//! **Units.** Records are stored relative to the mesh's own scale: a value of world unit
//! lengthᵖ is stored as value · L⁻ᵖ with L = 2ᵉ the power of two nearest the bounding-box
//! diagonal ([`Units`]). Multiplying by a power of two is exact, so a record read back in world
//! units has the bits a direct `f32` conversion would give, while a mesh scaled by 10³⁰ or
//! 10⁻³⁰ keeps every stored value in range (K = k1·k2 alone would overflow `f32` at 10⁻²⁰).
//! Output files carry `double` properties when world values would leave the `f32` range
//! ([`Units::needs_double`]).

use crate::estimate::{BallCurvature, Estimator};
use crate::integrate::Integrator;
use crate::mesh::MeshError;
use std::path::Path;

/// Fields of one record, in order; `H*` is the estimator's fifth field (`Hball`, `Hsphere`,
/// `Hbary` or `offset`). The last two are the ball's reliability: `cover`, the share of its disc
/// where the surface through p was found or the solid is known (1 everywhere on a closed
/// surface, less near holes and rims), and `other`, the share of its inner disc (radius r/2)
/// where another sheet crossed the ball, left out from 0.5 on (thin walls); NaN where not
/// measured (the fft integrator).
pub const FIELDS: [&str; 13] = ["k1", "k2", "H", "K", "H*", "nx", "ny", "nz", "d1x", "d1y", "d1z", "cover", "other"];
/// A ball whose `cover` is below this is flagged (counted in the summary): the tangent plane stood
/// in for the sheet somewhere in its disc, which moves curvatures by up to a third where it
/// covers a few per cent of the disc at its rim (measured on spheres with holes).
pub const COVERED: f64 = 0.999;
/// Number of `f32` values per vertex, scale and estimator.
pub const RECORD: usize = FIELDS.len();

/// Power of world length of each field's unit; the fifth comes from the estimator.
fn length_powers(e: Estimator) -> [i32; RECORD] {
    [-1, -1, -1, -2, e.imp().fifth_field().length_power, 0, 0, 0, 0, 0, 0, 0, 0]
}

/// The mesh's own unit L = 2ᵉ, the power of two nearest its bounding-box diagonal: what records
/// are stored relative to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct Units {
    /// e, with L = 2ᵉ world units.
    pub exp: i32,
}

impl Units {
    /// The unit of a mesh whose bounding-box diagonal is `diag` world units (e = 0 for an empty
    /// or degenerate box).
    pub fn of_diagonal(diag: f64) -> Units {
        let exp = if diag.is_finite() && diag > 0.0 { diag.log2().round().clamp(-1000.0, 1000.0) as i32 } else { 0 };
        Units { exp }
    }

    /// 2ᵏ exactly, for any k in the f64 exponent range (`powi` would lose the subnormal end).
    fn pow2(k: i32) -> f64 {
        let mut x = 1.0f64;
        let (step, n) = if k >= 0 { (2.0f64.powi(64), k) } else { (2.0f64.powi(-64), -k) };
        for _ in 0..n / 64 {
            x *= step;
        }
        x * if k >= 0 { 2.0f64.powi(n % 64) } else { 2.0f64.powi(-(n % 64)) }
    }

    /// The stored record of an estimate of estimator `e` with the ball's reliability
    /// `[cover, other]`.
    pub fn store(&self, e: Estimator, c: &BallCurvature, reliability: [f64; 2]) -> [f32; RECORD] {
        let [cover, other] = reliability;
        self.store_world(
            e,
            &[c.k1, c.k2, c.mean(), c.gauss(), c.h_ball, c.normal.x, c.normal.y, c.normal.z, c.d1.x, c.d1.y, c.d1.z, cover, other],
        )
    }

    /// The stored record of a world-unit record of estimator `e`.
    pub fn store_world(&self, e: Estimator, world: &[f64; RECORD]) -> [f32; RECORD] {
        let p = length_powers(e);
        std::array::from_fn(|k| (world[k] * Units::pow2(-p[k] * self.exp)) as f32)
    }

    /// A stored record of estimator `e` back in world units, exactly.
    pub fn world(&self, e: Estimator, rec: &[f32]) -> [f64; RECORD] {
        let p = length_powers(e);
        std::array::from_fn(|k| rec[k] as f64 * Units::pow2(p[k] * self.exp))
    }

    /// The same as `f32`: the bits of a direct conversion of the world value, infinite or zero
    /// where it leaves the `f32` range (see [`Units::needs_double`]).
    pub fn world_f32(&self, e: Estimator, rec: &[f32]) -> [f32; RECORD] {
        if self.exp == 0 {
            return std::array::from_fn(|k| rec[k]);
        }
        self.world(e, rec).map(|x| x as f32)
    }

    /// Whether world values can leave the normal `f32` range: stored curvatures are within
    /// about 10⁷ of 1 (k·L ≤ L/h), Gaussian curvatures within 10¹⁴, so `float` output is exact
    /// for |e| ≤ 20 (L between 10⁻⁶ and 10⁶) and `double` is written beyond.
    pub fn needs_double(&self) -> bool {
        self.exp.abs() > 20
    }
}

/// Output property names of every slot, scale major (slot = scale × estimators + estimator).
pub fn property_names(n_scales: usize, estimators: &[Estimator]) -> Vec<String> {
    let mut out = Vec::with_capacity(n_scales * estimators.len() * RECORD);
    for s in 0..n_scales {
        for &e in estimators {
            out.extend(record_names(e, s));
        }
    }
    out
}

/// The property names of estimator `e`'s record at scale `s`.
pub fn record_names(e: Estimator, s: usize) -> Vec<String> {
    field_names(e).map(|f| format!("{}_{f}_r{s}", e.name())).collect()
}

/// The names of a record's fields for estimator `e` (its own fifth one).
fn field_names(e: Estimator) -> impl Iterator<Item = &'static str> {
    FIELDS.iter().map(move |&f| if f == "H*" { e.imp().fifth_field().name } else { f })
}

/// The columns of the automatic scale ([`crate::auto`]), per estimator: the record at the radius
/// chosen for the vertex, `<est>_<field>_auto`, then that radius, `<est>_radius_auto`.
pub fn auto_names(estimators: &[Estimator]) -> Vec<String> {
    estimators.iter().flat_map(|&e| field_names(e).chain(["radius"]).map(move |f| format!("{}_{f}_auto", e.name()))).collect()
}

/// Every output property name of a run: the records at each scale, then with `auto` the
/// automatic scale's.
pub fn output_names(n_scales: usize, estimators: &[Estimator], auto: bool) -> Vec<String> {
    let mut names = property_names(n_scales, estimators);
    if auto {
        names.extend(auto_names(estimators));
    }
    names
}

/// One scale as a result file's header records it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleHeader {
    /// Kernel radius, world units.
    pub radius_world: f64,
    /// Grid step, world units.
    pub h_world: f64,
    /// Radius the estimator used, grid units (r/h, or r_eff for fft).
    pub radius_used_vox: f64,
}

/// What the header comments of a result file record.
#[derive(Clone, Debug, PartialEq)]
pub struct ResultHeader {
    /// Estimators, in slot order.
    pub estimators: Vec<Estimator>,
    /// The moment integrator.
    pub integrator: Integrator,
    /// Grid steps per radius.
    pub voxels_per_radius: f64,
    /// Each scale.
    pub scales: Vec<ScaleHeader>,
    /// For the feature output: the threshold τ.
    pub features: Option<f64>,
}

const PROPERTIES: &str = "properties <ball|ballrobust|ballsurface|sphere|spheretri|patch|curve>_<field>_r<scale>: k1>=k2 principal curvatures (convex positive), H=(k1+k2)/2, K=k1*k2, Hball eq.28, Hsphere from the sphere area, Hbary from the patch or curve barycenter, or offset (ballrobust, ballsurface: the vertex's distance outside the surface), nx ny nz outward normal, d1x d1y d1z direction of k1 (d2 = n x d1); NaN = no value";

impl ResultHeader {
    /// The header comment lines.
    pub fn comments(&self) -> Vec<String> {
        let names = self.estimators.iter().map(|e| e.name()).collect::<Vec<_>>().join(",");
        let mut c = vec![
            format!(
                "iicurv {} integral-invariant curvature, estimators {names}, integrator {}",
                env!("CARGO_PKG_VERSION"),
                self.integrator.name()
            ),
            PROPERTIES.to_owned(),
        ];
        if let Some(tau) = self.features {
            c[1] = format!(
                "properties feature_r<scale>: +1 ridge, -1 ravine, 0 neither, NaN no value, from {} k1>=k2: ridge if r*(k1-max(k2,0)) >= tau and >= r*(min(k1,0)-k2), ravine likewise; strength_r<scale>: the larger of the two (ravine negative); developable_r<scale>: 1 if |k2| <= {}*|k1| and r*|k1-k2| >= {}; ridge_persistence, ravine_persistence: number of scales; tau {tau}",
                self.estimators[0].name(),
                crate::curves::DEVELOPABLE,
                crate::curves::UMBILIC
            );
        }
        for (s, sc) in self.scales.iter().enumerate() {
            c.push(format!(
                "scale {s} radius {} h {} voxels_per_radius {} radius_used_vox {}",
                sc.radius_world, sc.h_world, self.voxels_per_radius, sc.radius_used_vox
            ));
        }
        c
    }

    /// The scales (index, radius in world units) recorded in header `comments`.
    pub fn parse_scales(comments: &[String]) -> Vec<(usize, f64)> {
        comments
            .iter()
            .filter_map(|c| {
                let w: Vec<&str> = c.split_whitespace().collect();
                (w.len() >= 4 && w[0] == "scale" && w[2] == "radius").then(|| Some((w[1].parse().ok()?, w[3].parse().ok()?))).flatten()
            })
            .collect()
    }
}

/// A result file read back at one scale.
pub struct ResultField {
    /// The mesh of the result file.
    pub mesh: crate::mesh::Mesh,
    /// One slot: the records of [`ResultField::estimator`] at the scale.
    pub store: super::ResultStore,
    /// The scale's radius, world units.
    pub radius_world: f64,
    /// The estimator whose records were read.
    pub estimator: Estimator,
}

/// Why a result file could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum ResultError {
    /// The file is not readable as a mesh.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The header records no scale of the radius asked for.
    #[error("{path}: no scale of radius {want} in the header (it has {have:?}); pass one of those to --radius")]
    NoScale {
        /// The file.
        path: std::path::PathBuf,
        /// The radius asked for, world units.
        want: f64,
        /// The radii the header records.
        have: Vec<f64>,
    },
    /// No estimator's full record is there at that scale.
    #[error("{path}: no curvature records (k1, k2, normal, d1) at scale {scale}: write it with `iicurv curvature`")]
    NoRecords {
        /// The file.
        path: std::path::PathBuf,
        /// The scale index.
        scale: usize,
    },
}

/// The prefix `--scalar-prefix` puts before every field name: CloudCompare loads a PLY vertex
/// property whose name starts with it as a scalar field (shown without it), without asking.
/// Readers of results accept names with or without it.
pub const SCALAR_PREFIX: &str = "scalar_";

/// The vertex properties of a result file, and their field names without [`SCALAR_PREFIX`].
pub fn result_names(path: &Path) -> Result<(Vec<crate::mesh::ply_props::VertexProperty>, Vec<String>), MeshError> {
    let (_, _, props) = crate::mesh::ply_props::vertex_properties(path)?;
    let names = props.iter().map(|p| p.name.strip_prefix(SCALAR_PREFIX).unwrap_or(&p.name).to_owned()).collect();
    Ok((props, names))
}

/// The names under which `names` are stored among a result's vertex properties `props`: each
/// its own, or [`SCALAR_PREFIX`] and it; `None` when one is under neither.
fn stored_names(props: &[crate::mesh::ply_props::VertexProperty], names: &[String]) -> Option<Vec<String>> {
    let has = |n: &str| props.iter().any(|p| p.name == n);
    names.iter().map(|n| if has(n) { Some(n.clone()) } else { Some(format!("{SCALAR_PREFIX}{n}")).filter(|p| has(p)) }).collect()
}

/// The named fields of a result file whose vertex properties are `props` as columns (see
/// [`crate::mesh::ply_props::read_vertex_columns`]), each found under its name or under
/// [`SCALAR_PREFIX`] and its name; an error names a field under neither.
pub fn result_columns(
    path: &Path,
    props: &[crate::mesh::ply_props::VertexProperty],
    names: &[String],
) -> Result<(Vec<String>, Vec<Vec<f32>>), MeshError> {
    crate::mesh::ply_props::read_vertex_columns(path, &stored_names(props, names).unwrap_or_else(|| names.to_vec()))
}

/// Reads a result PLY written by `iicurv curvature` back as a field: the scale whose header
/// radius is `radius` (`radius_of(diagonal)` in world units), and the first estimator with full
/// records among ballsurface, normalfield, ballrobust, ball, sphere, spheretri, patch, curve. The file is
/// read three times: its header, the mesh, the record's columns (each a decompression, for a
/// compressed one).
pub fn read_result(path: &Path, radius_of: impl FnOnce(f64) -> f64) -> Result<ResultField, ResultError> {
    let (comments, _, props) = crate::mesh::ply_props::vertex_properties(path)?;
    let (mesh, _) = crate::mesh::read_mesh(path)?;
    let want = radius_of(mesh.bbox_diagonal());
    let scales = ResultHeader::parse_scales(&comments);
    let Some(&(s, r)) = scales.iter().find(|(_, r)| (r - want).abs() <= 1e-6 * want) else {
        return Err(ResultError::NoScale { path: path.to_owned(), want, have: scales.iter().map(|x| x.1).collect() });
    };
    for est in [
        Estimator::BallSurface,
        Estimator::NormalField,
        Estimator::BallRobust,
        Estimator::Ball,
        Estimator::Sphere,
        Estimator::SphereTri,
        Estimator::Patch,
        Estimator::Curve,
    ] {
        // The reliability fields are optional (files written before they existed).
        let names = record_names(est, s);
        let Some(mut stored) = stored_names(&props, &names[..11]) else { continue };
        let reliability = stored_names(&props, &names[11..]);
        stored.extend(reliability.iter().flatten().cloned());
        let (_, cols) = crate::mesh::ply_props::read_vertex_columns(path, &stored)?;
        let mut store = super::ResultStore::new(mesh.positions.len(), 1, &[est], Units::of_diagonal(mesh.bbox_diagonal()));
        for v in 0..mesh.positions.len() {
            let at = |k: usize| cols.get(k).map_or(f64::NAN, |c| c[v] as f64);
            store.put_world(v as u32, 0, &std::array::from_fn(at));
        }
        return Ok(ResultField { mesh, store, radius_world: r, estimator: est });
    }
    Err(ResultError::NoRecords { path: path.to_owned(), scale: s })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn stored_records_round_trip_exactly_at_any_scale() {
        let c = BallCurvature { k1: 2.5, k2: -0.75, h_ball: 0.3, normal: DVec3::new(0.0, 0.6, 0.8), d1: DVec3::X };
        let plain = Units { exp: 0 }.store(Estimator::Ball, &c, [1.0, 0.0]);
        for s in [1e-30, 0.37, 1.0, 3.0, 1e30] {
            // The same mesh scaled by s: curvatures by 1/s, K by 1/s².
            let u = Units::of_diagonal(2.0 * s);
            let cs = BallCurvature { k1: c.k1 / s, k2: c.k2 / s, h_ball: c.h_ball / s, ..c };
            let w = u.world(Estimator::Ball, &u.store(Estimator::Ball, &cs, [1.0, 0.0]));
            for k in 0..RECORD {
                let want = [cs.k1, cs.k2, cs.mean(), cs.gauss(), cs.h_ball, 0.0, 0.6, 0.8, 1.0, 0.0, 0.0, 1.0, 0.0][k];
                assert!((w[k] - want).abs() <= 1e-6 * want.abs() && w[k].is_finite(), "scale {s} field {k}: {} vs {want}", w[k]);
            }
            assert_eq!(u.needs_double(), !(1e-6..=1e6).contains(&s), "{s}");
            if !u.needs_double() {
                // Within the f32 range, world values have the bits of a direct conversion.
                let direct = Units { exp: 0 }.store(Estimator::Ball, &cs, [1.0, 0.0]);
                assert_eq!(u.world_f32(Estimator::Ball, &u.store(Estimator::Ball, &cs, [1.0, 0.0])), direct);
            }
        }
        assert_eq!(plain[3], (2.5f64 * -0.75) as f32);
        // The offset of ball-robust is a length: stored divided by L.
        let u = Units { exp: 3 };
        assert_eq!(u.store(Estimator::BallRobust, &c, [1.0, 0.0])[4], (0.3 / 8.0) as f32);
    }

    #[test]
    fn header_scales_parse_back() {
        let h = ResultHeader {
            estimators: vec![Estimator::Ball, Estimator::Patch],
            integrator: Integrator::Columns,
            voxels_per_radius: 16.0,
            scales: vec![
                ScaleHeader { radius_world: 0.125, h_world: 0.125 / 16.0, radius_used_vox: 16.0 },
                ScaleHeader { radius_world: 0.3, h_world: 0.3 / 16.0, radius_used_vox: 16.0 },
            ],
            features: None,
        };
        assert_eq!(ResultHeader::parse_scales(&h.comments()), vec![(0, 0.125), (1, 0.3)]);
        assert_eq!(record_names(Estimator::Patch, 1)[4], "patch_Hbary_r1");
        assert_eq!(property_names(2, &h.estimators).len(), 2 * 2 * RECORD);
    }
}
