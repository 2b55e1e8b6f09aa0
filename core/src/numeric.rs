//! Comparisons a NaN cannot pass.
//!
//! `f64::max` drops a NaN (`f64::NAN.max(1.0)` is `1.0`), and so does
//! nalgebra's `amax` in every entry but the last: an error measure folded
//! with them reads 0 for a NaN answer, and a check `error < tol` passes it.
//! Every error measure of the project (the tests' included) is folded with
//! these instead.

use nalgebra::{Dim, Matrix, RawStorage};

/// Whether every entry is finite, in one branch-free pass (`x·0` is 0 for a
/// finite `x`, NaN for an infinite or NaN one; four running sums let the
/// compiler use vector instructions): the hot path's check of a matrix it
/// is about to use, several times cheaper than `all(is_finite)`.
pub fn all_finite(values: &[f64]) -> bool {
    let mut acc = [0.0f64; 4];
    let chunks = values.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, x) in acc.iter_mut().zip(c) {
            *a += x * 0.0;
        }
    }
    let tail: f64 = rest.iter().map(|x| x * 0.0).sum();
    (acc[0] + acc[1] + acc[2] + acc[3] + tail) == 0.0
}

/// Whether every entry is within `±limit` (a NaN is not), in one pass
/// without a branch per entry; the hot path's test before it looks for the
/// entry to name.
pub fn all_within(values: &[f64], limit: f64) -> bool {
    // Counts the entries inside (a NaN is not): all are when the count is the length.
    let inside = |x: &f64| usize::from(x.abs() <= limit);
    let mut count = [0usize; 4];
    let chunks = values.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for (n, x) in count.iter_mut().zip(c) {
            *n += inside(x);
        }
    }
    count.iter().sum::<usize>() + rest.iter().map(inside).sum::<usize>() == values.len()
}

/// The larger of `a` and `b`, NaN if either is: `f64::max` for folding
/// error measures (`fold(0.0, nan_max)`, `worst = nan_max(worst, e)`).
pub fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// The worst of non-negative error measures: the largest, 0 for none, NaN
/// if any is NaN.
pub fn worst(errors: impl IntoIterator<Item = f64>) -> f64 {
    errors.into_iter().fold(0.0, nan_max)
}

/// The largest `|aᵢ − bᵢ|`: NaN if an entry of either is NaN, `+∞` if the
/// lengths differ (two answers of different sizes are not close).
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    worst(a.iter().zip(b).map(|(x, y)| (x - y).abs()))
}

/// `Ok` when every `|aᵢ − bᵢ| ≤ tol`; otherwise where and by how much they
/// differ (a NaN or an infinity on either side is never close).
pub fn close(a: &[f64], b: &[f64], tol: f64) -> Result<(), String> {
    if a.len() != b.len() {
        return Err(format!("lengths differ: {} and {}", a.len(), b.len()));
    }
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let d = (x - y).abs();
        // Close only where `d ≤ tol` holds: a NaN difference (∞ − ∞
        // included) compares as `None` and fails.
        let within = matches!(d.partial_cmp(&tol), Some(o) if o.is_le());
        if !within || !x.is_finite() || !y.is_finite() {
            return Err(format!(
                "entry {i}: {x:e} and {y:e} differ by {d:e} (tolerance {tol:e})"
            ));
        }
    }
    Ok(())
}

/// Panics unless `close(a, b, tol)`, with its message and the caller's.
#[macro_export]
macro_rules! assert_close {
    ($a:expr, $b:expr, $tol:expr $(,)?) => {
        if let Err(why) = $crate::numeric::close(
            ::core::convert::AsRef::<[f64]>::as_ref(&$a),
            ::core::convert::AsRef::<[f64]>::as_ref(&$b),
            $tol,
        ) {
            panic!("{} vs {}: {why}", stringify!($a), stringify!($b));
        }
    };
    ($a:expr, $b:expr, $tol:expr, $($msg:tt)+) => {
        if let Err(why) = $crate::numeric::close(
            ::core::convert::AsRef::<[f64]>::as_ref(&$a),
            ::core::convert::AsRef::<[f64]>::as_ref(&$b),
            $tol,
        ) {
            panic!("{}: {why}", format!($($msg)+));
        }
    };
}

