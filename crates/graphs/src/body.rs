//! Solid bodies inside the fluid (a disc or sphere, an axis-aligned block), as geometry: the
//! signed distance from a point to a body's surface and the outward normal there, on the
//! host and as tensor operations. The solver's walls name these shapes (with their slip
//! condition), and the learned simulator's featurizer reads the same geometry from the
//! dataset, so both see one surface.
//!
//! Distances are taken to the body's nearest periodic image: the minimum image of the point
//! relative to the body's centre. That is the nearest image of the surface wherever the
//! surface is within `reach` of the point, as long as on every periodic axis the body's half
//! extent plus `reach` is at most half the box ([`SolidBody::validate`] checks it): the
//! surface point nearest to the point then belongs to the image whose centre is within half
//! a box of it.

use burn::tensor::{Tensor, TensorData};
use mrflow_io::Invalid;
use serde::{Deserialize, Serialize};

use crate::geometry::{PeriodicBox, min_image};
use crate::tensor::BoxRows;

/// A fixed solid body, as a shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SolidBody {
    /// A disc (2D) or sphere (3D): the points within `radius` of `centre`.
    #[serde(alias = "sphere")]
    Disc {
        /// The centre, one coordinate per axis.
        centre: Vec<f64>,
        /// The radius (length units).
        radius: f64,
    },
    /// An axis-aligned box `[lo, hi]`.
    Block {
        /// The lower corner.
        lo: Vec<f64>,
        /// The upper corner.
        hi: Vec<f64>,
    },
}

/// The signed distance from a point to a body's surface (negative inside the body) and the
/// outward unit normal of the surface at its nearest point (the gradient of the signed
/// distance; `dim` entries, the rest zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    /// Signed distance (length units), negative inside.
    pub distance: f64,
    /// Outward unit normal at the nearest surface point.
    pub normal: [f64; 3],
}

impl SolidBody {
    /// The spatial dimension the body is given in.
    pub fn dim(&self) -> usize {
        match self {
            Self::Disc { centre, .. } => centre.len(),
            Self::Block { lo, .. } => lo.len(),
        }
    }

    /// The centre and the half extent per axis.
    fn centre_and_half(&self) -> (Vec<f64>, Vec<f64>) {
        match self {
            Self::Disc { centre, radius } => (centre.clone(), vec![*radius; centre.len()]),
            Self::Block { lo, hi } => (
                lo.iter().zip(hi).map(|(l, h)| 0.5 * (l + h)).collect(),
                lo.iter().zip(hi).map(|(l, h)| 0.5 * (h - l)).collect(),
            ),
        }
    }

    /// Checks the body in `bx` for distances up to `reach` (keys relative: `centre`,
    /// `radius`, `lo`, `hi`).
    ///
    /// # Errors
    /// Coordinates that do not match the box's dimension or are not finite, a radius that is
    /// not positive, a block with `lo >= hi` on an axis, or a body too large for its nearest
    /// periodic image to be the nearest surface (see the module documentation).
    pub fn validate(&self, bx: &PeriodicBox, reach: f64) -> Result<(), Invalid> {
        let dim = bx.dim();
        let coords = |key: &str, v: &[f64]| -> Result<(), Invalid> {
            Invalid::check(
                v.len() == dim && v.iter().all(|c| c.is_finite()),
                key,
                format!("{v:?}"),
                format!("needs {dim} finite coordinates"),
            )
        };
        match self {
            Self::Disc { centre, radius } => {
                coords("centre", centre)?;
                Invalid::positive("radius", *radius)?;
            }
            Self::Block { lo, hi } => {
                coords("lo", lo)?;
                coords("hi", hi)?;
                for (a, (l, h)) in lo.iter().zip(hi).enumerate() {
                    Invalid::check(
                        l < h,
                        "hi",
                        format!("{hi:?}"),
                        format!("must exceed lo = {lo:?} on axis {a}"),
                    )?;
                }
            }
        }
        let (key, value) = match self {
            Self::Disc { radius, .. } => ("radius", radius.to_string()),
            Self::Block { hi, .. } => ("hi", format!("{hi:?}")),
        };
        let (_, half) = self.centre_and_half();
        for (a, h) in half.iter().enumerate() {
            let limit = 0.5 * bx.lengths()[a];
            let span = h + reach;
            Invalid::check(
                !bx.periodic()[a] || span <= limit,
                key,
                &value,
                format!(
                    "half the body's extent plus the reach {reach} is {span}, more than half \
                     the periodic axis {a} ({limit}): its nearest image is not the nearest \
                     surface"
                ),
            )?;
        }
        Ok(())
    }

