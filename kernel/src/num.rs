//! Numeric helpers without panic paths.
//!
//! `f64::clamp` asserts `min <= max` (and that neither is NaN): a panic
//! path in every call whose bounds the compiler cannot prove ordered, which
//! the firmware's no-panic check (design §10) refuses. [`clamp`] computes
//! the same value for ordered bounds and never panics.

/// `x` limited to `[lo, hi]`, exactly as `f64::clamp` for `lo <= hi` (a NaN
/// `x` stays NaN). For `lo > hi` it returns `lo` when `x < lo`, else `hi`
/// when `x > hi`, else `x`; it never panics.
#[inline]
pub fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::clamp;

    #[test]
    fn agrees_with_f64_clamp_for_ordered_bounds() {
        for &(x, lo, hi) in &[
            (0.5, 0.0, 1.0),
            (-2.0, -1.0, 1.0),
            (3.0, -1.0, 1.0),
            (-0.0, 0.0, 0.0),
        ] {
            assert_eq!(clamp(x, lo, hi).to_bits(), f64::clamp(x, lo, hi).to_bits());
        }
        assert!(clamp(f64::NAN, 0.0, 1.0).is_nan());
        assert_eq!(clamp(5.0, 1.0, -1.0), -1.0);
    }
}
