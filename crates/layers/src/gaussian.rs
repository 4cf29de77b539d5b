//! A per-node Gaussian with a full covariance `Σ = L Lᵀ`, from `dim (dim + 1) / 2` raw
//! network outputs per node, and its negative log-likelihood.
//!
//! Layout of the raw entries of one node: the first `dim` are the diagonal of `L` before
//! `softplus(x) + DIAGONAL_FLOOR`, the rest are the strictly lower entries of `L` as they
//! are, row by row: `L[1][0], L[2][0], L[2][1], ...`. The diagonal is positive, so `L` is a
//! Cholesky factor and `Σ` is symmetric positive definite for any raw value.

use burn::tensor::activation::softplus;
use burn::tensor::{Tensor, TensorData};

use crate::loss::masked_mean;

/// Smallest diagonal entry of `L` (so the smallest variance along an axis is at least its
/// square, 1e-6 in the normalised units of the targets). It keeps `log det Σ` and `L⁻¹`
/// finite when the network drives the raw diagonal to large negative values.
pub const DIAGONAL_FLOOR: f64 = 1e-3;

/// Number of raw entries per node for a spatial dimension: `dim (dim + 1) / 2`.
pub fn cholesky_len(dim: usize) -> usize {
    dim * (dim + 1) / 2
}

/// Column of `L[i][j]`, `j < i`, among the raw entries.
fn lower_column(dim: usize, i: usize, j: usize) -> usize {
    dim + i * (i - 1) / 2 + j
}

/// The positive diagonal of `L`.
///
/// # Shapes
/// - `raw`: `[n, dim (dim + 1) / 2]`; returns `[n, dim]`.
fn diagonal(raw: Tensor<2>, dim: usize) -> Tensor<2> {
    softplus(raw.narrow(1, 0, dim), 1.0).add_scalar(DIAGONAL_FLOOR)
}

/// Checks the raw width against `dim`.
fn check_raw(raw: &Tensor<2>, dim: usize) {
    let [_, k] = raw.dims();
    assert!(
        dim > 0 && k == cholesky_len(dim),
        "{k} raw Cholesky entries per node do not fit dim {dim} (needs {})",
        cholesky_len(dim)
    );
}

/// The lower-triangular Cholesky factor `L` of every node.
///
/// # Shapes
/// - `raw`: `[n, dim (dim + 1) / 2]`; returns `[n, dim, dim]`.
///
/// # Panics
/// If the width of `raw` is not [`cholesky_len`]`(dim)`.
pub fn cholesky_factor(raw: Tensor<2>, dim: usize) -> Tensor<3> {
    check_raw(&raw, dim);
    let [n, k] = raw.dims();
    let entries = if dim == 1 {
        diagonal(raw, dim)
    } else {
        let lower = raw.clone().narrow(1, dim, k - dim);
        Tensor::cat(vec![diagonal(raw.clone(), dim), lower], 1)
    }; // [n, k]
    // 0/1 matrix that puts each entry at its place in the row-major dim x dim matrix
    let mut place = vec![0.0f32; k * dim * dim];
    for i in 0..dim {
        place[i * dim * dim + i * dim + i] = 1.0;
        for j in 0..i {
            place[lower_column(dim, i, j) * dim * dim + i * dim + j] = 1.0;
        }
    }
    let place = Tensor::<2>::from_data(
        TensorData::new(place, [k, dim * dim]),
        (&entries.device(), entries.dtype()),
    );
    entries.matmul(place).reshape([n, dim, dim])
}

/// The covariance `Σ = L Lᵀ` of every node.
///
/// # Shapes
/// - `raw`: `[n, dim (dim + 1) / 2]`; returns `[n, dim, dim]`.
///
/// # Panics
/// As [`cholesky_factor`].
pub fn covariance(raw: Tensor<2>, dim: usize) -> Tensor<3> {
    let l = cholesky_factor(raw, dim);
    l.clone().matmul(l.swap_dims(1, 2))
}

