//! End-to-end tests, built as one binary: accuracy on analytic shapes, integrator agreement,
//! invariances, the command line, the streaming job (resume after kill -9, shards, locks), and the shared real meshes (skipped loudly when absent).
mod accuracy;
mod auto;
mod cli;
mod curve_quality;
mod curves;
mod features;
mod formats;
mod fuzz;
mod integrators;
mod invariance;
mod noise;
mod normal_field;
mod open_surfaces;
mod real_meshes;
mod reliability;
mod streaming;
mod util;
mod viewers;
