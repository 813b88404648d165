//! Progress of long-running calls: each stage reports how much of it is done through a
//! [`Progress`] the caller passes; the binary maps it to indicatif bars or JSON lines, a library
//! user to whatever it likes (any `Fn(Stage, u64, u64) + Sync` closure is one).

/// A stage of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Reading the input into the job directory (unit: records).
    Ingest,
    /// Binning vertices and triangles into tiles (unit: scales).
    Bin,
    /// Evaluating tiles (unit: tiles).
    Tiles,
    /// Writing the output (unit: vertices).
    Output,
    /// Tracing principal curves of family 1 (unit: vertices tried as seeds).
    Curves1,
    /// Tracing principal curves of family 2 (unit: vertices tried as seeds).
    Curves2,
}

impl Stage {
    /// The stage's name in progress lines (`ingest`, `bin`, `tiles`, …).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
            Stage::Bin => "bin",
            Stage::Tiles => "tiles",
            Stage::Output => "output",
            Stage::Curves1 => "curves-1",
            Stage::Curves2 => "curves-2",
        }
    }

    /// What the stage counts.
    pub fn unit(self) -> &'static str {
        match self {
            Stage::Ingest => "records",
            Stage::Bin => "scales",
            Stage::Tiles => "tiles",
            Stage::Output | Stage::Curves1 | Stage::Curves2 => "vertices",
        }
    }
}

/// Receives progress: `done` of `total` units of `stage` are finished (`total` 0: unknown).
/// Called from worker threads.
pub trait Progress: Sync {
    /// Reports progress of `stage`.
    fn report(&self, stage: Stage, done: u64, total: u64);
}

impl<F: Fn(Stage, u64, u64) + Sync> Progress for F {
    fn report(&self, stage: Stage, done: u64, total: u64) {
        self(stage, done, total)
    }
}

/// Progress that goes nowhere.
pub struct NoProgress;

impl Progress for NoProgress {
    fn report(&self, _: Stage, _: u64, _: u64) {}
}
