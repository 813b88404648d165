//! The allocator's settings for long runs: keep freed memory for reuse.
//!
//! glibc returns freed blocks above its mmap threshold (which adapts up to 32 MiB), and the
//! free top of each heap above its trim threshold, to the system; every tile's buffers
//! allocated again are then faulted in afresh, page by page. On the 655k-vertex ellipsoid of
//! `bench/throughput.rs` at r/h = 8 that was about a tenth of the run (`docs/benchmarks.md`).
//! [`retain_freed_memory`] raises both thresholds, so that large blocks come from the heaps and
//! freed ones are reused. The peak memory is that of the buffers alive at once, as before; the
//! process keeps it until it exits rather than giving it back between tiles. The `iicurv`
//! binary and the benchmarks call it at start; a program using the library may.

/// Raises glibc's mmap and trim thresholds (see the module doc); elsewhere it does nothing.
/// Call it before the threads start.
pub fn retain_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets the allocator's parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
