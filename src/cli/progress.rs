//! Progress bars for the library's progress callbacks (`indicatif`): one bar per stage with the
//! total the library reports, a smoothed rate and an ETA only once it means something
//! ([`Rate`]), on a line of at most 80 columns.

use indicatif::style::ProgressTracker;
use indicatif::{MultiProgress, ProgressBar, ProgressState, ProgressStyle};
use std::fmt::Write;
use std::sync::Mutex;
use std::time::Instant;

/// The bar's line: label, bar, count, then [`Rate`]'s text (at most 22 + 24 + 12 + 19 = 77
/// columns).
const TEMPLATE: &str = "{msg:22!} [{bar:20}] {pos:>5}/{len:<5} {rate}";

/// Seconds over which the rate is measured before it is first shown, and the time constant of
/// its smoothing afterwards.
const WINDOW_S: f64 = 1.0;
const SMOOTHING_S: f64 = 5.0;
/// The ETA is shown once this much time has passed and this share of the total is done.
const ETA_AFTER_S: f64 = 3.0;
const ETA_AFTER_SHARE: f64 = 0.02;

/// A count's smoothed rate and remaining time. Counts are taken as monotonic (a smaller count
/// than one seen is ignored); the rate is measured over windows of at least [`WINDOW_S`] and
/// smoothed exponentially, so a burst of frames handed over at once does not read as a rate.
#[derive(Clone, Debug, Default)]
pub struct Rate {
    /// Time and count when the first count was seen.
    first: Option<(f64, u64)>,
    /// Start of the current window (time, count).
    window: (f64, u64),
    /// The largest count seen and when.
    last: (f64, u64),
    per_s: Option<f64>,
}

impl Rate {
    /// Records that `done` items were done at `t_s` seconds (any fixed origin).
    pub fn record(&mut self, t_s: f64, done: u64) {
        let Some(_) = self.first else {
            self.first = Some((t_s, done));
            self.window = (t_s, done);
            self.last = (t_s, done);
            return;
        };
        if done <= self.last.1 {
            return;
        }
        self.last = (t_s, done);
        let dt = t_s - self.window.0;
        if dt < WINDOW_S {
            return;
        }
        let now = (done - self.window.1) as f64 / dt;
        let keep = (-dt / SMOOTHING_S).exp();
        self.per_s = Some(self.per_s.map_or(now, |r| keep * r + (1.0 - keep) * now));
        self.window = (t_s, done);
    }

    /// Items per second, once one window has been measured.
    pub fn per_s(&self) -> Option<f64> {
        self.per_s
    }

    /// Seconds left to `total`, once [`ETA_AFTER_S`] have passed since the first count and
    /// [`ETA_AFTER_SHARE`] of the total is done.
    pub fn eta_s(&self, total: u64) -> Option<f64> {
        let ((t0, d0), (t, done)) = (self.first?, self.last);
        let rate = self.per_s.filter(|&r| r > 0.0)?;
        let started = t - t0 >= ETA_AFTER_S && (done - d0) as f64 >= ETA_AFTER_SHARE * total as f64;
        (started && total > 0).then(|| total.saturating_sub(done) as f64 / rate)
    }

    /// "12.3/s eta 1m05s", "12.3/s", or "" before any rate (at most 19 columns).
    pub fn text(&self, total: u64) -> String {
        let Some(r) = self.per_s() else {
            return String::new();
        };
        let mut s = match r {
            r if r >= 1000.0 => format!("{:.0}k/s", r / 1000.0),
            r if r >= 100.0 => format!("{r:.0}/s"),
            r => format!("{r:.1}/s"),
        };
        if let Some(eta) = self.eta_s(total) {
            let eta = eta.round() as u64;
            let _ = match eta {
                e if e >= 3600 => write!(s, " eta {}h{:02}m", e / 3600, (e / 60) % 60),
                e if e >= 60 => write!(s, " eta {}m{:02}s", e / 60, e % 60),
                e => write!(s, " eta {e}s"),
            };
        }
        s
    }
}

/// [`Rate`] as an `indicatif` template key, fed by the bar's own updates.
#[derive(Clone)]
struct RateKey {
    origin: Instant,
    rate: Rate,
}

