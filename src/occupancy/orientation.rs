//! The mesh's crossing orientation, decided once for the whole mesh: whether its faces point out
//! of the solid (+1) or into it (−1, as `horse.ply`'s do). The one-sided solid reads each
//! crossing's role (a top, the solid below; or a bottom) from it, so a tile must never decide it
//! alone: a mesh whose faces are not consistently oriented would give each tile its own majority,
//! and values that depend on the tiling.
//!
//! The vote: along the columns of a coarse grid over the whole mesh (at most [`COLUMNS`]), each
//! column with an even number of crossings votes +1 for every consecutive pair that enters then
//! leaves going up, −1 for one that leaves then enters. Columns with an odd number (through a
//! hole, or a range map's single sheet) do not vote; where none votes, the faces are taken as
//! they are (+1).

use glam::DVec3;
use rayon::prelude::*;

use super::for_each_crossing;

/// Most columns of the voting grid (about 256 × 256 over a square bounding box).
pub const COLUMNS: f64 = 65536.0;

/// The orientation of `triangles` over `positions` (world units): +1 when the faces point out
/// of the solid they bound (or no column votes), −1 when they point in.
pub fn orientation(positions: &[DVec3], triangles: &[[u32; 3]]) -> i8 {
    let (lo, hi) = triangles
        .iter()
        .flatten()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &v| (lo.min(positions[v as usize]), hi.max(positions[v as usize])));
    let span = hi - lo;
    let cell = (span.x * span.y / COLUMNS).sqrt().max(span.x.max(span.y) / COLUMNS.sqrt());
    if !(cell > 0.0 && cell.is_finite()) {
        return 1;
    }
    // Columns at cell centres, off the bounding box's faces (CAD faces often lie on them).
    let nx = (span.x / cell).floor() as i64 + 1;
    let to = |p: DVec3| DVec3::new((p.x - lo.x) / cell - 0.5, (p.y - lo.y) / cell - 0.5, p.z);
    let mut hits: Vec<(i64, f64, i8)> = triangles
        .par_chunks(1 << 16)
        .flat_map_iter(|chunk| {
            let mut out = Vec::new();
            for t in chunk {
                let [a, b, c] = t.map(|v| to(positions[v as usize]));
                for_each_crossing(a, b, c, |i, j, z, d| out.push((j * nx + i, z, d)));
            }
            out
        })
        .collect();
    hits.par_sort_unstable_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(x.2.cmp(&y.2)));
    let votes: i64 = hits
        .chunk_by(|x, y| x.0 == y.0)
        .filter(|col| col.len() % 2 == 0)
        .flat_map(|col| col.chunks_exact(2))
        .map(|pair| match (pair[0].2, pair[1].2) {
            (1, -1) => 1,
            (-1, 1) => -1,
            _ => 0,
        })
        .sum();
    if votes >= 0 { 1 } else { -1 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::shapes::icosphere;

    #[test]
    fn outward_inward_and_mixed_faces() {
        let m = icosphere(1.0, 3);
        assert_eq!(orientation(&m.positions, &m.triangles), 1);
        let inward: Vec<[u32; 3]> = m.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert_eq!(orientation(&m.positions, &inward), -1);
        // A third of the faces flipped: the majority decides.
        let mixed: Vec<[u32; 3]> = m.triangles.iter().enumerate().map(|(k, &t)| if k % 3 == 0 { [t[0], t[2], t[1]] } else { t }).collect();
        assert_eq!(orientation(&m.positions, &mixed), 1);
        // An open sheet facing down (no column crosses twice): taken as it is.
        let sheet = [DVec3::ZERO, DVec3::X, DVec3::Y];
        assert_eq!(orientation(&sheet, &[[0, 2, 1]]), 1);
    }
}
