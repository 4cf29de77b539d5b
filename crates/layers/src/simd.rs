//! Runtime choice of the vector extension for the element-wise loops of the host paths
//! ([`crate::fused`], [`crate::backprop`]).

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
