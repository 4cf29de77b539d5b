//! An axis-aligned simulation box, periodic along any subset of its axes, and the minimum-image
//! distance that every neighbour search in this crate uses to decide whether an edge exists.

use crate::error::GraphsError;
use crate::real::Real;

/// An axis-aligned box `[lo, hi)` in 2 or 3 dimensions, periodic along the axes flagged in
/// `periodic`.
///
/// Along a periodic axis of length `L = hi - lo` a point `x` is the same as `x + k L` for every
/// integer `k`, and distances follow the minimum-image convention. Along a non-periodic axis
/// `lo` and `hi` carry no meaning for the neighbour search (points may lie anywhere).
#[derive(Clone, Debug, PartialEq)]
pub struct PeriodicBox {
    dim: usize,
    // Fixed-size storage (entries past `dim` are unused): the distance loops then have a
    // compile-time trip count and need no pointer chasing.
    lo: [f64; MAX_DIM],
    hi: [f64; MAX_DIM],
    periodic: [bool; MAX_DIM],
    /// `hi - lo`, cached.
    lengths: [f64; MAX_DIM],
}

/// Largest supported dimension.
const MAX_DIM: usize = 3;

impl PeriodicBox {
    /// Builds a box from its lower corner, upper corner and per-axis periodicity.
    ///
    /// # Errors
    /// [`GraphsError::BoxLengthMismatch`] when the three vectors differ in length,
    /// [`GraphsError::UnsupportedDimension`] unless the dimension is 2 or 3, and
    /// [`GraphsError::InvalidBoxBounds`] unless `lo < hi` with both finite on every axis.
    pub fn new(lo: Vec<f64>, hi: Vec<f64>, periodic: Vec<bool>) -> Result<Self, GraphsError> {
        if lo.len() != hi.len() || lo.len() != periodic.len() {
            return Err(GraphsError::BoxLengthMismatch {
                lo: lo.len(),
                hi: hi.len(),
                periodic: periodic.len(),
            });
        }
        let dim = lo.len();
        if !(2..=MAX_DIM).contains(&dim) {
            return Err(GraphsError::UnsupportedDimension { dim });
        }
        for (axis, (&l, &h)) in lo.iter().zip(&hi).enumerate() {
            // `hi - lo` must also be finite: lengths enter every minimum-image computation.
            if !(l.is_finite() && h.is_finite() && l < h && (h - l).is_finite()) {
                return Err(GraphsError::InvalidBoxBounds { axis, lo: l, hi: h });
            }
        }
        let mut b = Self {
            dim,
            lo: [0.0; MAX_DIM],
            hi: [0.0; MAX_DIM],
            periodic: [false; MAX_DIM],
            lengths: [0.0; MAX_DIM],
        };
        for k in 0..dim {
            b.lo[k] = lo[k];
            b.hi[k] = hi[k];
            b.periodic[k] = periodic[k];
            b.lengths[k] = hi[k] - lo[k];
        }
        Ok(b)
    }

    /// [`PeriodicBox::new`] from `[lo, hi]` per axis, as datasets and model descriptions
    /// store the box.
    ///
    /// # Errors
    /// As [`PeriodicBox::new`].
    pub fn from_bounds(bounds: &[[f64; 2]], periodic: &[bool]) -> Result<Self, GraphsError> {
        Self::new(
            bounds.iter().map(|b| b[0]).collect(),
            bounds.iter().map(|b| b[1]).collect(),
            periodic.to_vec(),
        )
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Lower corner.
    pub fn lo(&self) -> &[f64] {
        &self.lo[..self.dim]
    }

    /// Upper corner.
    pub fn hi(&self) -> &[f64] {
        &self.hi[..self.dim]
    }

    /// Which axes are periodic.
    pub fn periodic(&self) -> &[bool] {
        &self.periodic[..self.dim]
    }

    /// Box lengths `hi - lo` per axis.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths[..self.dim]
    }

