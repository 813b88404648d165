//! The mesh readers (PLY, OBJ, OFF, STL, told from the content) on arbitrary bytes: an error or a mesh whose every index is in range, never a
//! panic, an abort or an allocation beyond the file's size.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = iicurv::mesh::read_mesh_bytes(std::path::Path::new("fuzz"), data) {
        let n = m.positions.len();
        assert!(m.triangles.iter().flatten().all(|&v| (v as usize) < n));
        assert!(m.positions.iter().all(|p| p.is_finite()));
    }
});
