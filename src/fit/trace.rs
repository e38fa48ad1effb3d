//! Stage timings for profiling: with `LLS_TRACE_TIMES` set, the fit prints the seconds of each
//! stage, the process's CPU seconds so far (user + system: their growth over the wall clock is
//! how many cores a stage kept busy) and its minor page faults so far (on a machine that backs
//! its memory lazily, the faults are much of the set-up's cost; `docs/scale.md`).

use std::time::Instant;

/// CPU seconds and minor page faults of this process so far (Linux `/proc/self/stat`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProcessUsage {
    /// CPU seconds spent in user mode.
    pub cpu_user_s: f64,
    /// CPU seconds spent in the kernel on the process's behalf.
    pub cpu_system_s: f64,
    /// Minor page faults (pages mapped without reading from disk).
    pub minor_page_faults: u64,
}

impl ProcessUsage {
    /// This process's usage so far; None where the OS does not say.
    pub fn now() -> Option<Self> {
        // After the command's name: state is field 0, minflt 7, utime 11, stime 12 (clock
        // ticks, 100 per second on Linux).
        let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
        let fields: Vec<&str> = stat.rsplit(')').next()?.split_whitespace().collect();
        let field = |i: usize| fields.get(i)?.parse::<u64>().ok();
        Some(Self {
            cpu_user_s: field(11)? as f64 / 100.0,
            cpu_system_s: field(12)? as f64 / 100.0,
            minor_page_faults: field(7)?,
        })
    }

    /// What was used since `earlier`.
    pub fn since(&self, earlier: &Self) -> Self {
        Self {
            cpu_user_s: self.cpu_user_s - earlier.cpu_user_s,
            cpu_system_s: self.cpu_system_s - earlier.cpu_system_s,
            minor_page_faults: self.minor_page_faults.saturating_sub(earlier.minor_page_faults),
        }
    }
}

/// With `LLS_TRACE_TIMES` set, prints the seconds since `t` (for profiling the stages).
pub fn trace_time(what: &str, t: &Instant) {
    if std::env::var_os("LLS_TRACE_TIMES").is_none() {
        return;
    }
    let u = ProcessUsage::now().unwrap_or_default();
    eprintln!(
        "  [{what}: {:.2} s since stage start; {:.1} CPU s in all; {} minor faults]",
        t.elapsed().as_secs_f64(),
        u.cpu_user_s + u.cpu_system_s,
        u.minor_page_faults
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_grows_with_work_and_memory() {
        let Some(a) = ProcessUsage::now() else {
            return; // not Linux
        };
        // Touch 64 MB of fresh memory (mapped afresh at this size: 16 384 pages of 4 KB, or
        // fewer huge ones), then keep this thread busy for 150 ms.
        let v = vec![1u8; 64 << 20];
        let t = Instant::now();
        let mut x = 1u64;
        while t.elapsed().as_millis() < 150 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let b = ProcessUsage::now().unwrap();
        assert!(v.iter().step_by(4096).all(|&x| x == 1));
        let d = b.since(&a);
        assert!(d.minor_page_faults >= 32, "{d:?}");
        // Ticks of 10 ms: at least 0.1 s of the 0.15 s shows (other tests only add to it).
        assert!(d.cpu_user_s + d.cpu_system_s >= 0.1, "{d:?}");
    }
}