    /// Writes the displacement `a - b` into `out`, reduced to the minimum image
    /// `d - L round(d / L)` along periodic axes (`round` rounds half away from zero).
    ///
    /// # Panics
    /// If `a`, `b` or `out` does not have [`dim`](Self::dim) entries.
    #[inline]
    pub fn displacement(&self, a: &[f64], b: &[f64], out: &mut [f64]) {
        let dim = self.dim();
        assert!(
            a.len() == dim && b.len() == dim && out.len() == dim,
            "displacement needs points and output of dimension {dim}"
        );
        for k in 0..dim {
            out[k] = min_image(a[k] - b[k], self.lengths[k], self.periodic[k]);
        }
    }

    /// Squared minimum-image distance between `a` and `b`, the sum of the squares of
    /// [`displacement`](Self::displacement).
    ///
    /// This is the canonical distance of the crate: every search method decides whether an edge
    /// `i -> j` exists by `distance_squared(x_i, x_j) <= r_i * r_i` computed by this function, so
    /// all methods agree bitwise, even for pairs exactly at the cutoff. The result is symmetric
    /// in `a` and `b` bit for bit.
    ///
    /// # Panics
    /// If `a` or `b` does not have [`dim`](Self::dim) entries.
    #[inline]
    pub fn distance_squared(&self, a: &[f64], b: &[f64]) -> f64 {
        let dim = self.dim();
        assert!(
            a.len() == dim && b.len() == dim,
            "distance_squared needs points of dimension {dim}"
        );
        // Fixed-size copies of the same loop, so that the hot loops of the searches unroll it;
        // the arithmetic, and so every bit of the result, is the same in all three.
        if let (Some(a), Some(b)) = (a.first_chunk::<2>(), b.first_chunk::<2>())
            && dim == 2
        {
            return self.distance_squared_of(a, b);
        }
        if let (Some(a), Some(b)) = (a.first_chunk::<3>(), b.first_chunk::<3>())
            && dim == 3
        {
            return self.distance_squared_of(a, b);
        }
        self.distance_squared_of(a, b)
    }

    /// The sum over axes of the squared minimum-image components, in axis order.
    #[inline(always)]
    fn distance_squared_of<P: AsRef<[f64]> + ?Sized>(&self, a: &P, b: &P) -> f64 {
        let mut sum = 0.0;
        for ((&x, &y), (&length, &periodic)) in a
            .as_ref()
            .iter()
            .zip(b.as_ref())
            .zip(self.lengths.iter().zip(&self.periodic))
        {
            let d = min_image(x - y, length, periodic);
            sum += d * d;
        }
        sum
    }

    /// Maps `x` into `[lo, hi)` along the periodic axes, leaving the other axes alone, in
    /// `f64` or `f32` (the box's bounds converted to `T`).
    ///
    /// Non-finite coordinates are left unchanged.
    ///
    /// # Panics
    /// If `x` does not have [`dim`](Self::dim) entries.
    #[inline]
    pub fn wrap<T: Real>(&self, x: &mut [T]) {
        let dim = self.dim();
        assert!(x.len() == dim, "wrap needs a point of dimension {dim}");
        for (k, v) in x.iter_mut().enumerate() {
            if self.periodic[k] {
                *v = wrap_coordinate(
                    *v,
                    T::of(self.lo[k]),
                    T::of(self.hi[k]),
                    T::of(self.lengths[k]),
                );
            }
        }
    }
}

/// Minimum image `d - L round(d / L)` of one displacement component `d` along an axis of length
/// `L = length` (`round` half away from zero); `d` itself on a non-periodic axis. The one minimum
/// image of mrflow: the neighbour searches, the solver's force loops (in f32 and f64) and every
/// host-side displacement call it, and [`BoxRows::minimum_image`](crate::BoxRows::minimum_image) is the same
/// formula on tensors.
///
/// When `|d| <= L / 4`, `round(d / L)` is a zero and the formula gives exactly `d + 0.0` (`d`, with
/// `-0.0` turned into `+0.0`), so that case skips the division: it is almost every pair of a
/// neighbour search or a force loop.
#[inline(always)]
pub fn min_image<T: Real>(d: T, length: T, periodic: bool) -> T {
    min_image_within(d, length, T::QUARTER * length, periodic)
}

