//! Big vectors filled on every core. A full-resolution fit allocates maps and per-pass state
//! of hundreds of megabytes; the first touch of their pages is much of what they cost (on a
//! machine that backs its memory lazily, `docs/scale.md`), and `vec![v; n]` touches them all
//! on one thread before the parallel work that fills them begins.

use rayon::prelude::*;

/// A vector of `n` copies of `v`, written in parallel (the pages are faulted in by every
/// thread, and written before they are read: no copy-on-write of the zero page).
pub fn filled<T: Copy + Send + Sync>(n: usize, v: T) -> Vec<T> {
    filled_reusing(n, v, Vec::new())
}

/// [`filled`] in the allocation of `reuse` (cleared first; it grows when too small).
pub fn filled_reusing<T: Copy + Send + Sync>(n: usize, v: T, mut reuse: Vec<T>) -> Vec<T> {
    reuse.clear();
    (0..n).into_par_iter().map(|_| v).collect_into_vec(&mut reuse);
    reuse
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_element_is_the_value_and_the_allocation_is_reused() {
        let v = filled(100_003, [1.5f32, -2.0, 0.25]);
        assert_eq!(v.len(), 100_003);
        assert!(v.iter().all(|&x| x == [1.5, -2.0, 0.25]));
        let mut old = filled(5000, 7u32);
        old.truncate(10);
        let ptr = old.as_ptr();
        let again = filled_reusing(4000, 9u32, old);
        assert_eq!((again.len(), again.as_ptr()), (4000, ptr));
        assert!(again.iter().all(|&x| x == 9));
        assert!(filled(0, 1u8).is_empty());
    }
}
