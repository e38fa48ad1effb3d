//! Big blocks of memory kept for reuse instead of handed back to the OS (issue 6; measured in
//! `docs/scale.md`, "Fresh memory is not free").
//!
//! A full-resolution fit allocates and frees a few gigabytes in big blocks: each pass's ring of
//! frames, the accumulators, the maps, the writers' buffers. The system allocator hands every
//! block of more than a few megabytes back to the OS when it is freed and asks for new pages at
//! the next allocation, and each new page costs a page fault and a cleared page — on the
//! virtual machines measured, where the host backs memory lazily and takes freed memory back
//! within seconds, 2–20 µs a page (4–20 CPU seconds over a fit's 840 000 faults). [`Retaining`]
//! (the `lls` binary's global allocator) keeps the blocks it frees and carves later big
//! allocations out of them, so the fit touches fresh pages only up to its peak.
//!
//! Written by hand: the crates that keep freed memory (mimalloc, jemalloc) are C libraries, and
//! the pure-Rust ones manage a fixed arena. Small allocations go to the system allocator as
//! they are; only blocks of [`BIG`] bytes and more are kept, never given back while the process
//! runs (but their pages are, before the maps are written: [`give_back`]).
//!
//! Measured effect (`docs/scale.md`, "Fresh memory is not free"; 3072×2048, 2 passes × 200
//! frames, two pairs alternating with the system allocator): page faults 841 000 → 653 000,
//! system CPU 3.10 / 2.21 → 2.53 / 1.68 s, wall 24.36 / 22.14 → 22.56 / 21.69 s — and peak
//! resident memory **up**, 2.16 → 2.24 GB: a kept block that a bigger request cannot use stays
//! resident beside the new one.
//!
//! Behind the cargo feature `retain` (on by default); `cargo build --no-default-features` builds
//! `lls` on the system allocator. Only the binary uses this module.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;

/// Blocks from this size up are kept when freed.
pub const BIG: usize = 1 << 20;
const PAGE: usize = 4096;
/// Free ranges tracked at most (a fit has a few dozen; a range beyond is dropped, not reused).
const MAX_RANGES: usize = 256;

/// Free address ranges inside kept blocks: (start, length), sorted by start, disjoint, and
/// merged where they touch. No allocation of its own (it lives inside the allocator).
pub struct Ranges {
    free: [(usize, usize); MAX_RANGES],
    n: usize,
}

impl Default for Ranges {
    fn default() -> Self {
        Self::new()
    }
}

impl Ranges {
    /// No free range (`const`, so that the allocator's static can hold it).
    pub const fn new() -> Self {
        Self {
            free: [(0, 0); MAX_RANGES],
            n: 0,
        }
    }

    /// The free ranges, in address order.
    pub fn ranges(&self) -> &[(usize, usize)] {
        &self.free[..self.n]
    }

    /// Takes `len` bytes from the smallest free range that holds them (keeping the big ranges
    /// for big requests); returns their start.
    pub fn take(&mut self, len: usize) -> Option<usize> {
        let (i, &(start, have)) = self
            .ranges()
            .iter()
            .enumerate()
            .filter(|(_, r)| r.1 >= len)
            .min_by_key(|(_, r)| r.1)?;
        if have == len {
            self.free.copy_within(i + 1..self.n, i);
            self.n -= 1;
        } else {
            self.free[i] = (start + len, have - len);
        }
        Some(start)
    }

    /// Gives back `len` bytes at `start`, merged with the free ranges it touches. Returns false
    /// (the range is not kept) when there is no room to track it.
    pub fn put(&mut self, start: usize, len: usize) -> bool {
        let i = self.ranges().partition_point(|r| r.0 < start);
        let prev = i > 0 && self.free[i - 1].0 + self.free[i - 1].1 == start;
        let next = i < self.n && start + len == self.free[i].0;
        match (prev, next) {
            (true, true) => {
                self.free[i - 1].1 += len + self.free[i].1;
                self.free.copy_within(i + 1..self.n, i);
                self.n -= 1;
            }
            (true, false) => self.free[i - 1].1 += len,
            (false, true) => self.free[i] = (start, len + self.free[i].1),
            (false, false) => {
                if self.n == MAX_RANGES {
                    return false;
                }
                self.free.copy_within(i..self.n, i + 1);
                self.free[i] = (start, len);
                self.n += 1;
            }
        }
        true
    }
}

static FREE: Mutex<Ranges> = Mutex::new(Ranges::new());

fn free_ranges() -> std::sync::MutexGuard<'static, Ranges> {
    FREE.lock().unwrap_or_else(|e| e.into_inner())
}

/// The bytes a kept block of `layout` spans (whole pages), or None for what the system
/// allocator keeps handling (small blocks, alignments beyond a page).
fn kept_len(layout: Layout) -> Option<usize> {
    (layout.size() >= BIG && layout.align() <= PAGE).then(|| layout.size().div_ceil(PAGE) * PAGE)
}

/// The global allocator of the `lls` binary: the system allocator, except that freed blocks of
/// [`BIG`] bytes and more are kept and reused (module documentation).
pub struct Retaining;