/// [`min_image`], the one implementation, with `quarter = length / 4` computed by the
/// caller: the solver's force loops hoist it (measured with callgrind on 100 RPF steps, the
/// multiplication in the innermost loop cost 4% more instructions).
#[inline(always)]
pub fn min_image_within<T: Real>(d: T, length: T, quarter: T, periodic: bool) -> T {
    if !periodic {
        d
    } else if d.abs() <= quarter {
        d + T::zero()
    } else {
        d - length * (d / length).round_half_away()
    }
}

/// Wraps one coordinate into `[lo, hi)`: `lo + (x - lo) mod length`, `length = hi - lo`.
#[inline]
pub(crate) fn wrap_coordinate<T: Real>(x: T, lo: T, hi: T, length: T) -> T {
    if (x >= lo && x < hi) || !x.is_finite() {
        return x;
    }
    // `rem_euclid` (as std defines it for floats)
    let r = (x - lo) % length;
    let wrapped = lo + if r < T::zero() { r + length.abs() } else { r };
    // Rounding can land exactly on `hi` (or, for huge `x`, outside): `hi` is the image of `lo`.
    if wrapped >= lo && wrapped < hi {
        wrapped
    } else {
        lo
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn unit_box(periodic: [bool; 2]) -> PeriodicBox {
        PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], periodic.to_vec()).unwrap()
    }

    #[test]
    fn round_matches_std_bit_for_bit() {
        let mut values = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            0.5000000000000001,
            4503599627370495.5,
            -4503599627370495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_496.0,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.3,
            -0.3,
            0.7,
            -0.7,
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..100_000 {
            values.push(rng.random_range(-10.0..10.0));
            values.push(f64::from_bits(rng.random::<u64>()));
        }
        for x in values {
            let (ours, std) = (x.round_half_away(), x.round());
            assert!(
                ours.to_bits() == std.to_bits() || (ours.is_nan() && std.is_nan()),
                "round({x:e}): {ours:e} vs {std:e}"
            );
        }
    }

    #[test]
    fn min_image_shortcut_equals_the_formula_bit_for_bit() {
        let formula = |d: f64, l: f64| d - l * (d / l).round();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut cases = vec![
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.25, 1.0),
            (-0.25, 1.0),
            (0.5, 1.0),
        ];
        for _ in 0..100_000 {
            let l: f64 = rng.random_range(1e-3..1e3);
            cases.push((rng.random_range(-3.0..3.0) * l, l));
            cases.push((rng.random_range(-0.3..0.3) * l, l));
        }
        for (d, l) in cases {
            assert_eq!(
                min_image(d, l, true).to_bits(),
                formula(d, l).to_bits(),
                "d = {d:e}, L = {l:e}"
            );
        }
    }

    #[test]
    fn f32_min_image_equals_the_formula_bit_for_bit() {
        let formula = |d: f32, l: f32| d - l * (d / l).round();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut cases = vec![(0.0f32, 1.0f32), (-0.0, 1.0), (0.5, 1.0), (-0.75, 1.0)];
        for _ in 0..100_000 {
            let l: f32 = rng.random_range(1e-3..1e3);
            cases.push((rng.random_range(-3.0..3.0) * l, l));
            cases.push((rng.random_range(-0.3..0.3) * l, l));
        }
        for (d, l) in cases {
            assert_eq!(
                min_image(d, l, true).to_bits(),
                formula(d, l).to_bits(),
                "d = {d:e}, L = {l:e}"
            );
            assert_eq!(min_image(d, l, false).to_bits(), d.to_bits());
        }
    }

    #[test]
    fn new_rejects_bad_boxes() {
        assert!(matches!(
            PeriodicBox::new(vec![0.0, 0.0], vec![1.0], vec![true, true]),
            Err(GraphsError::BoxLengthMismatch {
                lo: 2,
                hi: 1,
                periodic: 2
            })
        ));
        assert!(matches!(
            PeriodicBox::new(vec![0.0], vec![1.0], vec![true]),
            Err(GraphsError::UnsupportedDimension { dim: 1 })
        ));
        assert!(matches!(
            PeriodicBox::new(vec![0.0; 4], vec![1.0; 4], vec![true; 4]),
            Err(GraphsError::UnsupportedDimension { dim: 4 })
        ));
        assert!(matches!(
            PeriodicBox::new(vec![0.0, 1.0], vec![1.0, 1.0], vec![true, false]),
            Err(GraphsError::InvalidBoxBounds { axis: 1, .. })
        ));
        assert!(matches!(
            PeriodicBox::new(vec![0.0, f64::NAN], vec![1.0, 1.0], vec![true, false]),
            Err(GraphsError::InvalidBoxBounds { axis: 1, .. })
        ));
        assert!(matches!(
            PeriodicBox::new(vec![-f64::MAX, 0.0], vec![f64::MAX, 1.0], vec![true, false]),
            Err(GraphsError::InvalidBoxBounds { axis: 0, .. })
        ));
    }

    #[test]
    fn accessors_report_the_box() {
        let b = PeriodicBox::new(
            vec![-1.0, 0.5, 2.0],
            vec![1.0, 2.0, 2.25],
            vec![true, false, true],
        )
        .unwrap();
        assert_eq!(b.dim(), 3);
        assert_eq!(b.lengths(), &[2.0, 1.5, 0.25]);
        assert_eq!(b.lo(), &[-1.0, 0.5, 2.0]);
        assert_eq!(b.hi(), &[1.0, 2.0, 2.25]);
        assert_eq!(b.periodic(), &[true, false, true]);
    }

    #[test]
    fn displacement_takes_the_minimum_image_on_periodic_axes_only() {
        let b = unit_box([true, false]);
        let mut d = [0.0; 2];
        b.displacement(&[0.99, 0.99], &[0.01, 0.01], &mut d);
        assert!((d[0] - (-0.02)).abs() < 1e-12, "periodic x: {}", d[0]);
        assert!((d[1] - 0.98).abs() < 1e-12, "open y: {}", d[1]);
        // Points far outside the box are reduced too.
        b.displacement(&[3.25, 0.0], &[-0.5, 0.0], &mut d);
        assert_eq!(d[0], -0.25);
        let d2 = b.distance_squared(&[0.99, 0.99], &[0.01, 0.01]);
        assert!((d2 - (0.02f64.powi(2) + 0.98f64.powi(2))).abs() < 1e-12);
    }

    #[test]
    fn distance_is_symmetric_bit_for_bit() {
        let b = PeriodicBox::new(vec![-0.3, 0.1], vec![0.7, 1.4], vec![true, true]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..10_000 {
            let p: [f64; 2] = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let q: [f64; 2] = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            assert_eq!(
                b.distance_squared(&p, &q).to_bits(),
                b.distance_squared(&q, &p).to_bits()
            );
        }
    }

    #[test]
    fn distance_at_dyadic_cutoff_is_exact() {
        let b = unit_box([true, true]);
        // Across the periodic face: 0.875 -> -0.125 image, distance 0.25 to 0.125.
        assert_eq!(b.distance_squared(&[0.875, 0.0], &[0.125, 0.0]), 0.0625);
        // x = hi is the image of x = lo.
        assert_eq!(b.distance_squared(&[1.0, 0.5], &[0.0, 0.5]), 0.0);
    }

    #[test]
    fn wrap_maps_into_half_open_box() {
        let b = PeriodicBox::new(vec![0.1, 0.0], vec![1.1, 1.0], vec![true, false]).unwrap();
        for (x, want) in [
            (1.1, 0.1),
            (0.1, 0.1),
            (2.35, 0.35),
            (-0.15, 0.85),
            (0.5, 0.5),
        ] {
            let mut p: [f64; 2] = [x, 7.0];
            b.wrap(&mut p);
            assert!((p[0] - want).abs() < 1e-12, "wrap({x}) = {}", p[0]);
            assert_eq!(p[1], 7.0, "open axis untouched");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..10_000 {
            let mut p = [rng.random_range(-1e3..1e3), 0.0];
            let q = p;
            b.wrap(&mut p);
            assert!((0.1..1.1).contains(&p[0]), "{} -> {}", q[0], p[0]);
            // The wrapped point is the same point under the minimum image.
            assert!(b.distance_squared(&p, &q) < 1e-20);
        }
        // Just below lo wraps onto (or rounds to) a value inside [lo, hi).
        let mut p = [0.1 - 1e-18, 0.0];
        b.wrap(&mut p);
        assert!((0.1..1.1).contains(&p[0]));
    }
}
