//! What the host paths (the fused inference path and the training backward pass) share:
//! the runtime choice of the vector extension for their element-wise loops, lane sums,
//! matrix products and host copies of tensors.

use burn::tensor::Tensor;

/// Vector extensions [`simd_dispatch`] compiles for (x86-64; elsewhere only `Baseline`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Simd {
    Avx512,
    Avx2,
    Baseline,
}

impl Simd {
    /// The widest the CPU has.
    pub(crate) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("fma") {
                return Self::Avx512;
            }
            if has!("avx2") && has!("fma") {
                return Self::Avx2;
            }
        }
        Self::Baseline
    }
}

/// Defines a function `$run(simd, this, args)` that calls the `#[inline(always)]` method
/// `this.$body(args)` from a copy compiled for the extension `simd` (which the CPU must
/// have, [`Simd::detect`]): the element-wise loops inlined into `$body` (bias, ReLU, LayerNorm, gathers,
/// residuals) then use the wide vectors, though the crate is compiled for baseline x86-64.
/// The matrix products choose their kernels themselves (gemm).
macro_rules! simd_dispatch {
    ($(#[$doc:meta])* $run:ident => $ty:ty, $body:ident($($arg:ident: $argty:ty),*)) => {
        $(#[$doc])*
        fn $run(simd: Simd, this: &$ty, $($arg: $argty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
                fn avx512(this: &$ty, $($arg: $argty),*) {
                    this.$body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2(this: &$ty, $($arg: $argty),*) {
                    this.$body($($arg),*)
                }
                match simd {
                    // SAFETY: the CPU has every feature the copy is compiled for: `simd` is
                    // at most what Simd::detect found.
                    Simd::Avx512 => return unsafe { avx512(this, $($arg),*) },
                    // SAFETY: as above.
                    Simd::Avx2 => return unsafe { avx2(this, $($arg),*) },
                    Simd::Baseline => {}
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            let _ = simd;
            this.$body($($arg),*)
        }
    };
}
pub(crate) use simd_dispatch;

/// Lanes of [`lane_sum`]'s partial sums.
const LANES: usize = 16;

/// `sum of f(v)` over `x`, in [`LANES`] interleaved partial sums so that the compiler can
/// keep them in one vector register (a plain `sum` is a serial chain of additions).
#[inline(always)]
pub(crate) fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0.0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let tail: f32 = chunks.remainder().iter().map(|&v| f(v)).sum();
    for chunk in chunks {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a += f(v);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `dst[m, n] (+)= op(a)[m, k] op(b)[k, n]` with `gemm` (burn-flex's kernels), row-major;
/// `op(a) = a^T` when `at` (then `a` is stored `[k, m]`), likewise `bt`; `dst` is
/// overwritten unless `acc`.
///
/// # Panics
/// If a slice is shorter than its matrix.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_into(
    dst: &mut [f32],
    a: &[f32],
    at: bool,
    b: &[f32],
    bt: bool,
    [m, k, n]: [usize; 3],
    acc: bool,
    parallelism: gemm::Parallelism,
) {
    assert!(
        dst.len() >= m * n && a.len() >= m * k && b.len() >= k * n,
        "mm: [{m}, {k}] x [{k}, {n}] does not fit slices of {}, {} and {}",
        a.len(),
        b.len(),
        dst.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !acc {
            dst[..m * n].fill(0.0);
        }
        return;
    }
    // strides of op(a) [m, k] and op(b) [k, n]: (column, row)
    let (a_cs, a_rs) = if at { (m as isize, 1) } else { (1, k as isize) };
    let (b_cs, b_rs) = if bt { (k as isize, 1) } else { (1, n as isize) };
    // SAFETY: the asserts keep every access inside the three slices (op(a) reads
    // a[p * m + i] or a[i * k + p] for i < m, p < k; likewise b), and `dst` is a unique
    // borrow aliasing neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// Splits row-major `data` (`width` columns) into the row ranges `ranges`, which tile it
/// from row 0 in order.
pub(crate) fn split_rows(
    mut data: &mut [f32],
    ranges: impl Iterator<Item = (usize, usize)>,
    width: usize,
) -> Vec<&mut [f32]> {
    let mut at = 0;
    let mut out = Vec::new();
    for (start, end) in ranges {
        debug_assert_eq!(start, at);
        let (head, tail) = data.split_at_mut((end - start) * width);
        out.push(head);
        data = tail;
        at = end;
    }
    out
}

/// The values of a float tensor on the host.
pub(crate) fn host_values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("a float tensor converted to f32 reads back as f32")
}
