//! Stage timings for profiling: with `LLS_TRACE_TIMES` set, the fit prints the seconds of each
//! stage, the process's CPU seconds so far (user + system: their growth over the wall clock is
//! how many cores a stage kept busy) and its minor page faults so far (on a machine that backs
//! its memory lazily, the faults are much of the set-up's cost; `docs/scale.md`).

use std::time::Instant;

/// With `LLS_TRACE_TIMES` set, prints the seconds since `t` (for profiling the stages).
pub fn trace_time(what: &str, t: &Instant) {
    if std::env::var_os("LLS_TRACE_TIMES").is_none() {
        return;
    }
    // /proc/self/stat after the command's name: state is field 0, minflt 7, utime 11, stime 12
    // (clock ticks, 100 per second on Linux).
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let field = |i: usize| fields.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    eprintln!(
        "  [{what}: {:.2} s since stage start; {:.1} CPU s in all; {} minor faults]",
        t.elapsed().as_secs_f64(),
        (field(11) + field(12)) / 100.0,
        field(7)
    );
}
