//! End-to-end tests, built as one binary: accuracy on analytic shapes, integrator agreement,
//! invariances, the command line, and the shared real meshes (skipped loudly when absent).
mod accuracy;
mod cli;
mod integrators;
mod invariance;
mod real_meshes;
mod util;
