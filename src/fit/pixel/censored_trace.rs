//! For profiling: with `LLS_TRACE_TIMES` set (`fit::trace`), the fit also prints how many
//! censored fits ([`crate::fit::censored`]) ran so far in the process, how many were kept, and
//! why the others' flanks did not determine the lobe. The censored fit is the largest part of
//! the per-pixel stage on a capture whose highlights clip (issue 25 §0), so where it is rejected
//! says what an earlier exit would save. Counting only: no map depends on it.

use crate::fit::censored::Undetermined;
use crate::fit::flat::PixelFit;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Kept fits, then one count per [`Undetermined`] reason, in its declaration order.
static COUNTS: [AtomicUsize; 9] = [const { AtomicUsize::new(0) }; 9];

/// Counts one censored fit's outcome, and returns it.
pub(super) fn counted(r: Result<PixelFit, Undetermined>) -> Result<PixelFit, Undetermined> {
    let i = match &r {
        Ok(_) => 0,
        Err(e) => 1 + *e as usize,
    };
    COUNTS[i].fetch_add(1, Ordering::Relaxed);
    r
}

/// With `LLS_TRACE_TIMES` set and any censored fit run, prints the counts so far.
pub(super) fn print() {
    if std::env::var_os("LLS_TRACE_TIMES").is_none() {
        return;
    }
    let c: Vec<usize> = COUNTS.iter().map(|a| a.load(Ordering::Relaxed)).collect();
    let run: usize = c.iter().sum();
    if run == 0 {
        return;
    }
    eprintln!(
        "  [censored fits so far: {run} run, {} kept; not determined: scattered {}, outside the pass {}, \
         no lobe {}, α at a table end {}, few flank samples at the flank level {}, few flank frames {}, \
         below the clip level {}, uncertain α {}]",
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]
    );
}
