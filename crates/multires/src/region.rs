//! Resolution regions: where particles should be fine, as a union of boxes, bands and
//! spheres (discs in 2D), in a box that may be periodic along any axis; everywhere else is
//! coarse. The signed distance to the interface gives the coarse score (Bohaju et al. 2023, eq. 3) and
//! the depth that orders splits and merges.

use mrflow_graphs::PeriodicBox;
use serde::{Deserialize, Serialize};

use crate::MultiresError;

/// One piece of the fine region. Each may drift with a constant `velocity` (default at
/// rest), so a region can follow a feature of the flow.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shape {
    /// An axis-aligned box `[lo, hi]` (one entry per axis).
    Box {
        /// Lower corner.
        lo: Vec<f64>,
        /// Upper corner.
        hi: Vec<f64>,
        /// Drift velocity, one entry per axis (optional).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        velocity: Option<Vec<f64>>,
    },
    /// The slab `lo <= x[axis] <= hi`, unbounded along the other axes.
    Band {
        /// The axis across the band (0 = x).
        axis: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
        /// Drift velocity, one entry per axis (optional).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        velocity: Option<Vec<f64>>,
    },
    /// A sphere (a disc in 2D).
    Sphere {
        /// Centre.
        centre: Vec<f64>,
        /// Radius.
        radius: f64,
        /// Drift velocity, one entry per axis (optional).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        velocity: Option<Vec<f64>>,
    },
}

impl Shape {
    fn velocity(&self) -> Option<&[f64]> {
        match self {
            Shape::Box { velocity, .. }
            | Shape::Band { velocity, .. }
            | Shape::Sphere { velocity, .. } => velocity.as_deref(),
        }
    }

    /// Signed distance from `x` to the surface at time `t`: positive inside.
    fn depth(&self, x: &[f64], t: f64, geometry: &PeriodicBox, scratch: &mut [f64]) -> f64 {
        let dim = x.len();
        let drift = |k: usize| self.velocity().map_or(0.0, |v| v[k] * t);
        match self {
            Shape::Box { lo, hi, .. } => {
                let mut centre = [0.0; 3];
                for k in 0..dim {
                    centre[k] = 0.5 * (lo[k] + hi[k]) + drift(k);
                }
                geometry.displacement(x, &centre[..dim], scratch);
                let mut outside = 0.0;
                let mut inside = f64::NEG_INFINITY;
                for k in 0..dim {
                    let q = scratch[k].abs() - 0.5 * (hi[k] - lo[k]);
                    outside += q.max(0.0).powi(2);
                    inside = inside.max(q);
                }
                -(outside.sqrt() + inside.min(0.0))
            }
            Shape::Band { axis, lo, hi, .. } => {
                let mut centre = [0.0; 3];
                centre[..dim].copy_from_slice(x);
                centre[*axis] = 0.5 * (lo + hi) + drift(*axis);
                geometry.displacement(x, &centre[..dim], scratch);
                0.5 * (hi - lo) - scratch[*axis].abs()
            }
            Shape::Sphere { centre, radius, .. } => {
                let mut c = [0.0; 3];
                for k in 0..dim {
                    c[k] = centre[k] + drift(k);
                }
                radius - geometry.distance_squared(x, &c[..dim]).sqrt()
            }
        }
    }

