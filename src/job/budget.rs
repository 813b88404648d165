//! The memory budget: how big a tile may be so that the tiles in flight fit in `--memory`, and
//! the plan that `--plan` prints (grid, tiles, bytes per stage, time) without running.
//!
//! Model of one tile's anonymous memory (columns integrator), fitted to measured peaks in
//! `scripts/scale.sh` (see docs/benchmarks.md): [`BYTES_PER_TRIANGLE`] per triangle binned to it (local
//! mesh, crossings and intervals along three axes), [`BYTES_PER_COLUMN`] per column of its
//! extended rectangle (including the 16-byte single-interval and 32-byte interval-pair copies
//! of each axis' columns),
//! [`BYTES_PER_VERTEX`] per vertex it owns (order, moments, records).
//! Triangle counts per tile are taken as uniform over the xy footprint times
//! [`DENSITY_SAFETY`]. At most [`tiles_in_flight`] tiles are alive at once (a batch of one
//! tile per thread evaluating, the next batch being prepared, one batch in the loader's channel,
//! and the loader's own). Everything else (mesh, bins, store) is memory-mapped from the job
//! directory.

use super::JobConfig;
use crate::integrate::{Integrator, fft};
use glam::DVec3;

/// Anonymous bytes per triangle binned to a tile.
pub const BYTES_PER_TRIANGLE: f64 = 160.0;
/// Anonymous bytes per column of a tile's extended rectangle.
pub const BYTES_PER_COLUMN: f64 = 184.0;
/// Anonymous bytes per vertex a tile owns.
pub const BYTES_PER_VERTEX: f64 = 200.0;
/// Factor over a uniform spread of triangles and vertices across the footprint.
pub const DENSITY_SAFETY: f64 = 2.0;
/// Tiles alive at once with `threads` worker threads.
pub fn tiles_in_flight(threads: usize) -> f64 {
    (3 * threads.max(1) + 1) as f64
}
/// Fixed overhead outside the tiles: code, thread stacks, counting arrays, I/O buffers.
pub const FIXED_BYTES: u64 = 96 << 20;

/// What the budget needs to know about a mesh.
#[derive(Clone, Copy, Debug)]
pub struct MeshSize {
    /// Vertices.
    pub vertices: usize,
    /// Triangles.
    pub triangles: usize,
    /// Bounding box, world units.
    pub bbox: (DVec3, DVec3),
}

/// Estimated anonymous bytes of one tile of `tile_cols` columns with halo `halo` at step `h`.
pub fn tile_bytes(m: &MeshSize, tile_cols: i64, halo: i64, h: f64) -> f64 {
    let ext = m.bbox.1 - m.bbox.0;
    let foot = ((ext.x / h).max(1.0)) * ((ext.y / h).max(1.0));
    let core = (tile_cols as f64).powi(2).min(foot);
    let cols = ((tile_cols + 2 * halo) as f64).powi(2);
    let tris = m.triangles as f64 * (cols / foot).min(1.0) * DENSITY_SAFETY;
    let verts = m.vertices as f64 * (core / foot).min(1.0) * DENSITY_SAFETY;
    BYTES_PER_TRIANGLE * tris.min(m.triangles as f64) + BYTES_PER_COLUMN * cols + BYTES_PER_VERTEX * verts.min(m.vertices as f64)
}

/// The widest tile (at most `max_cols`, at least 8) whose tiles in flight with `threads`
/// threads fit in `budget` at the finest scale `(h, halo)`; `None` when even the narrowest does
/// not fit.
pub fn tile_cols_for(budget: u64, m: &MeshSize, h: f64, halo: i64, max_cols: i64, threads: usize) -> Option<i64> {
    let avail = budget.saturating_sub(FIXED_BYTES) as f64 / tiles_in_flight(threads);
    let mut c = max_cols;
    while c >= 8 {
        if tile_bytes(m, c, halo, h) <= avail {
            return Some(c);
        }
        c = c * 3 / 4;
    }
    None
}

