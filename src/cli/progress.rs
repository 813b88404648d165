//! The library's [`Progress`] on the terminal: indicatif bars per stage, one JSON object per
//! line with `--progress json` (stage, done, total, unit, elapsed_s, eta_s), or nothing.
//! Writes to a closed stderr are ignored, never a panic.

use super::args::ProgressMode;
use crate::progress::{Progress, Stage};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::Instant;

struct StageState {
    start: Instant,
    /// `done` at the first report (work finished by an earlier run), for the rate.
    first_done: u64,
    bar: Option<ProgressBar>,
}

/// Progress as `--progress` asks.
pub struct Reporter {
    mode: ProgressMode,
    start: Instant,
    multi: MultiProgress,
    stages: Mutex<HashMap<Stage, StageState>>,
    /// Peak anonymous memory sampled at every report, bytes.
    peak_anon: std::sync::atomic::AtomicU64,
    /// Each stage's first and last report, in the order the stages began.
    times: Mutex<Vec<(Stage, Instant, Instant)>>,
}

impl Reporter {
    /// A reporter in `mode` (`auto`: bars when stderr is a terminal).
    pub fn new(mode: ProgressMode) -> Reporter {
        let mode = match mode {
            ProgressMode::Auto if std::io::stderr().is_terminal() => ProgressMode::Bar,
            ProgressMode::Auto => ProgressMode::None,
            m => m,
        };
        Reporter {
            mode,
            start: Instant::now(),
            multi: MultiProgress::new(),
            stages: Mutex::new(HashMap::new()),
            peak_anon: Default::default(),
            times: Mutex::new(Vec::new()),
        }
    }

    /// Seconds from each stage's first report to its last, in the order the stages began.
    pub fn stage_seconds(&self) -> Vec<(&'static str, f64)> {
        let times = self.times.lock().unwrap_or_else(|e| e.into_inner());
        times.iter().map(|(s, a, b)| (s.name(), (*b - *a).as_secs_f64())).collect()
    }

    /// The peak anonymous memory seen at the reports so far (and now), bytes.
    pub fn peak_anonymous(&self) -> u64 {
        self.peak_anon
            .fetch_max(crate::job::budget::memory_now().1, std::sync::atomic::Ordering::Relaxed)
            .max(crate::job::budget::memory_now().1)
    }
}

impl Progress for Reporter {
    fn report(&self, stage: Stage, done: u64, total: u64) {
        self.peak_anon.fetch_max(crate::job::budget::memory_now().1, std::sync::atomic::Ordering::Relaxed);
        {
            let now = Instant::now();
            let mut times = self.times.lock().unwrap_or_else(|e| e.into_inner());
            match times.iter_mut().find(|t| t.0 == stage) {
                Some(t) => t.2 = now,
                None => times.push((stage, now, now)),
            }
        }
        if self.mode == ProgressMode::None {
            return;
        }
        let (name, unit) = (stage.name(), stage.unit());
        let mut stages = self.stages.lock().unwrap_or_else(|e| e.into_inner());
        let st = stages.entry(stage).or_insert_with(|| {
            let bar = (self.mode == ProgressMode::Bar).then(|| {
                let b = self.multi.add(ProgressBar::new(total));
                b.set_style(
                    ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} {msg} {per_sec} eta {eta}")
                        .expect("a valid template")
                        .progress_chars("=> "),
                );
                b.set_prefix(name);
                b.set_message(unit);
                b
            });
            StageState { start: Instant::now(), first_done: done, bar }
        });
        let elapsed = st.start.elapsed().as_secs_f64();
        match &st.bar {
            Some(b) => {
                b.set_length(total);
                b.set_position(done);
                if done >= total {
                    b.finish();
                }
            }
            None => {
                let rate = (done - st.first_done.min(done)) as f64 / elapsed.max(1e-9);
                let eta = if done >= total {
                    0.0
                } else if rate > 0.0 {
                    (total - done) as f64 / rate
                } else {
                    f64::NAN
                };
                let line = serde_json::json!({
                    "stage": name, "done": done, "total": total, "unit": unit,
                    "elapsed_s": (self.start.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
                    "eta_s": if eta.is_finite() { serde_json::json!((eta * 10.0).round() / 10.0) } else { serde_json::Value::Null },
                });
                let mut e = std::io::stderr().lock();
                let _ = writeln!(e, "{line}");
            }
        }
    }
}
