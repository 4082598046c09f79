//! Software prefetch: a hint that a pass will soon read (or write) a block,
//! so that the misses of a knot's small blocks overlap the work on the knot
//! before it instead of each stalling a load. A prefetch changes no value.
//!
//! On x86-64 each 64-byte line is asked for with `prefetcht0`
//! (`safe_arch`'s safe wrapper); elsewhere the hints are no-ops.

/// Bytes of a cache line.
const LINE_BYTES: usize = 64;

/// Asks for the cache line that holds `x`.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn line<T>(x: &T) {
    safe_arch::prefetch_t0(x);
}

/// No prefetch hint on this target.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn line<T>(_: &T) {}

/// Asks for the cache line that holds the start of `x` (a struct's
/// fields that a pass reads first).
#[inline(always)]
pub(crate) fn prefetch_start<T>(x: &T) {
    line(x);
}

/// Asks for every cache line of `v` (its last line too when `v` does not
/// start on a line). A hint: it changes no value, and is a no-op off
/// x86-64.
#[inline]
pub fn prefetch<T>(v: &[T]) {
    let step = (LINE_BYTES / size_of::<T>().max(1)).max(1);
    for x in v.iter().step_by(step) {
        line(x);
    }
    if let Some(last) = v.last() {
        line(last);
    }
}
