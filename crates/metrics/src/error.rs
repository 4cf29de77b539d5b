/// Inputs that do not fit together: frames of different lengths, a mask of another
/// length, no valid particle, or impossible options; the message names the metric and the
/// numbers.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct MetricsError(pub String);

/// `return Err(MetricsError(format!(...)))` unless `cond`.
macro_rules! ensure {
    ($cond:expr, $($fmt:tt)+) => {
        if !$cond {
            return Err($crate::error::MetricsError(format!($($fmt)+)));
        }
    };
}

/// `return Err(MetricsError(format!(...)))`.
macro_rules! bail {
    ($($fmt:tt)+) => {
        return Err($crate::error::MetricsError(format!($($fmt)+)))
    };
}

pub(crate) use {bail, ensure};
