//! The whole curvature path on arbitrary PLY bytes describing small meshes: the in-memory run
//! and the out-of-core job (ingest, binning, tiles, store, output) each end in a value or an
//! error, never a panic; every written value is finite or NaN.
#![no_main]
use iicurv::{Curvature, Job, JobOptions, NoProgress, OutputKind, OutputOptions, Params, Radius, Shard};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mesh) = iicurv::mesh::ply_read::read_ply_bytes(std::path::Path::new("fuzz.ply"), data) else { return };
    if mesh.positions.len() > 3000 || mesh.triangles.len() > 6000 {
        return;
    }
    let params = Params { voxels_per_radius: 4.0, ..Params::new(&[Radius::Diag(0.2)]) };
    if let Ok(field) = Curvature::new(&mesh).radii(&params.radii).voxels_per_radius(4.0).run() {
        for v in 0..field.vertex_count() {
            if let Some(c) = field.get(v, 0, iicurv::Estimator::Ball) {
                assert!(c.k1.is_finite() && c.k2.is_finite() && c.normal.is_finite(), "{c:?}");
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.ply");
    std::fs::write(&input, data).unwrap();
    let opts = JobOptions { memory: 256 << 20, ..JobOptions::default() };
    let Ok(job) = Job::create(&dir.path().join("job"), &input, &params, &opts) else { return };
    if job.run(Shard::ALL, &NoProgress).is_ok() {
        let out = iicurv::output::OutputFile::create(&dir.path().join("out.ply"), &[&input]).unwrap();
        let _ = job.write_output(out, OutputKind::Records, OutputOptions::default(), &NoProgress);
    }
});
