//! The predictor-corrector time integration of Bohaju et al. 2023, eqs. (14)-(16), written
//! once for every state representation (host vectors in `f32` or `f64`, device tensors):
//!
//! - predictor: `v* = v + dt/2 a(x, v)`, `x* = x + dt/2 (v + s(x, v))`;
//! - corrector: `a* = a(x*, v*)`, `s* = s(x*, v*)`, then `v' = v + dt a*` and
//!   `x' = x + dt (v + dt/2 a* + s*)`.
//!
//! `s` is the transport-velocity shift `tau b` of Adami et al. (2013) (zero without one):
//! particles move with `v + tau b`. The position update is eq. (16) written out, the same
//! arithmetic as `2 x(t + dt/2) - x(t)` without the cancellation.

use burn::tensor::Tensor;
use mrflow_graphs::Real;

/// The arithmetic of a particle state vector that the integrator needs.
pub trait StateVector: Sized {
    /// `self + c (a + b)` (`self + c a` without `b`), element by element.
    fn plus_scaled(&self, c: f64, a: &Self, b: Option<&Self>) -> Self;
    /// `c (a + b)` (`c a` without `b`).
    fn scaled_sum(c: f64, a: &Self, b: Option<&Self>) -> Self;
    /// `self + b`.
    fn plus(&self, b: &Self) -> Self;
}

impl<T: Real> StateVector for Vec<T> {
    fn plus_scaled(&self, c: f64, a: &Self, b: Option<&Self>) -> Self {
        let c = T::of(c);
        match b {
            Some(b) => (self.iter().zip(a).zip(b))
                .map(|((&x, &a), &b)| x + c * (a + b))
                .collect(),
            None => self.iter().zip(a).map(|(&x, &a)| x + c * a).collect(),
        }
    }

    fn scaled_sum(c: f64, a: &Self, b: Option<&Self>) -> Self {
        let c = T::of(c);
        match b {
            Some(b) => a.iter().zip(b).map(|(&a, &b)| c * (a + b)).collect(),
            None => a.iter().map(|&a| c * a).collect(),
        }
    }

    fn plus(&self, b: &Self) -> Self {
        self.iter().zip(b).map(|(&x, &b)| x + b).collect()
    }
}

impl StateVector for Tensor<2> {
    fn plus_scaled(&self, c: f64, a: &Self, b: Option<&Self>) -> Self {
        self.clone() + Self::scaled_sum(c, a, b)
    }

    fn scaled_sum(c: f64, a: &Self, b: Option<&Self>) -> Self {
        match b {
            Some(b) => (a.clone() + b.clone()).mul_scalar(c),
            None => a.clone().mul_scalar(c),
        }
    }

    fn plus(&self, b: &Self) -> Self {
        self.clone() + b.clone()
    }
}

/// The time derivatives a force evaluation gives the integrator.
#[derive(Clone, Debug)]
pub struct Rates<V> {
    /// Acceleration.
    pub acceleration: V,
    /// Transport-velocity shift `tau b`, if the scene has one.
    pub shift: Option<V>,
}

/// The result of one step.
#[derive(Clone, Debug)]
pub struct Step<V> {
    /// `x'`, not yet wrapped into a periodic box.
    pub position: V,
    /// `v'`.
    pub velocity: V,
    /// `dt (v + dt/2 a* + s*)`: the displacement the step intended (its rounding loss
    /// is `(x' - x) - increment`).
    pub increment: V,
    /// The rates at the start of the step.
    pub predictor: Rates<V>,
    /// The rates at the predicted state.
    pub corrector: Rates<V>,
}

