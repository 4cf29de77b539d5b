//! Tensor helpers shared by the solver, the multi-resolution kit and the network: the
//! scatter-add every one of them aggregates with, and the box geometry on a device (the
//! same minimum image and wrap as [`crate::geometry`], as tensor operations).

use burn::tensor::{DType, Device, IndexingUpdateOp, Int, Tensor, TensorData};

use crate::geometry::PeriodicBox;

/// Most indices one `select_assign` call gets. Burn 0.22.1's wgpu `select_assign` returns
/// wrong sums from 65,536 indices on (seen on Mesa lavapipe: exact at 65,535, wrong at
/// 65,536; `select` is fine at 300k), so larger scatter-adds are split into chunks.
pub const SCATTER_CHUNK: usize = 65_535;

/// `target[index[e], :] += values[e, :]` for every row `e`, in chunks of at most
/// [`SCATTER_CHUNK`] rows. Differentiable in `target` and `values`.
///
/// # Shapes
/// - `target`: `[n, c]`; `index`: `[n_edge]` with values in `0..n`; `values`:
///   `[n_edge, c]`; returns `[n, c]`.
pub fn scatter_add_rows(target: Tensor<2>, index: Tensor<1, Int>, values: Tensor<2>) -> Tensor<2> {
    let [e, _] = values.dims();
    if e <= SCATTER_CHUNK {
        return target.select_assign(0, index, values, IndexingUpdateOp::Add);
    }
    (0..e).step_by(SCATTER_CHUNK).fold(target, |out, start| {
        let len = SCATTER_CHUNK.min(e - start);
        out.select_assign(
            0,
            index.clone().narrow(0, start, len),
            values.clone().narrow(0, start, len),
            IndexingUpdateOp::Add,
        )
    })
}

/// A [`PeriodicBox`] as `[1, dim]` rows on a device, for the minimum image and the wrap
/// of whole particle arrays.
#[derive(Clone, Debug)]
pub struct BoxRows {
    /// `[1, dim]` lower corner.
    lo: Tensor<2>,
    /// `[1, dim]` edge lengths on periodic axes, 1 on open ones (the divisor of the
    /// minimum image and the wrap).
    length: Tensor<2>,
    /// `[1, dim]` edge lengths on periodic axes, 0 on open ones.
    period: Tensor<2>,
    any_periodic: bool,
    zero_lo: bool,
}

impl BoxRows {
    /// The rows of `bx` on `device` in `dtype`.
    pub fn new(bx: &PeriodicBox, device: &Device, dtype: DType) -> Self {
        Self::from_parts(bx.lo(), bx.lengths(), bx.periodic(), device, dtype)
    }

    /// The rows of a box given by its lower corner, edge lengths and periodic axes, for
    /// callers that hold the box as numbers (the featurizer reads it from a dataset). The
    /// lengths of open axes are never divided by, so they may be anything.
    pub fn from_parts(
        lo: &[f64],
        lengths: &[f64],
        periodic: &[bool],
        device: &Device,
        dtype: DType,
    ) -> Self {
        let dim = lengths.len();
        let row =
            |v: Vec<f64>| Tensor::<2>::from_data(TensorData::new(v, [1, dim]), (device, dtype));
        let on_periodic = |open: f64| -> Vec<f64> {
            lengths
                .iter()
                .zip(periodic)
                .map(|(&l, &p)| if p { l } else { open })
                .collect()
        };
        Self {
            lo: row(lo.to_vec()),
            length: row(on_periodic(1.0)),
            period: row(on_periodic(0.0)),
            any_periodic: periodic.iter().any(|&p| p),
            zero_lo: lo.iter().all(|&l| l == 0.0),
        }
    }

    /// The minimum image `d - L round(d / L)` on periodic axes, `d` on open ones: the
    /// formula of [`crate::geometry::min_image`] (Burn's `round` may round exact halves
    /// to even, which only matters for displacements of exactly half a box).
    ///
    /// # Shapes
    /// - `d`: `[n, dim]`; returns `[n, dim]`.
    pub fn minimum_image(&self, d: Tensor<2>) -> Tensor<2> {
        if !self.any_periodic {
            return d;
        }
        d.clone() - (d / self.length.clone()).round() * self.period.clone()
    }

    /// Positions mapped into `[lo, lo + L)` on periodic axes, `lo + (x - lo) mod L`.
    ///
    /// # Shapes
    /// - `x`: `[n, dim]`; returns `[n, dim]`.
    pub fn wrap(&self, x: Tensor<2>) -> Tensor<2> {
        if !self.any_periodic {
            return x;
        }
        if self.zero_lo {
            return x.clone() - (x / self.length.clone()).floor() * self.period.clone();
        }
        let rel = x - self.lo.clone();
        rel.clone() - (rel / self.length.clone()).floor() * self.period.clone() + self.lo.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to_vec(t: Tensor<2>) -> Vec<f64> {
        t.into_data().convert::<f64>().try_to_vec::<f64>().unwrap()
    }

    #[test]
    fn tensor_minimum_image_and_wrap_match_the_host_geometry() {
        let device = Device::flex();
        let bx = PeriodicBox::new(vec![-1.0, 0.0], vec![1.0, 3.0], vec![true, false]).unwrap();
        let rows = BoxRows::new(&bx, &device, DType::F64);
        let points = [
            [0.9, 0.1],
            [-0.95, 2.9],
            [0.3, -5.0],
            [1.7, 4.0],
            [-3.2, 0.5],
        ];
        let flat: Vec<f64> = points.iter().flatten().copied().collect();
        let t = |v: Vec<f64>| {
            Tensor::<2>::from_data(TensorData::new(v, [points.len(), 2]), (&device, DType::F64))
        };
        let wrapped = to_vec(rows.wrap(t(flat.clone())));
        let mut d = vec![];
        for (i, p) in points.iter().enumerate() {
            let mut host = *p;
            bx.wrap(&mut host);
            assert!(
                (wrapped[2 * i] - host[0]).abs() < 1e-15 && wrapped[2 * i + 1] == host[1],
                "{p:?}"
            );
            d.extend([p[0] - points[0][0], p[1] - points[0][1]]);
        }
        let image = to_vec(rows.minimum_image(t(d)));
        for (i, p) in points.iter().enumerate() {
            let mut host = [0.0; 2];
            bx.displacement(p, &points[0], &mut host);
            assert!(
                (image[2 * i] - host[0]).abs() < 1e-15 && image[2 * i + 1] == host[1],
                "{p:?}"
            );
        }
    }

    #[test]
    fn scatter_add_is_exact_across_chunks() {
        let device = Device::flex();
        let e = SCATTER_CHUNK + 10;
        let index: Vec<i64> = (0..e as i64).map(|i| i % 3).collect();
        let index = Tensor::<1, Int>::from_data(TensorData::new(index, [e]), &device);
        let ones = Tensor::<2>::ones([e, 1], (&device, DType::F64));
        let out = to_vec(scatter_add_rows(
            Tensor::zeros([3, 1], (&device, DType::F64)),
            index,
            ones,
        ));
        let expect: Vec<f64> = (0..3)
            .map(|r| (0..e).filter(|i| i % 3 == r).count() as f64)
            .collect();
        assert_eq!(out, expect);
    }
}
