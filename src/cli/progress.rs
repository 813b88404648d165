//! Progress reporting: indicatif bars per stage on a terminal, one JSON object per line with
//! `--progress json` (stage, done, total, unit, elapsed_s, eta_s), or nothing.

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ProgressMode {
    /// Bars when stderr is a terminal, else nothing.
    Auto,
    Bar,
    Json,
    None,
}

struct Stage {
    start: Instant,
    /// `done` at the first report (work finished by an earlier run), for the rate.
    first_done: u64,
    bar: Option<ProgressBar>,
}

pub struct Reporter {
    mode: ProgressMode,
    start: Instant,
    multi: MultiProgress,
    stages: Mutex<HashMap<String, Stage>>,
}

impl Reporter {
    pub fn new(mode: ProgressMode) -> Reporter {
        let mode = match mode {
            ProgressMode::Auto if std::io::stderr().is_terminal() => ProgressMode::Bar,
            ProgressMode::Auto => ProgressMode::None,
            m => m,
        };
        Reporter { mode, start: Instant::now(), multi: MultiProgress::new(), stages: Mutex::new(HashMap::new()) }
    }

    /// Reports that `done` of `total` `unit`s of `stage` are finished.
    pub fn report(&self, stage: &str, done: u64, total: u64, unit: &str) {
        if self.mode == ProgressMode::None {
            return;
        }
        let mut stages = self.stages.lock().unwrap();
        let st = stages.entry(stage.to_owned()).or_insert_with(|| {
            let bar = (self.mode == ProgressMode::Bar).then(|| {
                let b = self.multi.add(ProgressBar::new(total));
                b.set_style(ProgressStyle::with_template("{prefix:>8} [{bar:40}] {pos}/{len} {msg} {per_sec} eta {eta}").unwrap().progress_chars("=> "));
                b.set_prefix(stage.to_owned());
                b.set_message(unit.to_owned());
                b
            });
            Stage { start: Instant::now(), first_done: done, bar }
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
                let eta = if done >= total { 0.0 } else if rate > 0.0 { (total - done) as f64 / rate } else { f64::NAN };
                let line = serde_json::json!({
                    "stage": stage, "done": done, "total": total, "unit": unit,
                    "elapsed_s": (self.start.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
                    "eta_s": if eta.is_finite() { serde_json::json!((eta * 10.0).round() / 10.0) } else { serde_json::Value::Null },
                });
                let mut e = std::io::stderr().lock();
                let _ = writeln!(e, "{line}");
            }
        }
    }
}
