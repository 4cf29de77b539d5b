//! The floating-point types mrflow computes in on the host (`f32` and `f64`), with the one
//! rounding the minimum image needs.

use num_traits::Float;

/// `f32` or `f64`: the host arithmetic of the neighbour search, the solver's force loops
/// and the minimum image.
pub trait Real: Float + Send + Sync + std::fmt::Debug + 'static {
    /// `"f32"` or `"f64"`, for messages.
    const NAME: &'static str;
    /// `0.25`.
    const QUARTER: Self;
    /// `0.5`.
    const HALF: Self;
    /// `self.round()` (half away from zero) for every value, bit for bit, without the libm
    /// call that `round` becomes on baseline x86-64: it sits in the innermost loop of the
    /// neighbour search.
    fn round_half_away(self) -> Self;
    /// `x` converted from `f64` (rounded to nearest for `f32`).
    fn of(x: f64) -> Self;
    /// `self` as `f64` (exact).
    fn f64(self) -> f64;
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    const QUARTER: Self = 0.25;
    const HALF: Self = 0.5;

    #[inline(always)]
    fn round_half_away(self) -> Self {
        // Every f64 of magnitude at least 2^52 is an integer; NaN and infinities pass too.
        if self.is_nan() || self.abs() >= 4_503_599_627_370_496.0 {
            return self;
        }
        // Truncation toward zero, exact below 2^52; `self - t` is exact as well.
        let t = (self as i64) as f64;
        let frac = self - t;
        let r = if frac >= 0.5 {
            t + 1.0
        } else if frac <= -0.5 {
            t - 1.0
        } else {
            t
        };
        // `round` keeps the sign of `self`, also for results of zero (`(-0.3).round() == -0.0`).
        r.copysign(self)
    }

    #[inline(always)]
    fn of(x: f64) -> Self {
        x
    }

    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    const QUARTER: Self = 0.25;
    const HALF: Self = 0.5;

    #[inline(always)]
    fn round_half_away(self) -> Self {
        // Every f32 of magnitude at least 2^23 is an integer.
        if self.is_nan() || self.abs() >= 8_388_608.0 {
            return self;
        }
        let t = (self as i32) as f32;
        let frac = self - t;
        let r = if frac >= 0.5 {
            t + 1.0
        } else if frac <= -0.5 {
            t - 1.0
        } else {
            t
        };
        r.copysign(self)
    }

    #[inline(always)]
    fn of(x: f64) -> Self {
        x as f32
    }

    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn f32_round_matches_std_bit_for_bit() {
        let mut values = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -2.5,
            0.49999997,
            -0.49999997,
            8_388_607.5,
            -8_388_607.5,
            8_388_608.0,
            1e30,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.3,
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..100_000 {
            values.push(rng.random_range(-10.0..10.0));
            values.push(f32::from_bits(rng.random::<u32>()));
        }
        for x in values {
            let (ours, std) = (x.round_half_away(), x.round());
            assert!(
                ours.to_bits() == std.to_bits() || (ours.is_nan() && std.is_nan()),
                "round({x:e}): {ours:e} vs {std:e}"
            );
        }
    }
}
