//! The quintic spline kernel of Morris et al. (1997), eq. (8) of Bohaju et al. 2023.
//!
//! `W(r, h) = a_d [(3-q)^5_+ - 6 (2-q)^5_+ + 15 (1-q)^5_+]` with `q = r/h`, `(x)_+ = max(x, 0)`
//! and support `3h`. The branch-free form with clamped powers is the same piecewise
//! polynomial as eq. (8) and is what both the tensor and the fused engine evaluate.

use std::f64::consts::PI;

use burn::tensor::Tensor;
use num_traits::Float;

/// Support radius of the quintic kernel in units of the smoothing length.
pub const SUPPORT: f64 = 3.0;

/// Quintic spline kernel in 2D or 3D with a fixed smoothing length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuinticKernel {
    /// Smoothing length `h` (length units).
    pub h: f64,
    /// Normalisation `a_d`: `7/(478 pi h^2)` in 2D, `1/(120 pi h^3)` in 3D.
    pub norm: f64,
    inv_h: f64,
}

impl QuinticKernel {
    /// Kernel for spatial dimension `dim` (2 or 3) and smoothing length `h`.
    ///
    /// # Panics
    /// If `dim` is not 2 or 3 (scenes are validated before a kernel is built).
    pub fn new(dim: usize, h: f64) -> Self {
        let norm = match dim {
            2 => 7.0 / (478.0 * PI * h * h),
            3 => 1.0 / (120.0 * PI * h * h * h),
            _ => panic!("quintic kernel: dimension {dim} is not 2 or 3"),
        };
        Self {
            h,
            norm,
            inv_h: 1.0 / h,
        }
    }

    /// Support radius `3h`.
    pub fn support(&self) -> f64 {
        SUPPORT * self.h
    }

    /// `W(r)`, in `f64` or `f32`.
    #[inline(always)]
    pub fn w<T: Float>(&self, r: T) -> T {
        let (t3, t2, t1) = self.clamped(r);
        cast::<T>(self.norm) * (pow5(t3) - cast::<T>(6.0) * pow5(t2) + cast::<T>(15.0) * pow5(t1))
    }

    /// `dW/dr(r)`, which is negative inside the support and zero at `r = 0`.
    #[inline(always)]
    pub fn dw_dr<T: Float>(&self, r: T) -> T {
        let (t3, t2, t1) = self.clamped(r);
        cast::<T>(-5.0 * self.norm * self.inv_h)
            * (pow4(t3) - cast::<T>(6.0) * pow4(t2) + cast::<T>(15.0) * pow4(t1))
    }

    /// `((3-q)_+, (2-q)_+, (1-q)_+)` with `q = r/h`.
    #[inline(always)]
    fn clamped<T: Float>(&self, r: T) -> (T, T, T) {
        let q = r * cast::<T>(self.inv_h);
        let zero = T::zero();
        (
            (cast::<T>(3.0) - q).max(zero),
            (cast::<T>(2.0) - q).max(zero),
            (T::one() - q).max(zero),
        )
    }

    /// `W` and `dW/dr` of a tensor of distances, elementwise.
    ///
    /// # Shapes
    /// - `r`: any shape `S`; returns two tensors of shape `S`.
    pub fn w_and_dw_dr<const D: usize>(&self, r: Tensor<D>) -> (Tensor<D>, Tensor<D>) {
        let q = r.div_scalar(self.h);
        let t3 = q.clone().neg().add_scalar(3.0).clamp_min(0.0);
        let t2 = q.clone().neg().add_scalar(2.0).clamp_min(0.0);
        let t1 = q.neg().add_scalar(1.0).clamp_min(0.0);
        let (t3_4, t2_4, t1_4) = (
            t3.clone().square().square(),
            t2.clone().square().square(),
            t1.clone().square().square(),
        );
        let w = (t3_4.clone() * t3 - (t2_4.clone() * t2).mul_scalar(6.0)
            + (t1_4.clone() * t1).mul_scalar(15.0))
        .mul_scalar(self.norm);
        let dw = (t3_4 - t2_4.mul_scalar(6.0) + t1_4.mul_scalar(15.0))
            .mul_scalar(-5.0 * self.norm / self.h);
        (w, dw)
    }
}

#[inline(always)]
fn cast<T: Float>(x: f64) -> T {
    T::from(x).unwrap_or_else(T::nan)
}

#[inline(always)]
fn pow4<T: Float>(x: T) -> T {
    let x2 = x * x;
    x2 * x2
}

