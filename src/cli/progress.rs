//! Progress bars for the library's progress callbacks (`indicatif`).

use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::sync::Mutex;

/// A bar of `len` frames labelled `msg` (hidden when `quiet`).
pub fn bar(mp: &MultiProgress, len: u64, msg: &str) -> ProgressBar {
    let pb = mp.add(ProgressBar::new(len));
    let style = ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} frames {per_sec} eta {eta}")
        .expect("a valid progress template")
        .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(msg.to_string());
    pb
}

/// A bar per named stage, made when the stage first reports (the demo's several fits).
pub struct StageBars<'a> {
    mp: &'a MultiProgress,
    bars: Mutex<Vec<(String, ProgressBar)>>,
}

impl<'a> StageBars<'a> {
    /// No bars yet.
    pub fn new(mp: &'a MultiProgress) -> Self {
        Self {
            mp,
            bars: Mutex::new(Vec::new()),
        }
    }

    /// `stage` has done `done` of `total` (0: not known yet).
    pub fn update(&self, stage: &str, done: u64, total: u64) {
        let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        let k = match bars.iter().position(|(s, _)| s == stage) {
            Some(k) => k,
            None => {
                bars.push((stage.to_string(), bar(self.mp, total, stage)));
                bars.len() - 1
            }
        };
        let pb = &bars[k].1;
        if total > 0 {
            pb.set_length(total);
        } else {
            pb.set_length(pb.length().unwrap_or(0).max(done));
        }
        pb.set_position(done);
    }

    /// Removes every bar.
    pub fn finish(&self) {
        for (_, pb) in self.bars.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            pb.finish_and_clear();
        }
    }
}
