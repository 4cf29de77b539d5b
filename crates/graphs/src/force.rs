//! The external body force of a scene, defined once: the solver integrates it, the learned
//! simulator reads it as a node feature, and LagrangeBench datasets carry it in `force.py`.

use burn::tensor::{Tensor, TensorData};
use mrflow_io::Invalid;
use serde::{Deserialize, Serialize};

use crate::geometry::PeriodicBox;
use crate::real::Real;

/// A body force per unit mass, a function of position.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BodyForce {
    /// The same acceleration everywhere, one component per axis.
    Constant {
        /// Acceleration vector (length / time^2).
        acceleration: Vec<f64>,
    },
    /// Reverse Poiseuille forcing: `f_x = +magnitude` where `y <= y_mid` (the box's
    /// mid-height, `lo + L/2`) and `-magnitude` where `y > y_mid`, `f_y = 0`. The
    /// convention at `y = y_mid` is JAX-SPH's (`cases/rpf.py`,
    /// `jnp.where(r[:, 1] > 1.0, -1.0, 1.0)`) and LagrangeBench's (`force.py`), the sources
    /// of the RPF datasets; the comparison is made in `f64`.
    ReversePoiseuille {
        /// Magnitude `g` (length / time^2).
        magnitude: f64,
    },
}

impl BodyForce {
    /// Checks the force for a `dim`-dimensional box; keys are relative (`acceleration`,
    /// `magnitude`).
    ///
    /// # Errors
    /// A constant force with the wrong number of components or a non-finite value, or a
    /// reverse Poiseuille force in fewer than two dimensions.
    pub fn validate(&self, dim: usize) -> Result<(), Invalid> {
        match self {
            Self::Constant { acceleration } => {
                Invalid::check(
                    acceleration.len() == dim,
                    "acceleration",
                    format!("{acceleration:?}"),
                    format!("needs {dim} components"),
                )?;
                Invalid::check(
                    acceleration.iter().all(|a| a.is_finite()),
                    "acceleration",
                    format!("{acceleration:?}"),
                    "must be finite",
                )
            }
            Self::ReversePoiseuille { magnitude } => {
                Invalid::finite("magnitude", *magnitude)?;
                Invalid::check(
                    dim >= 2,
                    "kind",
                    "reverse_poiseuille",
                    format!("needs a y axis, the box is {dim}D"),
                )
            }
        }
    }

    /// The mid-height `lo + L/2` of the box's y axis, where reverse Poiseuille flips.
    fn mid_height(bx: &PeriodicBox) -> f64 {
        bx.lo()[1] + 0.5 * bx.lengths()[1]
    }

    /// The force at `x` (length `dim`) in `bx`, written into `out`.
    ///
    /// # Panics
    /// If `x` or `out` is shorter than the force's dimension (a validated force and a box
    /// of the same dimension never are).
    #[inline]
    pub fn at<T: Real>(&self, x: &[T], bx: &PeriodicBox, out: &mut [T]) {
        match self {
            Self::Constant { acceleration } => {
                for (o, &a) in out.iter_mut().zip(acceleration) {
                    *o = T::of(a);
                }
            }
            Self::ReversePoiseuille { magnitude } => {
                out.fill(T::zero());
                let g = if x[1].f64() <= Self::mid_height(bx) {
                    *magnitude
                } else {
                    -*magnitude
                };
                out[0] = T::of(g);
            }
        }
    }

    /// The force at every row of `pos`, on `pos`'s device and in its dtype (the
    /// comparison with the mid-height is made in that dtype).
    ///
    /// # Shapes
    /// - `pos`: `[n, dim]`; returns `[n, dim]`.
    pub fn field(&self, pos: &Tensor<2>, bx: &PeriodicBox) -> Tensor<2> {
        let [n, dim] = pos.dims();
        let (device, dtype) = (pos.device(), pos.dtype());
        let row =
            |v: Vec<f64>| Tensor::<2>::from_data(TensorData::new(v, [1, dim]), (&device, dtype));
        match self {
            Self::Constant { acceleration } => row(acceleration.clone()).expand([n, dim]),
            Self::ReversePoiseuille { magnitude } => {
                let mut unit = vec![0.0; dim];
                unit[0] = *magnitude;
                let y = pos.clone().slice([0..n, 1..2]); // [n, 1]
                let sign = Tensor::<2>::ones([n, 1], (&device, dtype))
                    .mask_fill(y.greater_elem(Self::mid_height(bx)), -1.0); // [n, 1]
                sign * row(unit) // [n, dim]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{DType, Device};

    fn channel() -> PeriodicBox {
        PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 2.0], vec![true, true]).unwrap()
    }

    #[test]
    fn reverse_poiseuille_flips_above_mid_height_on_host_and_device() {
        let f = BodyForce::ReversePoiseuille { magnitude: 2.0 };
        let bx = channel();
        let ys = [0.3, 0.99, 1.0, 1.0 + 1e-15, 1.7];
        let expected = [2.0, 2.0, 2.0, -2.0, -2.0];
        let mut out = [0.0f64; 2];
        let mut out32 = [0.0f32; 2];
        for (&y, &g) in ys.iter().zip(&expected) {
            f.at(&[0.5, y], &bx, &mut out);
            assert_eq!(out, [g, 0.0], "y = {y}");
        }
        // f32 positions compare in f64: 1.0f32 is exactly the mid-height
        f.at(&[0.5f32, 1.0], &bx, &mut out32);
        assert_eq!(out32, [2.0, 0.0]);
        f.at(&[0.5f32, 1.0000001], &bx, &mut out32);
        assert_eq!(out32, [-2.0, 0.0]);
        // the tensor field agrees with the host at every y, the mid-height included
        let device = Device::flex();
        let pos: Vec<f64> = ys.iter().flat_map(|&y| [0.5, y]).collect();
        let pos =
            Tensor::<2>::from_data(TensorData::new(pos, [ys.len(), 2]), (&device, DType::F64));
        let field: Vec<f64> = f
            .field(&pos, &bx)
            .into_data()
            .convert::<f64>()
            .try_to_vec::<f64>()
            .unwrap();
        let host: Vec<f64> = expected.iter().flat_map(|&g| [g, 0.0]).collect();
        assert_eq!(field, host);
    }

    #[test]
    fn shifted_boxes_flip_at_their_own_mid_height() {
        let bx = PeriodicBox::new(vec![0.0, -1.0], vec![1.0, 3.0], vec![true, true]).unwrap();
        let f = BodyForce::ReversePoiseuille { magnitude: 1.0 };
        let mut out = [0.0f64; 2];
        f.at(&[0.0, 1.0], &bx, &mut out);
        assert_eq!(out[0], 1.0);
        f.at(&[0.0, 1.5], &bx, &mut out);
        assert_eq!(out[0], -1.0);
    }

    #[test]
    fn constant_force_and_validation() {
        let bx = channel();
        let f = BodyForce::Constant {
            acceleration: vec![0.0, -1.0],
        };
        let mut out = [9.0f64; 2];
        f.at(&[0.1, 0.2], &bx, &mut out);
        assert_eq!(out, [0.0, -1.0]);
        assert!(f.validate(2).is_ok());
        assert_eq!(f.validate(3).unwrap_err().key, "acceleration");
        let bad = BodyForce::Constant {
            acceleration: vec![f64::NAN, 0.0],
        };
        assert_eq!(bad.validate(2).unwrap_err().reason, "must be finite");
        let rpf = BodyForce::ReversePoiseuille {
            magnitude: f64::INFINITY,
        };
        assert_eq!(rpf.validate(2).unwrap_err().key, "magnitude");
    }
}