#[inline(always)]
fn pow5<T: Float>(x: T) -> T {
    pow4(x) * x
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{DType, Device, TensorData};

    /// Midpoint-rule integral of `W` over the plane (2D) or space (3D), in polar/spherical
    /// shells: the kernel is radial, so the integral is `int_0^{3h} W(r) S_d(r) dr`.
    fn radial_integral(k: &QuinticKernel, dim: usize) -> f64 {
        let n = 200_000;
        let dr = k.support() / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                let shell = if dim == 2 {
                    2.0 * PI * r
                } else {
                    4.0 * PI * r * r
                };
                k.w(r) * shell * dr
            })
            .sum()
    }

    #[test]
    fn kernel_integrates_to_one_in_2d_and_3d() {
        for &h in &[0.025, 1.0, 3.7] {
            for dim in [2, 3] {
                let k = QuinticKernel::new(dim, h);
                let integral = radial_integral(&k, dim);
                assert!((integral - 1.0).abs() < 1e-8, "dim {dim} h {h}: {integral}");
            }
        }
    }

    #[test]
    fn kernel_integrates_to_one_on_a_lattice_sum() {
        // A second check independent of the radial formula: the discrete sum over a fine
        // Cartesian lattice (spacing h/20) approximates the integral.
        let h = 1.0;
        let k = QuinticKernel::new(2, h);
        let s = h / 20.0;
        let n = (3.0 * h / s) as i64 + 1;
        let mut sum = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                let r = ((i as f64 * s).powi(2) + (j as f64 * s).powi(2)).sqrt();
                sum += k.w(r) * s * s;
            }
        }
        assert!((sum - 1.0).abs() < 1e-6, "lattice sum {sum}");
    }

    #[test]
    fn gradient_matches_central_finite_differences() {
        for dim in [2, 3] {
            let k = QuinticKernel::new(dim, 0.7);
            let eps = 1e-6;
            for i in 1..300 {
                let r = i as f64 * 0.01 * k.h;
                // skip the knots of the spline, where the third derivative jumps
                let fd = (k.w(r + eps) - k.w(r - eps)) / (2.0 * eps);
                let an = k.dw_dr(r);
                let scale = k.norm / k.h;
                assert!(
                    (fd - an).abs() < 1e-6 * scale,
                    "r {r}: fd {fd} analytic {an}"
                );
            }
            assert_eq!(k.dw_dr(0.0f64), 0.0);
            assert_eq!(k.dw_dr(0.0f32), 0.0);
            assert!((k.w(0.3f32) as f64 - k.w(0.3f64)).abs() < 1e-6 * k.w(0.3f64));
            // q = 3h/h may round to 3 - ulp: W is then (ulp)^5, negligible
            assert!(k.w(k.support()) < 1e-60 * k.norm);
            assert_eq!(k.w(2.0 * k.support()), 0.0);
            assert!(k.dw_dr(0.5 * k.h) < 0.0);
        }
    }

    #[test]
    fn kernel_is_the_piecewise_polynomial_of_eq_8() {
        // eq. (8) written out branch by branch
        let k = QuinticKernel::new(2, 1.0);
        let eq8 = |q: f64| -> f64 {
            let a = k.norm;
            if q < 1.0 {
                a * ((3.0 - q).powi(5) - 6.0 * (2.0 - q).powi(5) + 15.0 * (1.0 - q).powi(5))
            } else if q < 2.0 {
                a * ((3.0 - q).powi(5) - 6.0 * (2.0 - q).powi(5))
            } else if q < 3.0 {
                a * (3.0 - q).powi(5)
            } else {
                0.0
            }
        };
        for i in 0..400 {
            let q = i as f64 * 0.01;
            assert!((k.w(q) - eq8(q)).abs() < 1e-12 * k.norm * 66.0, "q {q}");
        }
    }

    #[test]
    fn tensor_form_matches_scalar_form() {
        let device = Device::default();
        let k = QuinticKernel::new(2, 0.025);
        let r: Vec<f64> = (0..100).map(|i| i as f64 * 0.001).collect();
        let t =
            Tensor::<1>::from_data(TensorData::new(r.clone(), [r.len()]), (&device, DType::F64));
        let (w, dw) = k.w_and_dw_dr(t);
        let w: Vec<f64> = w.try_to_vec_as::<f64>().unwrap();
        let dw: Vec<f64> = dw.try_to_vec_as::<f64>().unwrap();
        for (i, &ri) in r.iter().enumerate() {
            assert!((w[i] - k.w(ri)).abs() <= 1e-12 * k.norm * 66.0);
            assert!((dw[i] - k.dw_dr(ri)).abs() <= 1e-12 * k.norm / k.h * 66.0);
        }
    }
}
