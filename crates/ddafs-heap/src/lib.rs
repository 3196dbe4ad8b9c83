//! A heap meter: [`HeapMeter`], a [`GlobalAlloc`] around [`System`] that counts the bytes
//! live on the heap and the largest count since the last [`reset_peak`].
//!
//! A binary (the `ddafs` program, the Python extension) installs it with
//! `#[global_allocator] static HEAP: ddafs_heap::HeapMeter = ddafs_heap::HeapMeter;`, and a
//! campaign reads [`peak_bytes`] after each of its rows: the memory a row needed, measured
//! in the process that ran it, rather than read off the operating system's resident set
//! (which only grows, counts the allocator's retained pages and the binary's own code,
//! and cannot be reset between rows). Where the meter is not the global allocator,
//! [`is_installed`] is false and every count reads 0.
//!
//! The bookkeeping is two relaxed atomic operations per allocation, far below the cost of
//! the allocation itself.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};

/// The meter; install it as the global allocator to count.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeapMeter;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static INSTALLED: AtomicBool = AtomicBool::new(false);

/// Whether the meter is the process's global allocator (it has served an allocation).
pub fn is_installed() -> bool {
    INSTALLED.load(Relaxed)
}

/// Bytes live on the heap now (0 if the meter is not installed).
pub fn live_bytes() -> usize {
    LIVE.load(Relaxed)
}

/// The most bytes live at once since the last [`reset_peak`] (or the start).
pub fn peak_bytes() -> usize {
    PEAK.load(Relaxed)
}

/// Starts a new peak from the bytes live now, and returns them.
pub fn reset_peak() -> usize {
    let live = LIVE.load(Relaxed);
    PEAK.store(live, Relaxed);
    live
}

/// The peak above `baseline` (the value [`reset_peak`] returned when the measured work
/// began): the memory that work added at its worst. `None` if the meter is not installed.
pub fn peak_above(baseline: usize) -> Option<usize> {
    is_installed().then(|| peak_bytes().saturating_sub(baseline))
}

fn grew(by: usize) {
    let now = LIVE.fetch_add(by, Relaxed).wrapping_add(by);
    PEAK.fetch_max(now, Relaxed);
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// bookkeeping around it touches atomics only and never allocates.
unsafe impl GlobalAlloc for HeapMeter {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            INSTALLED.store(true, Relaxed);
            grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            INSTALLED.store(true, Relaxed);
            grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: forwarded as received.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                grew(new_size - layout.size());
            } else {
                LIVE.fetch_sub(layout.size() - new_size, Relaxed);
            }
        }
        p
    }
}