impl ProgressTracker for RateKey {
    fn clone_box(&self) -> Box<dyn ProgressTracker> {
        Box::new(self.clone())
    }
    fn tick(&mut self, state: &ProgressState, now: Instant) {
        self.rate.record((now - self.origin).as_secs_f64(), state.pos());
    }
    fn reset(&mut self, _: &ProgressState, now: Instant) {
        *self = RateKey {
            origin: now,
            rate: Rate::default(),
        };
    }
    fn write(&self, state: &ProgressState, w: &mut dyn Write) {
        let _ = w.write_str(&self.rate.text(state.len().unwrap_or(0)));
    }
}

/// A bar of `len` frames labelled `msg`.
pub fn bar(mp: &MultiProgress, len: u64, msg: &str) -> ProgressBar {
    let pb = mp.add(ProgressBar::new(len));
    let key = RateKey {
        origin: Instant::now(),
        rate: Rate::default(),
    };
    let style = ProgressStyle::with_template(TEMPLATE)
        .expect("a valid progress template")
        .with_key("rate", key)
        .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(msg.to_string());
    pb
}

/// Shows `done` of `total` on `pb`: the total is taken when first known, and a count below the
/// one shown is ignored (the bar never goes backwards).
pub fn update(pb: &ProgressBar, done: u64, total: u64) {
    if total > 0 && pb.length() != Some(total) {
        pb.set_length(total);
    }
    if done > pb.position() {
        pb.set_position(done);
    }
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

    /// `stage` has done `done` of `total`; the stage before it is finished when a new one starts.
    pub fn update(&self, stage: &str, done: u64, total: u64) {
        let mut bars = self.bars.lock().unwrap_or_else(|e| e.into_inner());
        let k = match bars.iter().position(|(s, _)| s == stage) {
            Some(k) => k,
            None => {
                for (_, pb) in bars.iter() {
                    pb.finish_and_clear();
                }
                bars.push((stage.to_string(), bar(self.mp, total, stage)));
                bars.len() - 1
            }
        };
        update(&bars[k].1, done, total);
    }

    /// Removes every bar.
    pub fn finish(&self) {
        for (_, pb) in self.bars.lock().unwrap_or_else(|e| e.into_inner()).iter() {
            pb.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steady 10 items/s, reported in bursts of 5 every 0.5 s: no rate in the first window, then
    /// 10/s; no ETA before 3 s; then the remaining time at that rate.
    #[test]
    fn rate_is_smoothed_and_eta_waits() {
        let mut r = Rate::default();
        r.record(0.0, 0);
        assert_eq!(r.per_s(), None);
        assert_eq!(r.text(100), "");
        r.record(0.0001, 5); // a burst at once is not a rate
        assert_eq!(r.per_s(), None);
        r.record(0.5, 5);
        r.record(1.0, 10);
        assert!((r.per_s().unwrap() - 10.0).abs() < 1e-9);
        assert_eq!(r.eta_s(100), None, "no ETA after 1 s");
        for k in 3..=8 {
            r.record(0.5 * k as f64, 5 * k);
        }
        assert!((r.per_s().unwrap() - 10.0).abs() < 1e-9);
        let eta = r.eta_s(100).unwrap();
        assert!((eta - 6.0).abs() < 1e-9, "{eta}");
        assert_eq!(r.text(100), "10.0/s eta 6s");
    }

    /// A smaller count than one seen is ignored; a slowdown moves the rate gradually.
    #[test]
    fn counts_are_monotonic_and_rate_follows_slowly() {
        let mut r = Rate::default();
        r.record(0.0, 0);
        r.record(1.0, 100);
        r.record(1.5, 40);
        assert_eq!(r.last.1, 100);
        r.record(2.0, 110);
        let rate = r.per_s().unwrap();
        assert!(rate < 100.0 && rate > 10.0, "{rate}");
        assert_eq!(r.eta_s(0), None);
    }

    /// The rate's text stays within its 19 columns from 0.1/s to 10⁶/s, ETAs up to days.
    #[test]
    fn rate_text_fits_its_columns() {
        for (per_s, total) in [(0.1, 100_000u64), (3.1383, 1565), (29_075.8, 10_000_000), (1e6, 1)] {
            let mut r = Rate::default();
            r.record(0.0, 0);
            let mut t = 0.0;
            while t < 10.0 {
                t += 1.0;
                r.record(t, (per_s * t).ceil() as u64);
            }
            let text = r.text(total);
            assert!(text.chars().count() <= 19, "{text}");
        }
    }
}
