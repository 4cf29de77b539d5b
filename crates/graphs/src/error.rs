//! Errors of the geometry and neighbour-search code.

/// The two capacities of a padded graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slots {
    /// Node slots.
    Nodes,
    /// Edge slots.
    Edges,
}

impl std::fmt::Display for Slots {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Nodes => "nodes",
            Self::Edges => "edges",
        })
    }
}

/// Everything that can go wrong while building a box or searching neighbours.
#[derive(Debug, thiserror::Error)]
pub enum GraphsError {
    /// `lo`, `hi` and `periodic` of a box have different lengths.
    #[error("box needs lo, hi and periodic of equal length, got {lo}, {hi} and {periodic}")]
    BoxLengthMismatch {
        /// Length of `lo`.
        lo: usize,
        /// Length of `hi`.
        hi: usize,
        /// Length of `periodic`.
        periodic: usize,
    },
    /// The box is neither 2D nor 3D.
    #[error("box dimension must be 2 or 3, got {dim}")]
    UnsupportedDimension {
        /// The dimension given (length of `lo`).
        dim: usize,
    },
    /// A box axis does not satisfy finite `lo < hi`.
    #[error("box axis {axis} needs finite lo < hi, got lo = {lo}, hi = {hi}")]
    InvalidBoxBounds {
        /// The axis.
        axis: usize,
        /// Lower bound given.
        lo: f64,
        /// Upper bound given.
        hi: f64,
    },
    /// The flat position array does not hold a whole number of points.
    #[error("positions hold {len} values, which is not a multiple of the dimension {dim}")]
    PositionsLength {
        /// Number of values in the flat array.
        len: usize,
        /// Dimension of the box.
        dim: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("position of particle {particle} is not finite on axis {axis}: {value}")]
    NonFinitePosition {
        /// Index of the particle.
        particle: usize,
        /// The axis.
        axis: usize,
        /// The offending value.
        value: f64,
    },
    /// A search radius is negative, NaN or infinite.
    #[error(
        "search radius {radius} (particle {particle:?}; None = the uniform radius) is negative or not finite"
    )]
    InvalidRadius {
        /// Index of the particle whose radius is bad, `None` for a uniform radius.
        particle: Option<usize>,
        /// The offending radius.
        radius: f64,
    },
    /// The per-particle radius array does not have one entry per particle.
    #[error("{len} per-particle radii given for {n_particles} particles")]
    RadiusCount {
        /// Number of radii given.
        len: usize,
        /// Number of particles.
        n_particles: usize,
    },
    /// A radius exceeds half the box length on a periodic axis, so the minimum image is ambiguous.
    #[error(
        "search radius {radius} (particle {particle:?}; None = the uniform radius) exceeds half \
         the length {length} of periodic axis {axis}: the minimum image would be ambiguous"
    )]
    RadiusExceedsHalfBox {
        /// Index of the particle whose radius is too large, `None` for a uniform radius.
        particle: Option<usize>,
        /// The offending radius.
        radius: f64,
        /// The periodic axis.
        axis: usize,
        /// Box length along that axis.
        length: f64,
    },
    /// More particles (or, for the k-d tree, points including periodic ghost images) than `u32`
    /// indices can address.
    #[error("{count} points cannot be indexed with u32 (at most {max})")]
    TooManyPoints {
        /// Number of points.
        count: usize,
        /// The largest number of points supported.
        max: usize,
    },
    /// The k-d tree library refused to build the tree.
    #[error("cannot build the k-d tree over {n_points} points: {source}")]
    KdTreeConstruction {
        /// Number of points (particles plus ghost images) handed to the tree.
        n_points: usize,
        /// The error from `kiddo`.
        source: kiddo::kd_tree::ConstructionError,
    },
    /// A padded graph does not fit its fixed capacity.
    #[error(
        "graph capacity too small: {needed} {what} needed, capacity {capacity} \
         (raise the {what} capacity to at least {needed})"
    )]
    Capacity {
        /// Which capacity.
        what: Slots,
        /// How many the graph needs (nodes: the particles plus one padding node).
        needed: usize,
        /// How many the capacity holds.
        capacity: usize,
    },
    /// The arrays handed to the graph builder disagree.
    #[error("graph input: {0}")]
    Input(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_carry_the_data() {
        let e = GraphsError::RadiusExceedsHalfBox {
            particle: Some(7),
            radius: 0.6,
            axis: 1,
            length: 1.0,
        };
        let msg = e.to_string();
        assert!(msg.contains("0.6") && msg.contains("Some(7)") && msg.contains("axis 1"));
        let e = GraphsError::NonFinitePosition {
            particle: 3,
            axis: 2,
            value: f64::NAN,
        };
        assert!(e.to_string().contains("particle 3 is not finite on axis 2"));
    }

    #[test]
    fn kd_tree_error_keeps_its_source() {
        use std::error::Error as _;
        let e = GraphsError::KdTreeConstruction {
            n_points: 10,
            source: kiddo::kd_tree::ConstructionError::UnsplittableBucket { split_dim: 1 },
        };
        assert!(e.to_string().contains("10 points"));
        assert!(
            e.source()
                .is_some_and(|s| s.to_string().contains("dimension 1"))
        );
    }
}
