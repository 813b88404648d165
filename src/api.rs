//! The typed entry point for library users: principal curvatures of an in-memory mesh at
//! several scales ([`Curvature`]), returned as a [`CurvatureField`] of typed per-vertex records
//! ([`VertexCurvature`]). For meshes too big for memory, use [`crate::Job`] instead: the same
//! computation, streamed through a job directory.

use crate::auto::AutoScale;
use crate::error::{Error, with_threads};
use crate::estimate::Estimator;
use crate::integrate::Integrator;
use crate::job::params::{self, ParamError, Params, Radius};
use crate::job::{self, JobConfig, ScaleReport};
use crate::mesh::Mesh;
use crate::mesh::topology::Topology;
use crate::progress::{NoProgress, Progress, Stage};
use crate::store::{RECORD, Records, ResultStore};
use glam::DVec3;

/// A curvature computation on an in-memory mesh, configured by its setters (each documents its
/// default) and run by [`Curvature::run`].
///
/// ```
/// use iicurv::mesh::shapes::Shape;
/// use iicurv::{Curvature, Estimator, Radius};
///
/// let sphere = Shape::Sphere { radius: 2.0 }.mesh(0.1);
/// let field = Curvature::new(&sphere)
///     .radii(&[Radius::World(0.5), Radius::Diag(0.1)])
///     .estimators(&[Estimator::Ball, Estimator::Sphere])
///     .run()?;
/// // Convex is positive: a sphere of radius 2 has k1 = k2 = 1/2 everywhere.
/// let c = field.get(0, 0, Estimator::Ball).expect("every vertex has a value");
/// assert!((c.k1 - 0.5).abs() < 0.02 && (c.k2 - 0.5).abs() < 0.02);
/// assert!(c.normal.dot(sphere.positions[0].normalize()) > 0.99, "normals point out");
/// assert_eq!(field.scales().len(), 2);
/// # Ok::<(), iicurv::Error>(())
/// ```
pub struct Curvature<'m> {
    mesh: &'m Mesh,
    params: Params,
    threads: Option<usize>,
    estimators_given: bool,
}

impl<'m> Curvature<'m> {
    /// A computation on `mesh` with the defaults: no radius yet (give one with
    /// [`Curvature::radii`]), the `ball` estimator, r/h = 16, the columns integrator, all cores.
    pub fn new(mesh: &'m Mesh) -> Curvature<'m> {
        Curvature { mesh, params: Params::new(&[]), threads: None, estimators_given: false }
    }

    /// The kernel radii (the scales), world units or fractions of the bounding-box diagonal.
    /// Larger radii see coarser features and average more noise.
    pub fn radii(mut self, radii: &[Radius]) -> Self {
        self.params.radii = radii.to_vec();
        self
    }

    /// The automatic scale (`--radius auto` is the range [`params::AUTO_RANGE`]): the radii become
    /// the ladder from `from` to `to` √2 apart (both world units or both shares of the
    /// diagonal), and [`CurvatureField::get_auto`] gives each vertex's record at the radius
    /// chosen from the data ([`crate::auto`]). It reads the noise from the vertices' offsets,
    /// so the estimators must include `ball-surface` or `ball-robust`; unless
    /// [`Curvature::estimators`] names them, it is `ball-surface`.
    pub fn radius_range(mut self, from: Radius, to: Radius) -> Result<Self, Error> {
        self.params.radii = params::ladder(from, to).map_err(ParamError::Invalid)?;
        self.params.auto = true;
        if !self.estimators_given {
            self.params.estimators = vec![Estimator::BallSurface];
        }
        Ok(self)
    }

    /// The estimators, each evaluated at every radius (default: `ball`; with
    /// [`Curvature::radius_range`], `ball-surface`). See [`crate::estimate`] for what each one
    /// reads and where it is accurate.
    pub fn estimators(mut self, estimators: &[Estimator]) -> Self {
        self.params.estimators = estimators.to_vec();
        self.estimators_given = true;
        self
    }

    /// Grid steps per radius, h = r/N (default 16): larger is more accurate and slower, the
    /// cost growing as N² with the columns integrator.
    pub fn voxels_per_radius(mut self, n: f64) -> Self {
        self.params.voxels_per_radius = n;
        self
    }

    /// The moment integrator (default: columns).
    pub fn integrator(mut self, integrator: Integrator) -> Self {
        self.params.integrator = integrator;
        self
    }

    /// Worker threads (default: all cores). Results do not depend on it.
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = Some(threads);
        self
    }

    /// The parameters as configured.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Runs the computation.
    pub fn run(&self) -> Result<CurvatureField, Error> {
        self.run_with(&NoProgress)
    }