/// Narrowest tile worth running with every thread busy: below it the halo dominates and it is
/// better to keep fewer tiles in flight.
pub const MIN_GOOD_COLS: i64 = 32;

/// Tile width and tiles evaluated at once (the batch, at most `threads`) for `budget`: the
/// full batch while tiles of at least [`MIN_GOOD_COLS`] fit, else smaller batches, down to one
/// tile at a time. `None` when nothing fits.
pub fn plan_tiles(budget: u64, m: &MeshSize, h: f64, halo: i64, max_cols: i64, threads: usize) -> Option<(i64, usize)> {
    let mut best = None;
    for batch in (1..=threads.max(1)).rev() {
        if let Some(c) = tile_cols_for(budget, m, h, halo, max_cols, batch) {
            if c >= MIN_GOOD_COLS.min(max_cols) {
                return Some((c, batch));
            }
            if best.is_none_or(|b: (i64, usize)| c > b.0) {
                best = Some((c, batch));
            }
        }
    }
    best
}

/// [`plan_tiles`] for a job: at its coarsest scale, where a tile of a given width in columns
/// covers the most surface and so holds the most triangles (the halo in columns is the same at
/// every scale), with tiles at most [`JobConfig::DEFAULT_TILE_COLS`] wide.
pub fn plan_job(budget: u64, m: &MeshSize, cfg: &JobConfig, threads: usize) -> Option<(i64, usize)> {
    let r = cfg.radii_world.iter().copied().fold(0.0, f64::max);
    let halo = cfg.voxels_per_radius.ceil() as i64 + 2;
    plan_tiles(budget, m, r / cfg.voxels_per_radius, halo, JobConfig::DEFAULT_TILE_COLS, threads)
}

/// Vertices per second per core at r/h = 16 (columns integrator, `ball`), from the
/// throughput benchmark; the cost grows as (r/h)².
pub const VERTEX_RATE: f64 = 140e3;
/// Column crossings built per second per core (the occupancy), fitted to armadillo at r/h = 16
/// and 32 (`docs/benchmarks.md`).
pub const CROSSING_RATE: f64 = 9.5e6;
/// Voxels per second per core of one 3-D real FFT (half the plain benchmark's forward + inverse).
pub const FFT_RATE: f64 = 1.0e8;

/// Estimated wall time of a job, seconds, for `--plan`: per scale, the balls (each estimator's
/// extra cost in ball evaluations, [`crate::estimate::Estimate::extra_cost`]), the occupancy
/// (two crossings per column over the bounding box's three faces, for the three column axes),
/// and for fft the bricks (11 FFTs of n³ each, over about 60% of the box), on `threads` cores.
pub fn est_seconds(m: &MeshSize, cfg: &JobConfig, threads: usize) -> f64 {
    let n = cfg.voxels_per_radius;
    let extra: f64 = cfg.estimators.iter().map(|e| e.imp().extra_cost()).sum();
    let ext = m.bbox.1 - m.bbox.0;
    let mut core_seconds = 0.0;
    for &r in &cfg.radii_world {
        let h = r / n;
        let balls = m.vertices as f64 * (1.0 + extra);
        core_seconds += match cfg.integrator {
            Integrator::Columns => balls * (n / 16.0).powi(2) / VERTEX_RATE,
            Integrator::Fft => balls / VERTEX_RATE,
        };
        core_seconds += 2.0 * (ext.x * ext.y + ext.y * ext.z + ext.z * ext.x) / (h * h) / CROSSING_RATE;
        if cfg.integrator == Integrator::Fft {
            let size = fft::fft_size(n) as f64;
            let core = (size - 2.0 * (n.ceil() + 3.0)).max(1.0);
            let bricks = 0.6 * [ext.x, ext.y, ext.z].iter().map(|e| (e / h / core).ceil().max(1.0)).product::<f64>();
            core_seconds += bricks * 11.0 * size.powi(3) / FFT_RATE;
        }
    }
    core_seconds / threads.max(1) as f64
}