    fn check(&self, key: &str, geometry: &PeriodicBox) -> Result<(), MultiresError> {
        let dim = geometry.dim();
        let bad = |field: &str, value: String, reason: &str| MultiresError::Region {
            key: format!("{key}.{field}"),
            value,
            reason: reason.into(),
        };
        let finite = |field: &str, v: &[f64]| -> Result<(), MultiresError> {
            if v.len() != dim {
                return Err(bad(
                    field,
                    format!("{v:?}"),
                    &format!("needs {dim} entries"),
                ));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(bad(field, format!("{v:?}"), "must be finite"));
            }
            Ok(())
        };
        if let Some(v) = self.velocity() {
            finite("velocity", v)?;
        }
        match self {
            Shape::Box { lo, hi, .. } => {
                finite("lo", lo)?;
                finite("hi", hi)?;
                for k in 0..dim {
                    if hi[k] <= lo[k] {
                        return Err(bad("hi", format!("{hi:?}"), "must exceed lo on every axis"));
                    }
                    if geometry.periodic()[k] && hi[k] - lo[k] > geometry.lengths()[k] {
                        return Err(bad(
                            "hi",
                            format!("{hi:?}"),
                            "is wider than the periodic box: use a band",
                        ));
                    }
                }
            }
            Shape::Band { axis, lo, hi, .. } => {
                if *axis >= dim {
                    return Err(bad("axis", axis.to_string(), &format!("must be < {dim}")));
                }
                if !(lo.is_finite() && hi.is_finite() && hi > lo) {
                    return Err(bad("hi", hi.to_string(), "must be finite and exceed lo"));
                }
                if geometry.periodic()[*axis] && hi - lo > geometry.lengths()[*axis] {
                    return Err(bad(
                        "hi",
                        hi.to_string(),
                        "band is wider than the periodic box",
                    ));
                }
            }
            Shape::Sphere { centre, radius, .. } => {
                finite("centre", centre)?;
                if !(radius.is_finite() && *radius > 0.0) {
                    return Err(bad("radius", radius.to_string(), "must be finite and > 0"));
                }
                for k in 0..dim {
                    if geometry.periodic()[k] && 2.0 * radius > geometry.lengths()[k] {
                        return Err(bad(
                            "radius",
                            radius.to_string(),
                            "diameter exceeds the periodic box",
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// The fine region, a union of shapes, in a (periodic) box. An empty union means
/// everything is coarse.
#[derive(Clone, Debug)]
pub struct Region {
    shapes: Vec<Shape>,
    geometry: PeriodicBox,
}

impl Region {
    /// A region of `shapes` in `geometry`; `key` names the shapes in error messages.
    pub fn new(
        shapes: Vec<Shape>,
        geometry: PeriodicBox,
        key: &str,
    ) -> Result<Self, MultiresError> {
        for (i, s) in shapes.iter().enumerate() {
            s.check(&format!("{key}[{i}]"), &geometry)?;
        }
        Ok(Self { shapes, geometry })
    }

    /// The box the region lives in.
    pub fn geometry(&self) -> &PeriodicBox {
        &self.geometry
    }

    /// The shapes.
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// Depth of `x` inside the fine region at time `t`: the signed distance to the
    /// nearest interface, positive in the fine region, negative in the coarse region
    /// (`-inf` when there is no fine region). Exact for one shape and for disjoint
    /// shapes; inside overlapping shapes a lower bound.
    pub fn depth(&self, x: &[f64], t: f64) -> f64 {
        let mut scratch = [0.0; 3];
        let s = &mut scratch[..x.len()];
        self.shapes
            .iter()
            .map(|shape| shape.depth(x, t, &self.geometry, s))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// [`Region::depth`] of every particle, `positions` row-major `[n * dim]`.
    pub fn depths(&self, positions: &[f64], t: f64) -> Vec<f64> {
        positions
            .chunks_exact(self.geometry.dim())
            .map(|x| self.depth(x, t))
            .collect()
    }
}

/// Coarse score of eq. (3) of Bohaju et al. 2023: `sigmoid(f d / width)` with `f = +1` in the coarse
/// region and `-1` in the fine one and `d` the distance to the nearest interface, i.e.
/// `sigmoid(-depth / width)`: above 1/2 exactly in the coarse region. `width` sets how
/// fast the score saturates (a length; implicitly 1 in Bohaju et al. 2023).
pub fn coarse_score(depth: f64, width: f64) -> f64 {
    let z = -depth / width;
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(periodic: bool) -> PeriodicBox {
        PeriodicBox::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![periodic, periodic]).unwrap()
    }

    #[test]
    fn box_depth_is_the_signed_distance() {
        let r = Region::new(
            vec![Shape::Box {
                lo: vec![0.25, 0.25],
                hi: vec![0.75, 0.75],
                velocity: None,
            }],
            unit(false),
            "fine",
        )
        .unwrap();
        assert!((r.depth(&[0.5, 0.5], 0.0) - 0.25).abs() < 1e-15);
        assert!((r.depth(&[0.3, 0.5], 0.0) - 0.05).abs() < 1e-15);
        assert!((r.depth(&[0.1, 0.5], 0.0) + 0.15).abs() < 1e-15);
        // outside a corner: Euclidean distance to the corner
        let d = r.depth(&[0.85, 0.85], 0.0);
        assert!((d + 0.1 * 2f64.sqrt()).abs() < 1e-15, "{d}");
        assert_eq!(r.depth(&[0.75, 0.5], 0.0), 0.0);
    }

    #[test]
    fn periodic_shapes_wrap() {
        // a band across the periodic seam and a disc centred on a corner
        let band = Region::new(
            vec![Shape::Band {
                axis: 0,
                lo: 0.9,
                hi: 1.1,
                velocity: None,
            }],
            unit(true),
            "fine",
        )
        .unwrap();
        assert!((band.depth(&[0.05, 0.3], 0.0) - 0.05).abs() < 1e-15);
        assert!((band.depth(&[0.95, 0.3], 0.0) - 0.05).abs() < 1e-15);
        assert!((band.depth(&[0.5, 0.3], 0.0) + 0.4).abs() < 1e-15);
        let disc = Region::new(
            vec![Shape::Sphere {
                centre: vec![0.0, 0.0],
                radius: 0.2,
                velocity: None,
            }],
            unit(true),
            "fine",
        )
        .unwrap();
        assert!((disc.depth(&[0.95, 0.95], 0.0) - (0.2 - 0.05 * 2f64.sqrt())).abs() < 1e-15);
    }

    #[test]
    fn a_drifting_region_moves_with_its_velocity() {
        let r = Region::new(
            vec![Shape::Band {
                axis: 0,
                lo: 0.2,
                hi: 0.4,
                velocity: Some(vec![0.5, 0.0]),
            }],
            unit(true),
            "fine",
        )
        .unwrap();
        assert!(r.depth(&[0.3, 0.5], 0.0) > 0.0);
        assert!(r.depth(&[0.3, 0.5], 1.0) < 0.0);
        assert!((r.depth(&[0.8, 0.5], 1.0) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn union_and_empty_region() {
        let g = unit(false);
        let empty = Region::new(vec![], g.clone(), "fine").unwrap();
        assert_eq!(empty.depth(&[0.5, 0.5], 0.0), f64::NEG_INFINITY);
        assert_eq!(coarse_score(empty.depth(&[0.5, 0.5], 0.0), 0.1), 1.0);
        let two = Region::new(
            vec![
                Shape::Sphere {
                    centre: vec![0.2, 0.5],
                    radius: 0.1,
                    velocity: None,
                },
                Shape::Sphere {
                    centre: vec![0.8, 0.5],
                    radius: 0.1,
                    velocity: None,
                },
            ],
            g,
            "fine",
        )
        .unwrap();
        assert!((two.depth(&[0.5, 0.5], 0.0) + 0.2).abs() < 1e-15);
        assert!((two.depth(&[0.8, 0.5], 0.0) - 0.1).abs() < 1e-15);
    }

    #[test]
    fn coarse_score_is_a_sigmoid_of_the_signed_distance() {
        assert_eq!(coarse_score(0.0, 1.0), 0.5);
        assert!(coarse_score(-0.1, 0.05) > 0.88 && coarse_score(0.1, 0.05) < 0.12);
        assert!((coarse_score(-0.3, 0.1) + coarse_score(0.3, 0.1) - 1.0).abs() < 1e-15);
        // no overflow far from the interface
        assert_eq!(coarse_score(1e6, 1e-3), 0.0);
        assert_eq!(coarse_score(-1e6, 1e-3), 1.0);
    }

    #[test]
    fn bad_shapes_name_the_key_and_value() {
        let g = unit(true);
        let cases = [
            (
                Shape::Box {
                    lo: vec![0.5, 0.5],
                    hi: vec![0.4, 0.9],
                    velocity: None,
                },
                "fine[0].hi",
            ),
            (
                Shape::Box {
                    lo: vec![0.5],
                    hi: vec![0.6],
                    velocity: None,
                },
                "fine[0].lo",
            ),
            (
                Shape::Band {
                    axis: 2,
                    lo: 0.1,
                    hi: 0.2,
                    velocity: None,
                },
                "fine[0].axis",
            ),
            (
                Shape::Sphere {
                    centre: vec![0.5, 0.5],
                    radius: -1.0,
                    velocity: None,
                },
                "fine[0].radius",
            ),
            (
                Shape::Sphere {
                    centre: vec![0.5, 0.5],
                    radius: 0.6,
                    velocity: None,
                },
                "fine[0].radius",
            ),
            (
                Shape::Sphere {
                    centre: vec![0.5, f64::NAN],
                    radius: 0.1,
                    velocity: None,
                },
                "fine[0].centre",
            ),
            (
                Shape::Band {
                    axis: 0,
                    lo: 0.1,
                    hi: 0.2,
                    velocity: Some(vec![1.0]),
                },
                "fine[0].velocity",
            ),
        ];
        for (shape, key) in cases {
            let e = Region::new(vec![shape.clone()], g.clone(), "fine")
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{shape:?}: {e}");
        }
    }
}
