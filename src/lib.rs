//! iicurv: principal curvatures, directions and principal curves of large, noisy triangle
//! meshes from integral invariants (Pottmann et al., "Principal curvatures from the integral
//! invariant viewpoint"), at several scales at once.
//!
//! Two entry points:
//! - [`Curvature`]: a mesh in memory, a builder, a [`CurvatureField`] of typed records;
//! - [`Job`]: the out-of-core job for scans of any size: a resumable, shardable job directory
//!   that streams the mesh and the results through memory-mapped files (what `iicurv
//!   curvature` runs).
//!
//! ```
//! use iicurv::mesh::shapes::Shape;
//! use iicurv::output::{ply, OutputFile};
//! use iicurv::{Job, JobOptions, NoProgress, OutputKind, OutputOptions, Params, Radius, Shard};
//!
//! let dir = tempfile::tempdir()?;
//! let input = dir.path().join("torus.ply");
//! let torus = Shape::Torus { major: 1.0, minor: 0.3 }.mesh(0.05);
//! iicurv::output::write_atomic(&input, |w| ply::write_mesh(w, torus.polygon_mesh(), false))?;
//!
//! let params = Params::new(&[Radius::Diag(0.03)]);
//! let job = Job::create(&dir.path().join("job"), &input, &params, &JobOptions::default())?;
//! let run = job.run(Shard::ALL, &NoProgress)?;
//! assert!(run.complete);
//! let out = OutputFile::create(&dir.path().join("out.ply"), &[&input])?;
//! let summary = job.write_output(out, OutputKind::Records, OutputOptions::default(), &NoProgress)?;
//! assert_eq!(summary.nan, vec![0]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The modules follow the pipeline: [`mesh`] (reading meshes, generated test shapes) →
//! [`brick`] (grid frame, tile plan, binning) → [`occupancy`] (exact per-column z-crossings of
//! the solid) → [`integrate`] (ball and sphere moments: exact-in-z columns, FFT, sphere
//! triangulation, exact triangle clipping, brute-force reference) → [`estimate`] (one type per
//! estimator: covariance, eigenvectors, the inversions of Thms 3–6 and eqs. 27/28) → [`store`]
//! (per-vertex records and their schema) → [`features`] (ridges and ravines at scales) →
//! [`curves`] (principal curves) → [`output`] (PLY, CSV and curve writers) → [`job`]
//! (parameters, plan, the tiled run, the job directory). `docs/ARCHITECTURE.md` describes them.
//!
//! Units: world units are those of the mesh; *grid* (voxel) units are world / h. Every public
//! function names which one it takes. Sign convention: convex is positive, normals point out.

#![warn(missing_docs)]
// The numeric kernels index several arrays in lockstep; iterator chains would hide the math.
#![allow(clippy::needless_range_loop)]

pub mod api;
pub mod auto;
pub mod brick;
pub mod curves;
pub mod demo;
pub mod error;
pub mod estimate;
pub mod features;
pub mod integrate;
pub mod job;
pub mod mesh;
pub mod occupancy;
pub mod output;
pub mod progress;
pub mod store;
pub mod temp;

#[cfg(feature = "cli")]
pub mod cli;

pub use api::{Curvature, CurvatureField, VertexCurvature};
pub use error::Error;
pub use estimate::Estimator;
pub use integrate::Integrator;
pub use job::dir::{Job, JobOptions, OutputKind, OutputOptions, OutputSummary, RunOutcome, Shard};
pub use job::params::{Params, Radius};
pub use mesh::{Mesh, read_mesh};
pub use progress::{NoProgress, Progress, Stage};