/// Negative log-likelihood of `target` under `N(mean, L Lᵀ)` for every node:
/// `½ |L⁻¹ (target - mean)|² + Σ_i log L_ii + ½ dim log 2π`, with `L⁻¹ r` by forward
/// substitution. With `Σ = I` it is half the squared error of [`crate::masked_mse`] plus a
/// constant.
///
/// # Shapes
/// - `mean`, `target`: `[n, dim]`; `raw`: `[n, dim (dim + 1) / 2]`; returns `[n]`.
///
/// # Panics
/// As [`cholesky_factor`].
pub fn gaussian_nll_per_node(mean: Tensor<2>, raw: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let [n, dim] = mean.dims();
    check_raw(&raw, dim);
    let residual = target - mean; // [n, dim]
    let diag = diagonal(raw.clone(), dim); // [n, dim]
    let column = |t: &Tensor<2>, c: usize| t.clone().narrow(1, c, 1); // [n, 1]
    let mut z: Vec<Tensor<2>> = Vec::with_capacity(dim);
    for i in 0..dim {
        let mut acc = column(&residual, i);
        for (j, z_j) in z.iter().enumerate() {
            acc = acc - column(&raw, lower_column(dim, i, j)) * z_j.clone();
        }
        z.push(acc / column(&diag, i));
    }
    let quadratic = z
        .into_iter()
        .map(|z_i| z_i.square())
        .reduce(|a, b| a + b)
        .expect("dim > 0"); // [n, 1]
    let half_log_det = diag.log().sum_dim(1); // [n, 1]
    let constant = 0.5 * dim as f64 * (2.0 * std::f64::consts::PI).ln();
    (quadratic.mul_scalar(0.5) + half_log_det)
        .add_scalar(constant)
        .reshape([n])
}