/// How far objective `f` is from a `reference` one: `|f − reference|`
/// relative to `|reference|` where that exceeds 1, absolute below it (an
/// optimum near 0 has no meaningful relative gap). NaN if either is.
pub fn objective_gap(f: f64, reference: f64) -> f64 {
    (f - reference).abs() / reference.abs().max(1.0)
}

/// nalgebra's `amax` (the largest absolute entry) that NaN cannot pass.
pub trait NanAmax {
    /// The largest absolute entry, 0 when empty, NaN if any entry is NaN.
    fn nan_amax(&self) -> f64;
}

impl<R: Dim, C: Dim, S: RawStorage<f64, R, C>> NanAmax for Matrix<f64, R, C, S> {
    fn nan_amax(&self) -> f64 {
        worst(self.iter().map(|v| v.abs()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    #[test]
    fn nan_is_the_worst_wherever_it_stands() {
        for at in 0..3 {
            let mut v = [1.0, 2.0, 3.0];
            v[at] = f64::NAN;
            assert!(worst(v).is_nan(), "NaN at {at}");
            assert!(
                DVector::from_row_slice(&v).nan_amax().is_nan(),
                "NaN at {at}"
            );
        }
        // What this replaces: NaN first or in the middle is dropped.
        assert_eq!([f64::NAN, 1.0].into_iter().fold(0.0, f64::max), 1.0);
        assert_eq!(worst([1.0, 3.0, 2.0]), 3.0);
        assert!(nan_max(f64::NAN, 1.0).is_nan() && nan_max(1.0, f64::NAN).is_nan());
        assert_eq!(nan_max(1.0, 2.0), 2.0);
        assert_eq!(worst([]), 0.0);
        assert_eq!(worst([1.0, f64::INFINITY]), f64::INFINITY);
        assert_eq!(DVector::from_row_slice(&[-4.0, 2.0]).nan_amax(), 4.0);
    }

    #[test]
    fn objective_gap_is_relative_above_one_and_absolute_below() {
        assert_eq!(objective_gap(201.0, 200.0), 1.0 / 200.0);
        assert_eq!(objective_gap(-199.0, -200.0), 1.0 / 200.0);
        assert_eq!(objective_gap(0.25, 0.5), 0.25);
        assert!(objective_gap(f64::NAN, 1.0).is_nan() && objective_gap(1.0, f64::NAN).is_nan());
    }

    #[test]
    fn close_fails_on_nan_infinity_and_length() {
        assert!(close(&[1.0, 2.0], &[1.0, 2.0 + 1e-12], 1e-9).is_ok());
        assert!(close(&[1.0, 2.0], &[1.0, 2.1], 1e-9).is_err());
        assert!(close(&[f64::NAN], &[f64::NAN], 1e-9).is_err());
        assert!(close(&[f64::NAN], &[0.0], f64::INFINITY).is_err());
        assert!(close(&[f64::INFINITY], &[f64::INFINITY], 1e-9).is_err());
        assert!(close(&[1.0], &[1.0, 2.0], 1e-9).is_err());
        assert!(max_abs_diff(&[1.0, f64::NAN], &[1.0, 0.0]).is_nan());
        assert_eq!(max_abs_diff(&[1.0], &[]), f64::INFINITY);
        assert_eq!(max_abs_diff(&[1.0, 5.0], &[1.5, 4.0]), 1.0);
    }

    #[test]
    fn all_finite_and_all_within_find_one_bad_entry_anywhere() {
        // Every length through two chunks and a remainder, the bad entry at every place.
        for len in 0..11 {
            let ok = vec![-0.0; len];
            assert!(all_finite(&ok) && all_within(&ok, 1.0));
            for at in 0..len {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut v = vec![1e300; len];
                    v[at] = bad;
                    assert!(!all_finite(&v), "{bad} at {at} of {len}");
                    assert!(!all_within(&v, f64::MAX), "{bad} at {at} of {len}");
                }
                let mut v = vec![2.0; len];
                v[at] = -2.5;
                assert!(all_finite(&v) && !all_within(&v, 2.0) && all_within(&v, 2.5));
            }
        }
    }

    #[test]
    #[should_panic(expected = "differ by")]
    fn assert_close_panics_on_a_nan() {
        assert_close!([0.0, f64::NAN], [0.0, 0.0], 1.0);
    }
}
