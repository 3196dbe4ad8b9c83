//! The meter installed as this test binary's global allocator: it counts what is
//! allocated and freed, and its peak follows the largest live set since a reset.
//!
//! The test harness's own threads allocate and free a few bytes at any time, so every
//! figure is checked to within [`SLACK`] of the buffers the tests hold, which are megabytes.

/// What the harness may allocate or free around a test's buffers, bytes.
const SLACK: usize = 100_000;

#[global_allocator]
static HEAP: ddafs_heap::HeapMeter = ddafs_heap::HeapMeter;

/// The tests share the process's counters: they run one at a time under this lock.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn the_meter_counts_an_allocation_and_its_release() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    assert!(ddafs_heap::is_installed());
    let base = ddafs_heap::reset_peak();
    let v = vec![7u8; 10_000_000];
    let live = ddafs_heap::live_bytes();
    assert!(
        live + SLACK >= base + 10_000_000,
        "{live} after 10 MB on {base}"
    );
    drop(v);
    let after = ddafs_heap::live_bytes();
    assert!(
        after < base + 1_000_000,
        "{after}: the 10 MB were not released"
    );
    let peak = ddafs_heap::peak_above(base).unwrap();
    assert!(
        (10_000_000 - SLACK..10_000_000 + SLACK).contains(&peak),
        "peak {peak} above the baseline"
    );
}

#[test]
fn the_peak_is_the_largest_live_set_and_a_reset_starts_again() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let base = ddafs_heap::reset_peak();
    // Two 4 MB buffers live at once, then one 6 MB buffer alone: the peak is the 8 MB.
    let a = vec![1u8; 4_000_000];
    let b = vec![2u8; 4_000_000];
    drop((a, b));
    let c = vec![3u8; 6_000_000];
    drop(c);
    let peak = ddafs_heap::peak_above(base).unwrap();
    assert!(
        (8_000_000 - SLACK..8_000_000 + SLACK).contains(&peak),
        "peak {peak}: the two 4 MB buffers at once, not the 6 MB one nor all three"
    );
    // Growing by realloc counts the growth once.
    let base = ddafs_heap::reset_peak();
    let mut v: Vec<u8> = vec![0; 1_000_000];
    v.reserve_exact(4_000_000);
    let peak = ddafs_heap::peak_above(base).unwrap();
    assert!(
        (5_000_000 - SLACK..5_000_000 + SLACK).contains(&peak),
        "peak {peak} after growing to 5 MB"
    );
    drop(v);
    let base = ddafs_heap::reset_peak();
    assert_eq!(
        ddafs_heap::peak_above(base),
        Some(ddafs_heap::peak_bytes() - base)
    );
}
