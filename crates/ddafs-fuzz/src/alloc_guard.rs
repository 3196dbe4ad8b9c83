//! An allocation guard: a [`GlobalAlloc`] around [`System`] that counts live bytes and, once
//! armed, treats a single allocation above a cap, or live memory above a cap, as a failure
//! of the input being run (a hostile size that reached an allocation), instead of letting
//! the process abort or take the machine's memory.
//!
//! On stable Rust an allocation failure aborts and cannot be caught, so the guard reports
//! from inside the allocator: it disarms itself, asks the engine to save the current input
//! ([`crate::engine::report_fatal`]) and exits the process.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::Relaxed};

/// The guard; installed as the global allocator of every binary linking this crate.
pub struct GuardAlloc;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static MAX_SINGLE: AtomicUsize = AtomicUsize::new(usize::MAX);
static MAX_LIVE: AtomicUsize = AtomicUsize::new(usize::MAX);
static TRIPPED: AtomicBool = AtomicBool::new(false);

/// Arms the guard: from now on an allocation above `single` bytes, or one that takes live
/// memory above `live` bytes, ends the run as a failure.
pub fn arm(single: usize, live: usize) {
    MAX_SINGLE.store(single, Relaxed);
    MAX_LIVE.store(live, Relaxed);
}

/// Disarms the guard.
pub fn disarm() {
    MAX_SINGLE.store(usize::MAX, Relaxed);
    MAX_LIVE.store(usize::MAX, Relaxed);
}

/// Bytes currently allocated through the guard.
pub fn live_bytes() -> usize {
    LIVE.load(Relaxed)
}

fn check(size: usize, growth: usize) {
    let over_single = size > MAX_SINGLE.load(Relaxed);
    let over_live = LIVE.load(Relaxed).saturating_add(growth) > MAX_LIVE.load(Relaxed);
    if (over_single || over_live) && !TRIPPED.swap(true, Relaxed) {
        disarm();
        let what = if over_single {
            format!("a single allocation of {size} bytes")
        } else {
            format!(
                "{} live bytes after an allocation of {size}",
                LIVE.load(Relaxed).saturating_add(growth)
            )
        };
        crate::engine::report_fatal(&format!("allocation guard: {what}"));
    }
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged; the
// bookkeeping around it touches atomics only.
unsafe impl GlobalAlloc for GuardAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        check(layout.size(), layout.size());
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE.fetch_add(layout.size(), Relaxed);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        check(layout.size(), layout.size());
        // SAFETY: forwarded as received.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            LIVE.fetch_add(layout.size(), Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received.
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        check(new_size, new_size.saturating_sub(layout.size()));
        // SAFETY: forwarded as received.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            LIVE.fetch_sub(layout.size(), Relaxed);
            LIVE.fetch_add(new_size, Relaxed);
        }
        p
    }
}