    /// The surface seen from `x` (length `dim`) in `bx`.
    pub fn surface(&self, x: &[f64], bx: &PeriodicBox) -> Surface {
        let dim = self.dim();
        let (centre, half) = self.centre_and_half();
        let mut q = [0.0; 3];
        for a in 0..dim {
            q[a] = min_image(x[a] - centre[a], bx.lengths()[a], bx.periodic()[a]);
        }
        let mut normal = [0.0; 3];
        match self {
            Self::Disc { radius, .. } => {
                let r = q[..dim].iter().map(|c| c * c).sum::<f64>().sqrt();
                for a in 0..dim {
                    normal[a] = if r > 0.0 {
                        q[a] / r
                    } else if a == 0 {
                        1.0
                    } else {
                        0.0
                    };
                }
                Surface {
                    distance: r - radius,
                    normal,
                }
            }
            Self::Block { .. } => {
                let excess: Vec<f64> = (0..dim).map(|a| q[a].abs() - half[a]).collect();
                let sign = |a: usize| if q[a] >= 0.0 { 1.0 } else { -1.0 };
                if excess.iter().any(|&e| e > 0.0) {
                    let out: Vec<f64> = excess.iter().map(|e| e.max(0.0)).collect();
                    let d = out.iter().map(|e| e * e).sum::<f64>().sqrt();
                    for a in 0..dim {
                        normal[a] = sign(a) * out[a] / d;
                    }
                    Surface {
                        distance: d,
                        normal,
                    }
                } else {
                    // inside: the nearest face is the axis with the largest excess (the
                    // first of equals)
                    let mut best = 0;
                    for a in 1..dim {
                        if excess[a] > excess[best] {
                            best = a;
                        }
                    }
                    normal[best] = sign(best);
                    Surface {
                        distance: excess[best],
                        normal,
                    }
                }
            }
        }
    }

    /// [`SolidBody::surface`] of every row of `x` as tensors: the signed distance `[n, 1]`
    /// and the outward normal `[n, dim]`, in `x`'s precision. `rows` is the box of `x`.
    ///
    /// # Shapes
    /// - `x`: `[n, dim]`.
    pub fn surface_rows(&self, x: Tensor<2>, rows: &BoxRows) -> (Tensor<2>, Tensor<2>) {
        let [n, dim] = x.dims();
        let device = x.device();
        let dtype = x.dtype();
        let row =
            |v: Vec<f64>| Tensor::<2>::from_data(TensorData::new(v, [1, dim]), (&device, dtype));
        let (centre, half) = self.centre_and_half();
        let q = rows.minimum_image(x - row(centre)); // [n, d]
        match self {
            Self::Disc { radius, .. } => {
                let r = q.clone().powi_scalar(2).sum_dim(1).sqrt(); // [n, 1]
                // the centre itself gets the first axis, as on the host
                let mut first = vec![0.0; dim];
                first[0] = 1.0;
                let at_centre = r.clone().equal_elem(0.0).expand([n, dim]);
                let normal = (q / r.clone().clamp_min(f64::MIN_POSITIVE))
                    .mask_where(at_centre, row(first).expand([n, dim]));
                (r - *radius, normal)
            }
            Self::Block { .. } => {
                let sign = q.clone().greater_equal_elem(0.0).float().cast(dtype) * 2.0 - 1.0;
                let excess = q.abs() - row(half); // [n, d]
                let out = excess.clone().clamp_min(0.0);
                let d_out = out.clone().powi_scalar(2).sum_dim(1).sqrt(); // [n, 1]
                let normal_out = sign.clone() * out / d_out.clone().clamp_min(f64::MIN_POSITIVE);
                let (d_in, best) = excess.clone().max_dim_with_indices(1); // [n, 1] each
                let axes = Tensor::<1, burn::tensor::Int>::arange(0..dim as i64, &device)
                    .reshape([1, dim])
                    .expand([n, dim]);
                let normal_in = axes.equal(best.expand([n, dim])).float().cast(dtype) * sign;
                let outside = excess.greater_elem(0.0).any_dim(1); // [n, 1]
                let distance = d_in.mask_where(outside.clone(), d_out);
                let normal = normal_in.mask_where(outside.expand([n, dim]), normal_out);
                (distance, normal)
            }
        }
    }
}