    /// Runs the computation, reporting finished tiles to `progress` ([`Stage::Tiles`]).
    pub fn run_with(&self, progress: &dyn Progress) -> Result<CurvatureField, Error> {
        let cfg = self.params.resolve(self.mesh.bbox_diagonal(), JobConfig::DEFAULT_TILE_COLS)?;
        if cfg.integrator == Integrator::Fft {
            let t = Topology::of(&self.mesh.triangles, self.mesh.positions.len(), usize::MAX);
            if !t.closed() {
                return Err(ParamError::Invalid(format!(
                    "the FFT integrator reads the solid by even-odd parity, which needs a closed surface; this one has {} boundary edges in {} loops (use the columns integrator)",
                    t.boundary_edges, t.boundary_loops
                ))
                .into());
            }
        }
        let (store, scales) = with_threads(self.threads, || {
            job::run(self.mesh, &cfg, &|_, done, total| progress.report(Stage::Tiles, done as u64, total as u64))
        })?;
        let auto = self.params.auto.then(|| {
            let view = self.mesh.view();
            AutoScale::new(
                &store,
                &cfg.radii_world,
                view.area() / view.referenced().iter().filter(|&&u| u).count().max(1) as f64,
                view.positions,
            )
        });
        Ok(CurvatureField { store, scales, auto })
    }
}

/// The curvature of one vertex at one scale by one estimator, world units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexCurvature {
    /// The larger principal curvature (convex is positive: a sphere of radius R has 1/R).
    pub k1: f64,
    /// The smaller principal curvature.
    pub k2: f64,
    /// Mean curvature (k1 + k2)/2.
    pub mean: f64,
    /// Gaussian curvature k1·k2.
    pub gauss: f64,
    /// The estimator's fifth field: H from the ball volume (`ball`, eq. 28), the sphere area,
    /// or the patch or curve barycenter; for `ball-robust` the vertex's offset outside the
    /// surface seen at this scale (world units).
    pub fifth: f64,
    /// Outward unit normal.
    pub normal: DVec3,
    /// Unit direction of k1.
    pub d1: DVec3,
    /// The share of the ball's disc where the surface through the vertex was found or the solid
    /// is known: 1 on a closed surface, less near holes and open rims (NaN: not measured).
    pub cover: f64,
    /// The share of the inner disc (radius r/2) where another sheet crossed the ball: at 0.5 or
    /// more it was left out (a thin wall).
    pub other: f64,
}

impl VertexCurvature {
    /// A record's fields (world units); `None` where it has no value.
    fn of(r: [f64; RECORD]) -> Option<VertexCurvature> {
        (!r[0].is_nan()).then(|| VertexCurvature {
            k1: r[0],
            k2: r[1],
            mean: r[2],
            gauss: r[3],
            fifth: r[4],
            normal: DVec3::new(r[5], r[6], r[7]),
            d1: DVec3::new(r[8], r[9], r[10]),
            cover: r[11],
            other: r[12],
        })
    }

    /// Unit direction of k2, completing (d1, d2, n) to a right-handed frame.
    pub fn d2(&self) -> DVec3 {
        self.normal.cross(self.d1)
    }
}

/// The result of a [`Curvature`] run: a record per vertex, scale and estimator.
pub struct CurvatureField {
    store: ResultStore,
    scales: Vec<ScaleReport>,
    auto: Option<AutoScale>,
}

impl CurvatureField {
    /// Number of vertices (as in the mesh).
    pub fn vertex_count(&self) -> usize {
        self.store.len()
    }

    /// Each scale as run: radius and grid step in world units, tiles, vertices without a value.
    pub fn scales(&self) -> &[ScaleReport] {
        &self.scales
    }

    /// The estimators, in the order given.
    pub fn estimators(&self) -> &[Estimator] {
        self.store.estimators()
    }

    /// The curvature of `vertex` at scale index `scale` by `estimator`; `None` where there is
    /// no value (an unreferenced vertex, a degenerate neighbourhood) or the estimator was not
    /// run.
    pub fn get(&self, vertex: usize, scale: usize, estimator: Estimator) -> Option<VertexCurvature> {
        let e = self.estimators().iter().position(|&x| x == estimator)?;
        if scale >= self.scales.len() || vertex >= self.vertex_count() {
            return None;
        }
        VertexCurvature::of(self.store.record_f64(vertex, scale * self.estimators().len() + e))
    }

    /// With [`Curvature::radius_range`]: the curvature of `vertex` by `estimator` at the radius
    /// chosen for it from the data (k1 and k2 extrapolated to r → 0 from it and the radius below
    /// where that has the less error: [`crate::auto`]), and that radius (world units); `None`
    /// without a range, or as for [`CurvatureField::get`].
    pub fn get_auto(&self, vertex: usize, estimator: Estimator) -> Option<(VertexCurvature, f64)> {
        let auto = self.auto.as_ref()?;
        let e = self.estimators().iter().position(|&x| x == estimator)?;
        if vertex >= self.vertex_count() {
            return None;
        }
        let (r, radius) = auto.record(&self.store, vertex, e)?;
        Some((VertexCurvature::of(r)?, radius))
    }

    /// The records as a store (for writers, features and curves).
    pub fn records(&self) -> &ResultStore {
        &self.store
    }
}
