//! iicurv: principal curvatures, directions and principal curves of large triangle meshes
//! from integral invariants (Pottmann et al., "Principal curvatures from the integral
//! invariant viewpoint").
//!
//! The modules follow the pipeline:
//! [`mesh`] (PLY in and out, generated test shapes) → [`brick`] (tile plan and binning) →
//! [`occupancy`] (exact per-column z-crossings of the solid) → [`integrate`] (ball and sphere
//! moments: exact-in-z columns, FFT, sphere triangulation, exact triangle clipping for the
//! surface patch and curve, brute-force reference) → [`estimate`] (covariance, eigenvectors,
//! curvature from the ball, sphere, patch and curve, Thms 3–6, eqs. 27/28) → [`store`]
//! (per-vertex result records) → [`features`] (ridges and ravines at scales) → [`curves`]
//! (principal curves at a scale) → [`job`] (the tiled run) → [`cli`] (commands).
//!
//! Units: world units are those of the mesh; *grid* (voxel) units are world / h. Every public
//! function names which one it takes. Sign convention: convex is positive, normals point out.

pub mod brick;
pub mod cli;
pub mod curves;
pub mod estimate;
pub mod features;
pub mod integrate;
pub mod job;
pub mod mesh;
pub mod occupancy;
pub mod store;