/// One predictor-corrector step of length `dt` from `(x, v)`; `rates(x, v)` evaluates the
/// forces (it is called twice, at the start and at the predicted state).
///
/// # Errors
/// Whatever `rates` returns.
pub fn predictor_corrector<V: StateVector, E>(
    x: &V,
    v: &V,
    dt: f64,
    mut rates: impl FnMut(&V, &V) -> Result<Rates<V>, E>,
) -> Result<Step<V>, E> {
    let half = 0.5 * dt;
    let predictor = rates(x, v)?;
    let xp = x.plus_scaled(half, v, predictor.shift.as_ref());
    let vp = v.plus_scaled(half, &predictor.acceleration, None);
    let corrector = rates(&xp, &vp)?;
    let u = v.plus_scaled(half, &corrector.acceleration, None);
    let increment = V::scaled_sum(dt, &u, corrector.shift.as_ref());
    Ok(Step {
        position: x.plus(&increment),
        velocity: v.plus_scaled(dt, &corrector.acceleration, None),
        increment,
        predictor,
        corrector,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A harmonic oscillator `a = -omega^2 x` over one period: the scheme is second order,
    /// so halving dt divides the error by four.
    #[test]
    fn second_order_on_the_harmonic_oscillator() {
        let omega = 2.0f64;
        let period = 2.0 * std::f64::consts::PI / omega;
        let error = |steps: usize| {
            let dt = period / steps as f64;
            let (mut x, mut v) = (vec![1.0f64], vec![0.0f64]);
            for _ in 0..steps {
                let s = predictor_corrector(&x, &v, dt, |x: &Vec<f64>, _: &Vec<f64>| {
                    Ok::<_, ()>(Rates {
                        acceleration: vec![-omega * omega * x[0]],
                        shift: None,
                    })
                })
                .unwrap();
                (x, v) = (s.position, s.velocity);
            }
            ((x[0] - 1.0).powi(2) + (v[0] / omega).powi(2)).sqrt()
        };
        let (e1, e2) = (error(200), error(400));
        let order = (e1 / e2).log2();
        assert!((order - 2.0).abs() < 0.05, "order {order}: {e1:e} {e2:e}");
    }

    /// A constant shift moves particles at `v + s` and leaves the velocity alone; a
    /// constant acceleration gives `x + v dt + a dt^2/2` exactly.
    #[test]
    fn shift_and_constant_acceleration_are_exact() {
        let dt = 0.1;
        let s = predictor_corrector(&vec![1.0f64], &vec![2.0], dt, |_, _| {
            Ok::<_, ()>(Rates {
                acceleration: vec![4.0],
                shift: Some(vec![0.5]),
            })
        })
        .unwrap();
        assert!((s.position[0] - (1.0 + (2.0 + 0.5) * dt + 0.5 * 4.0 * dt * dt)).abs() < 1e-15);
        assert!((s.velocity[0] - (2.0 + 4.0 * dt)).abs() < 1e-15);
    }

    /// The tensor form is the same arithmetic as the host form, bit for bit in f64.
    #[test]
    fn tensor_and_host_steps_agree_bitwise() {
        use burn::tensor::{DType, Device, TensorData};
        let device = Device::flex();
        let x0 = vec![0.3f64, -1.2, 2.5, 0.01];
        let v0 = vec![1.0f64, 0.5, -0.25, 3.0];
        let field = |x: &[f64]| x.iter().map(|&a| -a * a + 0.1).collect::<Vec<f64>>();
        let host = predictor_corrector(&x0, &v0, 0.01, |x: &Vec<f64>, v: &Vec<f64>| {
            Ok::<_, ()>(Rates {
                acceleration: field(x),
                shift: Some(v.iter().map(|a| 0.1 * a).collect()),
            })
        })
        .unwrap();
        let t = |v: &[f64]| {
            Tensor::<2>::from_data(TensorData::new(v.to_vec(), [2, 2]), (&device, DType::F64))
        };
        let read = |t: &Tensor<2>| {
            t.clone()
                .into_data()
                .convert::<f64>()
                .try_to_vec::<f64>()
                .unwrap()
        };
        let dev = predictor_corrector(&t(&x0), &t(&v0), 0.01, |x: &Tensor<2>, v: &Tensor<2>| {
            Ok::<_, ()>(Rates {
                acceleration: t(&field(&read(x))),
                shift: Some(v.clone().mul_scalar(0.1)),
            })
        })
        .unwrap();
        assert_eq!(read(&dev.position), host.position);
        assert_eq!(read(&dev.velocity), host.velocity);
    }
}
