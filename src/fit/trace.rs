//! Stage timings for profiling: with `LLS_TRACE_TIMES` set, the fit prints the seconds of each
//! stage and the process's minor page faults so far (on a machine that backs its memory lazily,
//! the faults are much of the set-up's cost; `docs/scale.md`).

use std::time::Instant;

/// With `LLS_TRACE_TIMES` set, prints the seconds since `t` (for profiling the stages).
pub fn trace_time(what: &str, t: &Instant) {
    if std::env::var_os("LLS_TRACE_TIMES").is_some() {
        let minflt = std::fs::read_to_string("/proc/self/stat")
            .ok()
            .and_then(|s| {
                s.rsplit(')')
                    .next()
                    .and_then(|r| r.split_whitespace().nth(7).map(String::from))
            })
            .unwrap_or_default();
        eprintln!(
            "  [{what}: {:.2} s since stage start; {minflt} minor faults]",
            t.elapsed().as_secs_f64()
        );
    }
}
