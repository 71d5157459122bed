//! Hints that memory is about to be read. On a large DEM each texel's samples and surface
//! coefficients are a cache miss of their own; asked for together, a batch of them is served
//! in about the time of one.

/// Asks for the cache line holding `value` to be brought near: a hint, which reads nothing
/// and does nothing on targets without one.
#[inline(always)]
pub(crate) fn line_of<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch does not access the memory and cannot fault; the address comes from
    // a reference.
    unsafe {
        use core::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>((value as *const T).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

/// [`line_of`] for a run of values no longer than a cache line, which may straddle two.
#[inline(always)]
pub(crate) fn run<T>(values: &[T]) {
    if let (Some(first), Some(last)) = (values.first(), values.last()) {
        line_of(first);
        line_of(last);
    }
}