/// Anonymous bytes of the FFT integrator at radius `radius_vox` (grid units) with `threads`
/// workers: the 10 kernel spectra, the kernel taps (104 bytes each, about 4π(r + 1)³/3 of
/// them) and the real buffer they are transformed from, and per worker a brick's real buffer
/// and two spectra.
pub fn fft_bytes(radius_vox: f64, threads: usize) -> f64 {
    let n = fft::fft_size(radius_vox) as f64;
    let spectrum = n * n * (n / 2.0 + 1.0) * 16.0;
    let taps = 4.0 / 3.0 * std::f64::consts::PI * (radius_vox + 2.0).powi(3) * 104.0;
    10.0 * spectrum + taps + 8.0 * n * n * n + threads.max(1) as f64 * (8.0 * n * n * n + 2.0 * spectrum)
}

/// Budget from the machine: half of `MemAvailable` (Linux), else 4 GiB.
pub fn default_budget() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("MemAvailable:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok()))
        .map_or(4 << 30, |kb| kb * 1024 / 2)
}

/// Parses `512MiB`, `1GiB`, `2G`, `800M`, `1000000` (bytes).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num.trim().parse().map_err(|_| format!("'{s}' is not a size (e.g. 512MiB, 2GiB)"))?;
    let mult: f64 = match unit.to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "kib" => 1024.0,
        "m" | "mb" => 1e6,
        "mib" => 1048576.0,
        "g" | "gb" => 1e9,
        "gib" => 1073741824.0,
        "t" | "tb" => 1e12,
        "tib" => 1099511627776.0,
        _ => return Err(format!("'{s}': unknown unit '{unit}' (use KiB, MiB, GiB or k, M, G)")),
    };
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("size '{s}' must be positive"));
    }
    Ok((v * mult) as u64)
}

/// Peak resident and current anonymous memory of this process, bytes (Linux; 0 elsewhere).
pub fn memory_now() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = |key: &str| {
        status.lines().find(|l| l.starts_with(key)).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok()).unwrap_or(0) * 1024
    };
    (kb("VmHWM:"), kb("RssAnon:"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("1GiB"), Ok(1 << 30));
        assert_eq!(parse_size("512MiB"), Ok(512 << 20));
        assert_eq!(parse_size("2G"), Ok(2_000_000_000));
        assert!(parse_size("x").is_err() && parse_size("3 parsecs").is_err() && parse_size("-1G").is_err());
    }

    #[test]
    fn smaller_budget_gives_narrower_tiles() {
        let m = MeshSize { vertices: 10_000_000, triangles: 20_000_000, bbox: (DVec3::ZERO, DVec3::ONE) };
        let h = 1.0 / 1600.0;
        let big = tile_cols_for(8 << 30, &m, h, 17, 192, 2).unwrap();
        let small = tile_cols_for(600 << 20, &m, h, 17, 192, 2).unwrap();
        assert!(small < big, "{small} vs {big}");
        assert!(tiles_in_flight(2) * tile_bytes(&m, small, 17, h) + FIXED_BYTES as f64 <= (600u64 << 20) as f64);
        assert!(tile_cols_for(600 << 20, &m, h, 17, 192, 8).unwrap() < small, "more threads, more tiles in flight");
        assert_eq!(tile_cols_for(100 << 20, &m, h, 17, 192, 2), None);
        // The budget also sets the tiles in flight: a tight one keeps fewer in flight rather
        // than running tiles narrower than MIN_GOOD_COLS.
        assert_eq!(plan_tiles(8 << 30, &m, h, 17, 192, 2), Some((big, 2)));
        let (c, batch) = plan_tiles(300 << 20, &m, h, 17, 192, 8).unwrap();
        assert!(batch < 8 && c >= MIN_GOOD_COLS, "{c} {batch}");
        assert!(tiles_in_flight(batch) * tile_bytes(&m, c, 17, h) + FIXED_BYTES as f64 <= (300u64 << 20) as f64);
    }
}