// SAFETY: small blocks go to `System` unchanged. A kept block is a whole number of pages at a
// page-aligned start, carved from a page-aligned block that `System` allocated and that is never
// returned to it, so it is valid, aligned for any layout `kept_len` accepts, and given to one
// owner at a time (`Ranges` hands out disjoint ranges under the lock).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Retaining {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let Some(len) = kept_len(layout) else {
            return unsafe { System.alloc(layout) };
        };
        if let Some(p) = free_ranges().take(len) {
            return p as *mut u8;
        }
        unsafe { System.alloc(Layout::from_size_align_unchecked(len, PAGE)) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let Some(len) = kept_len(layout) else {
            return unsafe { System.alloc_zeroed(layout) };
        };
        if let Some(p) = free_ranges().take(len) {
            let p = p as *mut u8;
            unsafe { std::ptr::write_bytes(p, 0, layout.size()) };
            return p;
        }
        unsafe { System.alloc_zeroed(Layout::from_size_align_unchecked(len, PAGE)) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        match kept_len(layout) {
            None => unsafe { System.dealloc(ptr, layout) },
            // Not tracked (no room): the range stays allocated, unused.
            Some(len) => {
                free_ranges().put(ptr as usize, len);
            }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY (layout): the caller guarantees `new_size` with `layout.align()` is a layout.
        let new = unsafe { Layout::from_size_align_unchecked(new_size, layout.align()) };
        if kept_len(layout).is_none() && kept_len(new).is_none() {
            return unsafe { System.realloc(ptr, layout, new_size) };
        }
        let p = unsafe { self.alloc(new) };
        if !p.is_null() {
            unsafe { std::ptr::copy_nonoverlapping(ptr, p, layout.size().min(new_size)) };
            unsafe { self.dealloc(ptr, layout) };
        }
        p
    }
}

/// Hands the pages of the kept free ranges back to the OS; the ranges stay reserved, and a
/// later allocation in them takes fresh pages. Called before the maps are written: the kernel's
/// page cache for the files then takes the pages just freed, which the machine still backs,
/// instead of fresh ones (kept, those pages made writing the maps of a full-resolution fit
/// twice as slow on the machines measured).
pub fn give_back() {
    #[cfg(target_os = "linux")]
    {
        let r = free_ranges();
        for &(start, len) in r.ranges() {
            // SAFETY: a free range is page-aligned memory of kept blocks that nothing owns; the
            // advice drops its pages (reading it again gives zeros), which no owner can notice.
            #[allow(unsafe_code)]
            unsafe {
                madvise(start as *mut std::ffi::c_void, len, MADV_DONTNEED)
            };
        }
    }
}

#[cfg(target_os = "linux")]
const MADV_DONTNEED: i32 = 4;

#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
unsafe extern "C" {
    fn madvise(addr: *mut std::ffi::c_void, len: usize, advice: i32) -> i32;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_carved_best_fit_and_merged_when_given_back() {
        let mut r = Ranges::new();
        assert_eq!(r.take(10), None);
        assert!(r.put(1000, 100));
        assert!(r.put(5000, 30));
        // The smallest range that holds the request.
        assert_eq!(r.take(20), Some(5000));
        assert_eq!(r.ranges(), &[(1000, 100), (5020, 10)]);
        assert_eq!(r.take(100), Some(1000));
        assert_eq!(r.ranges(), &[(5020, 10)]);
        // Given back: merged with the ranges it touches, before, after and on both sides.
        assert!(r.put(1050, 50));
        assert!(r.put(1000, 50));
        assert_eq!(r.ranges(), &[(1000, 100), (5020, 10)]);
        assert!(r.put(5000, 20));
        assert_eq!(r.ranges(), &[(1000, 100), (5000, 30)]);
        assert!(r.put(1100, 3900));
        assert_eq!(r.ranges(), &[(1000, 4030)]);
        assert_eq!(r.take(4030), Some(1000));
        assert!(r.ranges().is_empty());
    }

    #[test]
    fn ranges_beyond_the_table_are_dropped_not_corrupted() {
        let mut r = Ranges::new();
        for k in 0..MAX_RANGES {
            assert!(r.put(k * 100, 10));
        }
        assert!(!r.put(MAX_RANGES * 100, 10));
        assert_eq!(r.ranges().len(), MAX_RANGES);
        // A range touching a tracked one still merges.
        assert!(r.put(10, 5));
        assert_eq!(r.ranges()[0], (0, 15));
        assert!(r.ranges().windows(2).all(|w| w[0].0 + w[0].1 < w[1].0));
    }

    #[test]
    fn kept_blocks_are_whole_pages_and_small_ones_are_not_kept() {
        let l = |size, align| Layout::from_size_align(size, align).unwrap();
        assert_eq!(kept_len(l(BIG - 1, 8)), None);
        assert_eq!(kept_len(l(BIG, 8)), Some(BIG));
        assert_eq!(kept_len(l(BIG + 1, 4)), Some(BIG + PAGE));
        assert_eq!(kept_len(l(BIG, 2 * PAGE)), None);
    }

    /// Through the allocator itself: a freed big block serves the next request of its size
    /// (zeroed when asked, also after its pages were handed back), and its contents move with
    /// a reallocation.
    #[allow(unsafe_code)]
    #[test]
    fn the_allocator_reuses_a_freed_block() {
        let a = Retaining;
        let layout = Layout::from_size_align(3 * BIG + 17, 8).unwrap();
        // SAFETY: the layouts are valid and non-zero; every block is freed once with its layout.
        unsafe {
            let p = a.alloc(layout);
            assert!(!p.is_null() && (p as usize).is_multiple_of(PAGE));
            std::ptr::write_bytes(p, 0xAB, layout.size());
            a.dealloc(p, layout);
            // Its pages handed back, the block is still there to take (fresh pages).
            give_back();
            let q = a.alloc_zeroed(layout);
            assert!(!q.is_null());
            assert!(std::slice::from_raw_parts(q, layout.size()).iter().all(|&b| b == 0));
            *q.add(5) = 7;
            let r = a.realloc(q, layout, 5 * BIG);
            assert_eq!(*r.add(5), 7);
            let r = a.realloc(r, Layout::from_size_align(5 * BIG, 8).unwrap(), 100);
            assert_eq!(*r.add(5), 7);
            a.dealloc(r, Layout::from_size_align(100, 8).unwrap());
        }
    }
}