/// Checks each of `bodies` in `bx` for distances up to `reach` ([`SolidBody::validate`]);
/// keys are relative to the list (`[k].radius`).
///
/// # Errors
/// The first body's error that [`SolidBody::validate`] finds.
pub fn validate_bodies(bodies: &[SolidBody], bx: &PeriodicBox, reach: f64) -> Result<(), Invalid> {
    for (k, body) in bodies.iter().enumerate() {
        body.validate(bx, reach)
            .map_err(|e| e.within(&format!("[{k}]")))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{DType, Device};

    fn random_points(n: usize, bx: &PeriodicBox, seed: u64) -> Vec<[f64; 3]> {
        // a small LCG: the test needs spread points, not statistics
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| {
                let mut p = [0.0; 3];
                for (a, c) in p.iter_mut().enumerate().take(bx.dim()) {
                    *c = bx.lo()[a] + next() * bx.lengths()[a];
                }
                p
            })
            .collect()
    }

    /// Points on the surface of `body`, about `spacing` apart.
    fn surface_samples(body: &SolidBody, spacing: f64) -> Vec<[f64; 3]> {
        let mut pts = Vec::new();
        match body {
            SolidBody::Disc { centre, radius } if centre.len() == 2 => {
                let k = (std::f64::consts::TAU * radius / spacing).ceil() as usize;
                for i in 0..k {
                    let t = std::f64::consts::TAU * i as f64 / k as f64;
                    pts.push([
                        centre[0] + radius * t.cos(),
                        centre[1] + radius * t.sin(),
                        0.0,
                    ]);
                }
            }
            SolidBody::Disc { centre, radius } => {
                let k = (std::f64::consts::PI * radius / spacing).ceil() as usize;
                for i in 0..=k {
                    let th = std::f64::consts::PI * i as f64 / k as f64;
                    let m = ((std::f64::consts::TAU * radius * th.sin() / spacing).ceil() as usize)
                        .max(1);
                    for j in 0..m {
                        let ph = std::f64::consts::TAU * j as f64 / m as f64;
                        pts.push([
                            centre[0] + radius * th.sin() * ph.cos(),
                            centre[1] + radius * th.sin() * ph.sin(),
                            centre[2] + radius * th.cos(),
                        ]);
                    }
                }
            }
            SolidBody::Block { lo, hi } => {
                // a grid over the block's bounding box, kept where a coordinate is on a face
                let dim = lo.len();
                let k: Vec<usize> = (0..dim)
                    .map(|a| ((hi[a] - lo[a]) / spacing).ceil() as usize)
                    .collect();
                let total: usize = k.iter().map(|m| m + 1).product();
                for flat in 0..total {
                    let mut rest = flat;
                    let mut p = [0.0; 3];
                    let mut on_face = false;
                    for a in 0..dim {
                        let i = rest % (k[a] + 1);
                        rest /= k[a] + 1;
                        p[a] = lo[a] + (hi[a] - lo[a]) * i as f64 / k[a] as f64;
                        on_face |= i == 0 || i == k[a];
                    }
                    if on_face {
                        pts.push(p);
                    }
                }
            }
        }
        pts
    }

    fn inside(body: &SolidBody, x: &[f64], bx: &PeriodicBox) -> bool {
        // the body and its periodic images, by brute force over neighbouring images
        let dim = bx.dim();
        let shifts: Vec<Vec<f64>> = (0..3usize.pow(dim as u32))
            .map(|k| {
                (0..dim)
                    .map(|a| {
                        let s = (k / 3usize.pow(a as u32)) % 3;
                        if bx.periodic()[a] {
                            (s as f64 - 1.0) * bx.lengths()[a]
                        } else if s == 1 {
                            0.0
                        } else {
                            f64::NAN
                        }
                    })
                    .collect()
            })
            .filter(|s: &Vec<f64>| s.iter().all(|c| c.is_finite()))
            .collect();
        shifts.iter().any(|s| match body {
            SolidBody::Disc { centre, radius } => {
                (0..dim)
                    .map(|a| (x[a] + s[a] - centre[a]).powi(2))
                    .sum::<f64>()
                    < radius * radius
            }
            SolidBody::Block { lo, hi } => {
                (0..dim).all(|a| x[a] + s[a] > lo[a] && x[a] + s[a] < hi[a])
            }
        })
    }

    /// Whether two faces of a block are within `margin` of equally near to the inside point `x`.
    fn two_faces_as_near(body: &SolidBody, x: &[f64], bx: &PeriodicBox, margin: f64) -> bool {
        let SolidBody::Block { .. } = body else {
            return false;
        };
        let (centre, half) = body.centre_and_half();
        let mut gaps: Vec<f64> = (0..bx.dim())
            .map(|a| half[a] - min_image(x[a] - centre[a], bx.lengths()[a], bx.periodic()[a]).abs())
            .collect();
        gaps.sort_by(f64::total_cmp);
        gaps[1] - gaps[0] < margin
    }

    fn bodies_and_boxes() -> Vec<(SolidBody, PeriodicBox)> {
        let channel = PeriodicBox::new(vec![0.0, 0.0], vec![4.0, 2.0], vec![true, false]).unwrap();
        let cube = PeriodicBox::new(vec![0.0; 3], vec![2.0; 3], vec![true, true, true]).unwrap();
        vec![
            // a disc near the periodic face: its images are seen across it
            (
                SolidBody::Disc {
                    centre: vec![0.3, 1.0],
                    radius: 0.5,
                },
                channel.clone(),
            ),
            (
                SolidBody::Block {
                    lo: vec![3.5, 0.4],
                    hi: vec![4.3, 1.1],
                },
                channel,
            ),
            (
                SolidBody::Disc {
                    centre: vec![1.0, 0.2, 1.0],
                    radius: 0.4,
                },
                cube.clone(),
            ),
            (
                SolidBody::Block {
                    lo: vec![0.2, 0.5, 1.6],
                    hi: vec![0.9, 1.0, 2.3],
                },
                cube,
            ),
        ]
    }

    #[test]
    fn the_surface_distance_and_normal_match_brute_force() {
        for (body, bx) in bodies_and_boxes() {
            let dim = bx.dim();
            let spacing = if dim == 2 { 2e-4 } else { 4e-3 };
            let samples = surface_samples(&body, spacing);
            body.validate(&bx, 0.3).expect("valid body");
            let mut inside_points = 0;
            for x in random_points(300, &bx, 7) {
                let s = body.surface(&x[..dim], &bx);
                // the nearest sample over all periodic images of the surface
                let (mut best, mut best_d) = ([0.0; 3], f64::INFINITY);
                for p in &samples {
                    let mut d = [0.0; 3];
                    bx.displacement(&x[..dim], &p[..dim], &mut d[..dim]);
                    let r = d[..dim].iter().map(|c| c * c).sum::<f64>().sqrt();
                    if r < best_d {
                        (best, best_d) = (d, r);
                    }
                }
                let inside = inside(&body, &x[..dim], &bx);
                inside_points += usize::from(inside);
                let want = if inside { -best_d } else { best_d };
                assert!(
                    (s.distance - want).abs() < spacing,
                    "{body:?} at {x:?}: distance {} vs brute force {want}",
                    s.distance
                );
                // the outward normal: from the surface to the point outside, from the point
                // to the surface inside (where two faces of a block are about as near, the
                // sampled nearest point may be on either: not checked)
                if best_d > 0.05 && !(inside && two_faces_as_near(&body, &x[..dim], &bx, 0.01)) {
                    let sign = if inside { -1.0 } else { 1.0 };
                    for (a, b) in best.iter().enumerate().take(dim) {
                        let want = sign * b / best_d;
                        assert!(
                            (s.normal[a] - want).abs() < 2.0 * spacing / best_d,
                            "{body:?} at {x:?}: normal {:?} vs {want} on axis {a}",
                            s.normal
                        );
                    }
                }
            }
            assert!(
                inside_points >= 5,
                "{body:?}: only {inside_points} points inside"
            );
        }
    }

    #[test]
    fn the_tensor_surface_is_the_host_surface() {
        let device = Device::flex();
        for (body, bx) in bodies_and_boxes() {
            let dim = bx.dim();
            // points spread over the box, plus the centre of the body
            let mut pts = random_points(500, &bx, 11);
            let (centre, _) = body.centre_and_half();
            let mut c = [0.0; 3];
            c[..dim].copy_from_slice(&centre);
            pts.push(c);
            let flat: Vec<f64> = pts.iter().flat_map(|p| p[..dim].to_vec()).collect();
            let x = Tensor::<2>::from_data(
                TensorData::new(flat, [pts.len(), dim]),
                (&device, DType::F64),
            );
            let rows = BoxRows::new(&bx, &device, DType::F64);
            let (d, n) = body.surface_rows(x, &rows);
            let d: Vec<f64> = d.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
            let n: Vec<f64> = n.into_data().convert::<f64>().try_to_vec::<f64>().unwrap();
            for (i, p) in pts.iter().enumerate() {
                let s = body.surface(&p[..dim], &bx);
                assert!(
                    (d[i] - s.distance).abs() < 1e-12,
                    "{body:?} point {i}: {} vs {}",
                    d[i],
                    s.distance
                );
                for a in 0..dim {
                    assert!(
                        (n[i * dim + a] - s.normal[a]).abs() < 1e-12,
                        "{body:?} point {i}: normal {:?} vs {:?}",
                        &n[i * dim..(i + 1) * dim],
                        s.normal
                    );
                }
            }
        }
    }

    #[test]
    fn a_body_too_large_for_its_periodic_box_is_refused() {
        let bx = PeriodicBox::new(vec![0.0, 0.0], vec![2.0, 2.0], vec![true, false]).unwrap();
        let disc = SolidBody::Disc {
            centre: vec![1.0, 1.0],
            radius: 0.8,
        };
        disc.validate(&bx, 0.2).expect("0.8 + 0.2 is half the box");
        let e = disc.validate(&bx, 0.3).unwrap_err();
        assert_eq!(e.key, "radius");
        assert!(e.reason.contains("axis 0"), "{e:?}");
        // an open axis has no images
        let bx = PeriodicBox::new(vec![0.0, 0.0], vec![2.0, 2.0], vec![false, false]).unwrap();
        disc.validate(&bx, 0.3).expect("no periodic axis");
        let e = SolidBody::Block {
            lo: vec![0.5, 0.5],
            hi: vec![0.5, 1.0],
        }
        .validate(&bx, 0.1)
        .unwrap_err();
        assert_eq!(e.key, "hi");
        let e = SolidBody::Disc {
            centre: vec![1.0],
            radius: 0.5,
        }
        .validate(&bx, 0.1)
        .unwrap_err();
        assert_eq!(e.key, "centre");
    }
}