/// Mean over the real nodes of [`gaussian_nll_per_node`].
///
/// # Shapes
/// - `mean`, `target`: `[n, dim]`; `raw`: `[n, dim (dim + 1) / 2]`; `mask`: `[n]`, 1 for
///   real nodes and 0 for padding; returns `[1]`.
///
/// # Panics
/// As [`cholesky_factor`].
pub fn gaussian_nll(
    mean: Tensor<2>,
    raw: Tensor<2>,
    target: Tensor<2>,
    mask: Tensor<1>,
) -> Tensor<1> {
    masked_mean(gaussian_nll_per_node(mean, raw, target), mask)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{DType, Device};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn softplus_host(x: f64) -> f64 {
        x.exp().ln_1p()
    }

    fn to_f64<const D: usize>(t: Tensor<D>) -> Vec<f64> {
        t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()
    }

    #[test]
    fn covariance_is_symmetric_positive_definite_even_for_very_negative_diagonals() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for dim in 1..=3 {
            let (n, k) = (40, cholesky_len(dim));
            let mut raw: Vec<f64> = (0..n * k).map(|_| rng.random_range(-4.0..4.0)).collect();
            let floored = n / 2; // rows 0..floored: softplus underflows, L_ii = DIAGONAL_FLOOR
            for row in 0..floored {
                for i in 0..dim {
                    raw[row * k + i] = -40.0 - 10.0 * i as f64;
                }
            }
            let tensor =
                Tensor::<2>::from_data(TensorData::new(raw.clone(), [n, k]), (&device, DType::F64));
            let l = to_f64(cholesky_factor(tensor.clone(), dim));
            let cov = to_f64(covariance(tensor, dim));
            for row in 0..n {
                let at = |m: &[f64], i: usize, j: usize| m[row * dim * dim + i * dim + j];
                for i in 0..dim {
                    let want = softplus_host(raw[row * k + i]) + DIAGONAL_FLOOR;
                    assert!((at(&l, i, i) / want - 1.0).abs() < 1e-12);
                    for j in i + 1..dim {
                        assert_eq!(at(&l, i, j), 0.0, "L is lower triangular");
                    }
                }
                // host Cholesky of Σ: symmetric, every pivot positive
                let mut h = vec![0.0f64; dim * dim];
                for i in 0..dim {
                    for j in 0..=i {
                        assert!((at(&cov, i, j) - at(&cov, j, i)).abs() < 1e-12);
                        let dot: f64 = (0..j).map(|m| h[i * dim + m] * h[j * dim + m]).sum();
                        if i == j {
                            let pivot = at(&cov, i, i) - dot;
                            assert!(pivot > 0.0, "dim {dim} row {row}: pivot {pivot}");
                            h[i * dim + i] = pivot.sqrt();
                        } else {
                            h[i * dim + j] = (at(&cov, i, j) - dot) / h[j * dim + j];
                        }
                    }
                }
                // it recovers L where Σ is well conditioned (with diagonals of 1e-3 and
                // off-diagonals up to 4 the condition number nears 1e13 and so does the
                // growth of rounding errors)
                if row >= floored {
                    let worst = (0..dim * dim)
                        .map(|m| (h[m] - l[row * dim * dim + m]).abs())
                        .fold(0.0, f64::max);
                    assert!(worst < 1e-9, "dim {dim} row {row}: {worst}");
                }
            }
        }
    }

    #[test]
    fn nll_equals_the_closed_form_in_2d() {
        let device = Device::flex();
        let (a, b, c) = (0.3f64, -0.7f64, 0.9f64); // raw: L00, L11 before softplus, L10
        let (mu, y) = ([0.1f64, -0.2], [0.6f64, 0.4]);
        // by hand: L = [[d0, 0], [c, d1]], Σ = [[d0², d0 c], [d0 c, c² + d1²]]
        let (d0, d1) = (
            softplus_host(a) + DIAGONAL_FLOOR,
            softplus_host(b) + DIAGONAL_FLOOR,
        );
        let (s00, s01, s11) = (d0 * d0, d0 * c, c * c + d1 * d1);
        let det = s00 * s11 - s01 * s01;
        let (r0, r1) = (y[0] - mu[0], y[1] - mu[1]);
        let quad = (s11 * r0 * r0 - 2.0 * s01 * r0 * r1 + s00 * r1 * r1) / det;
        let expected = 0.5 * quad + 0.5 * det.ln() + (2.0 * std::f64::consts::PI).ln();

        let t = |v: Vec<f64>, cols: usize| {
            Tensor::<2>::from_data(TensorData::new(v, [1, cols]), (&device, DType::F64))
        };
        let nll = gaussian_nll_per_node(t(mu.to_vec(), 2), t(vec![a, b, c], 3), t(y.to_vec(), 2));
        let got = to_f64(nll)[0];
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
        // and in f32, through the masked mean of one real node
        let t32 = |v: Vec<f64>, cols: usize| {
            let v: Vec<f32> = v.into_iter().map(|x| x as f32).collect();
            Tensor::<2>::from_data(TensorData::new(v, [1, cols]), &device)
        };
        let mask = Tensor::<1>::from_data([1.0f32], &device);
        let got32: f32 = gaussian_nll(
            t32(mu.to_vec(), 2),
            t32(vec![a, b, c], 3),
            t32(y.to_vec(), 2),
            mask,
        )
        .into_scalar();
        assert!(
            (got32 as f64 - expected).abs() < 1e-5,
            "{got32} vs {expected}"
        );
    }

    #[test]
    fn padding_rows_do_not_change_the_nll() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (n, dim) = (8, 3);
        let mut make = |cols: usize| -> Vec<f32> {
            (0..n * cols).map(|_| rng.random_range(-2.0..2.0)).collect()
        };
        let (mean, raw, target) = (make(dim), make(cholesky_len(dim)), make(dim));
        let padding = [2usize, 5, 7];
        let mask: Vec<f32> = (0..n)
            .map(|i| if padding.contains(&i) { 0.0 } else { 1.0 })
            .collect();
        let loss = |mean: &[f32], raw: &[f32], target: &[f32]| -> f32 {
            let t = |v: &[f32], cols: usize| {
                Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, cols]), &device)
            };
            gaussian_nll(
                t(mean, dim),
                t(raw, cholesky_len(dim)),
                t(target, dim),
                Tensor::from_data(TensorData::new(mask.clone(), [n]), &device),
            )
            .into_scalar()
        };
        let before = loss(&mean, &raw, &target);
        let (mut mean2, mut raw2, mut target2) = (mean.clone(), raw.clone(), target.clone());
        for &p in &padding {
            mean2[p * dim..(p + 1) * dim].fill(1e6);
            raw2[p * 6..(p + 1) * 6].fill(-90.0);
            target2[p * dim..(p + 1) * dim].fill(f32::NAN);
        }
        let after = loss(&mean2, &raw2, &target2);
        // padding rows are replaced by exact zeros before the sum: bitwise equal
        assert_eq!(before.to_bits(), after.to_bits(), "{before} vs {after}");
        assert!(before.is_finite());
    }
}
