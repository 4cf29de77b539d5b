//! The host force loop of both solvers: summation density (eq. 10; in dual resolution the
//! continuity equation, reset by eq. 11), the Tait pressure (eq. 13), the transport-velocity shift (Adami et al.
//! 2013) and the momentum equation (eq. 12), one pass each over the neighbours of every
//! particle, rayon across particles, no per-edge temporaries. Equation numbers are those of
//! Bohaju et al. 2023, appendix F (`docs/equations.md`).
//!
//! What differs between resolution modes is a [`PairRule`](crate::forces::PairRule): which kernel a pair uses and
//! the pair weight of eq. (12); the dual-resolution solver also passes the density it
//! integrates ([`DensityFrom`](crate::forces::DensityFrom)). [`Uniform`](crate::forces::Uniform) is the single-resolution rule, [`TwoLevels`](crate::forces::TwoLevels)
//! the dual-resolution one; the single-resolution fused engine and the dual-resolution
//! solver both call [`evaluate`](crate::forces::evaluate).

use mrflow_graphs::{NeighborList, Real, min_image_within};
use rayon::prelude::*;

use crate::kernel::QuinticKernel;
use crate::physics::Physics;

/// A kernel with its squared support and its value at zero in the arithmetic `T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairKernel<T> {
    /// The kernel.
    pub kernel: QuinticKernel,
    /// `(3h)^2` in `T`.
    support2: T,
    /// `W(0)` in `T` (evaluated in `f64`).
    w0: T,
}

impl<T: Real> PairKernel<T> {
    /// `kernel` in the arithmetic `T`.
    pub fn new(kernel: QuinticKernel) -> Self {
        Self {
            support2: T::of(kernel.support() * kernel.support()),
            w0: T::of(kernel.w(0.0)),
            kernel,
        }
    }
}

/// How two particles interact in one resolution mode.
pub trait PairRule<T: Real>: Sync {
    /// The kernel of particle `i`'s own term in its density.
    fn self_kernel(&self, i: usize) -> &PairKernel<T>;
    /// The kernel of the pair `(i, j)`.
    fn kernel(&self, i: usize, j: usize) -> &PairKernel<T>;
    /// The pair weight of eq. (12) (and of the transport-velocity shift).
    fn weight(vol_i: T, vol_j: T) -> T;
    /// Whether particles `i` and `j` have one smoothing length.
    fn same_size(&self, i: usize, j: usize) -> bool;
}

/// Single resolution: one kernel, the weight `V_i^2 + V_j^2` of eq. (12), density eq. (10).
#[derive(Clone, Copy, Debug)]
pub struct Uniform<T> {
    kernel: PairKernel<T>,
}

impl<T: Real> Uniform<T> {
    /// The rule of `kernel`.
    pub fn new(kernel: QuinticKernel) -> Self {
        Self {
            kernel: PairKernel::new(kernel),
        }
    }
}

impl<T: Real> PairRule<T> for Uniform<T> {
    #[inline(always)]
    fn self_kernel(&self, _: usize) -> &PairKernel<T> {
        &self.kernel
    }

    #[inline(always)]
    fn kernel(&self, _: usize, _: usize) -> &PairKernel<T> {
        &self.kernel
    }

    #[inline(always)]
    fn weight(vol_i: T, vol_j: T) -> T {
        vol_i * vol_i + vol_j * vol_j
    }

    #[inline(always)]
    fn same_size(&self, _: usize, _: usize) -> bool {
        true
    }
}

/// Dual resolution (Hu et al. 2017): fine particles of smoothing length `h`, coarse ones
/// of `2h`, pairs with `W(r, h_ij)`, `h_ij = (h_i + h_j)/2`, and the pair
/// weight `2 V_i V_j` instead of eq. (12)'s `V_i^2 + V_j^2`.
///
/// The two weights are equal for equal volumes, but where a fine particle (volume `V`)
/// meets a coarse one (`4 V` in 2D) only `sum_j V_j grad W_ij` vanishes for a uniform
/// state, so with the original weight a constant (background) pressure pushes particles
/// across the interface. Both are antisymmetric in the pair, so momentum stays exact.
/// Measured on the crossing RPF scene at dx = 0.025: profile error at t = 1 of 6.4% with
/// `V_i^2 + V_j^2`, 0.7% with `2 V_i V_j` (README, dual resolution).
#[derive(Clone, Copy, Debug)]
pub struct TwoLevels<'a, T> {
    /// Fine-fine, fine-coarse and coarse-coarse kernels.
    kernels: [PairKernel<T>; 3],
    coarse: &'a [bool],
}

impl<'a, T: Real> TwoLevels<'a, T> {
    /// The rule for particles flagged `coarse`, fine smoothing length `h_fine`.
    pub fn new(dim: usize, h_fine: f64, coarse: &'a [bool]) -> Self {
        let k = |h| PairKernel::new(QuinticKernel::new(dim, h));
        Self {
            kernels: [k(h_fine), k(1.5 * h_fine), k(2.0 * h_fine)],
            coarse,
        }
    }

    #[inline(always)]
    fn level(&self, i: usize) -> usize {
        usize::from(self.coarse[i])
    }
}

impl<T: Real> PairRule<T> for TwoLevels<'_, T> {
    #[inline(always)]
    fn self_kernel(&self, i: usize) -> &PairKernel<T> {
        &self.kernels[2 * self.level(i)]
    }

    #[inline(always)]
    fn kernel(&self, i: usize, j: usize) -> &PairKernel<T> {
        &self.kernels[self.level(i) + self.level(j)]
    }

    #[inline(always)]
    fn weight(vol_i: T, vol_j: T) -> T {
        T::of(2.0) * vol_i * vol_j
    }

    #[inline(always)]
    fn same_size(&self, i: usize, j: usize) -> bool {
        self.coarse[i] == self.coarse[j]
    }
}

/// The particle state a force evaluation reads, row-major `[n * dim]` (`[n]` for masses).
#[derive(Clone, Copy, Debug)]
pub struct State<'a, T> {
    /// Positions inside the box.
    pub positions: &'a [T],
    /// Velocities.
    pub velocities: &'a [T],
    /// Masses.
    pub mass: &'a [T],
}

/// The wall particles of an evaluation ([`crate::walls`]): particles `first..` of the
/// state are walls, in `T`.
#[derive(Clone, Debug, PartialEq)]
pub struct WallState<T> {
    /// Index of the first wall particle; the fluid particles come before it.
    pub first: usize,
    /// `[n_wall * dim]` the velocity of each wall particle's wall.
    pub velocity: Vec<T>,
    /// `[n_wall]` whether each wall particle's wall is no-slip.
    pub no_slip: Vec<bool>,
    /// `[n_wall]` the index of each wall particle's wall (in the scene's `walls`).
    pub wall: Vec<usize>,
    /// Number of walls (one more than the largest index).
    pub walls: usize,
}

impl<T: Real> WallState<T> {
    /// The state of `walls` placed after `first` fluid particles.
    pub fn new(first: usize, walls: &crate::walls::WallParticles) -> Self {
        Self {
            first,
            velocity: walls.velocity.iter().map(|&v| T::of(v)).collect(),
            no_slip: walls.no_slip.clone(),
            wall: walls.wall.clone(),
            walls: walls.walls(),
        }
    }
}

/// Where an evaluation's fluid density comes from.
#[derive(Clone, Copy, Debug)]
pub enum DensityFrom<'a, T> {
    /// Eq. (10), `rho_i = sum_j m_j W_ij`, at the evaluated positions.
    Summation,
    /// These densities as they are (integrated by the continuity equation); the evaluation
    /// also returns their rate ([`Forces::density_rate`]), with a density diffusion term
    /// of coefficient `diffusion` = `delta c0` (zero: none; the term is in the continuity
    /// equation's rate, `docs/equations.md`).
    Integrated {
        /// `[n]` the densities.
        rho: &'a [T],
        /// `delta c0`, the diffusion term's coefficient without the pair's `h`.
        diffusion: T,
        /// Eq. (10) instead, at the evaluated positions, at each fluid particle whose
        /// support holds only particles of its own size (walls included): there eq. (10)
        /// is the particles' own density, while the integrated one drifts from it
        /// ([`Forces::summed`] flags them; their rate is not computed and is zero).
        summed_where_uniform: bool,
    },
}

/// What one evaluation computes.
#[derive(Clone, Debug, PartialEq)]
pub struct Forces<T> {
    /// `[n]` density.
    pub density: Vec<T>,
    /// `[n]` the continuity equation's `d rho / dt` (zero for wall particles), with
    /// [`DensityFrom::Integrated`]; `None` otherwise.
    pub density_rate: Option<Vec<T>>,
    /// `[n]` whether each particle's density is eq. (10) of this evaluation rather than
    /// the one given (`summed_where_uniform`); empty otherwise.
    pub summed: Vec<bool>,
    /// `[n * dim]` acceleration, body force included.
    pub acceleration: Vec<T>,
    /// `[n * dim]` transport-velocity shift `tau b`; `None` without a transport velocity.
    pub shift: Option<Vec<T>>,
    /// `[walls * dim]` the force the fluid exerts on each wall (the negative of the wall
    /// particles' pair terms on their fluid neighbours), when asked for
    /// ([`evaluate_measuring_walls`]); empty otherwise.
    pub wall_force: Vec<f64>,
}

/// The pair geometry of one evaluation: minimum-image offsets in `T`.
struct Pairs<'a, T, const D: usize> {
    pos: &'a [T],
    lengths: [T; D],
    quarters: [T; D],
    periodic: [bool; D],
}

impl<'a, T: Real, const D: usize> Pairs<'a, T, D> {
    fn of(physics: &Physics, pos: &'a [T]) -> Self {
        let g = &physics.geometry;
        Self {
            pos,
            lengths: std::array::from_fn(|k| T::of(g.lengths()[k])),
            quarters: std::array::from_fn(|k| T::QUARTER * T::of(g.lengths()[k])),
            periodic: std::array::from_fn(|k| g.periodic()[k]),
        }
    }

    /// `x_i - x_j` (minimum image) and its squared length.
    #[inline(always)]
    fn offset(&self, i: usize, j: usize) -> ([T; D], T) {
        let mut d = [T::zero(); D];
        let mut r2 = T::zero();
        for (k, dk) in d.iter_mut().enumerate() {
            let x = min_image_within(
                self.pos[i * D + k] - self.pos[j * D + k],
                self.lengths[k],
                self.quarters[k],
                self.periodic[k],
            );
            *dk = x;
            r2 = r2 + x * x;
        }
        (d, r2)
    }
}

/// Density, pressure, shift and acceleration at `state`, with the pairs listed in `nl`
/// (every pair within the kernel support must be listed), the density as `from` says.
/// (Eq. 11, the dual solver's periodic reset, is [`normalised_density`]: as every
/// evaluation's density it would not follow compression.)
///
/// # Panics
/// If the arrays disagree in length (a programming error of the caller).
pub fn evaluate<T: Real, R: PairRule<T>>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
    from: DensityFrom<'_, T>,
) -> Forces<T> {
    evaluate_with_walls(physics, rule, nl, state, from, None)
}

/// [`evaluate`] with wall particles (the tail of `state`, from `walls.first`): fluid
/// densities by summation over fluid and wall particles; each wall particle's pressure
/// extrapolated from its fluid neighbours with the body force, its density from the
/// inverse equation of state, and the velocity the viscous term sees
/// `2 u_wall - (fluid average)` at a no-slip wall (no viscous term at a free-slip one;
/// Adami, Hu & Adams 2012, [`crate::walls`]). Wall particles get zero acceleration and
/// shift: they do not move.
///
/// # Panics
/// If the arrays disagree in length (a programming error of the caller).
pub fn evaluate_with_walls<T: Real, R: PairRule<T>>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
    from: DensityFrom<'_, T>,
    walls: Option<&WallState<T>>,
) -> Forces<T> {
    match physics.dim {
        2 => evaluate_d::<T, R, 2>(physics, rule, nl, state, from, walls, false),
        _ => evaluate_d::<T, R, 3>(physics, rule, nl, state, from, walls, false),
    }
}

/// [`evaluate_with_walls`] that also sums, per wall, the force the fluid exerts on it
/// ([`Forces::wall_force`]): the negative of the momentum equation's pair terms of the
/// wall's particles on their fluid neighbours, the same terms the fluid's acceleration
/// adds (pressure, viscosity, the transport velocity's), so that the wall force and the
/// fluid's momentum change from walls balance exactly.
///
/// # Panics
/// As [`evaluate_with_walls`].
pub fn evaluate_measuring_walls<T: Real, R: PairRule<T>>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
    from: DensityFrom<'_, T>,
    walls: &WallState<T>,
) -> Forces<T> {
    match physics.dim {
        2 => evaluate_d::<T, R, 2>(physics, rule, nl, state, from, Some(walls), true),
        _ => evaluate_d::<T, R, 3>(physics, rule, nl, state, from, Some(walls), true),
    }
}

fn evaluate_d<T: Real, R: PairRule<T>, const D: usize>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
    from: DensityFrom<'_, T>,
    walls: Option<&WallState<T>>,
    measure: bool,
) -> Forces<T> {
    let n = state.mass.len();
    assert!(
        state.positions.len() == n * D && state.velocities.len() == n * D,
        "forces: {n} masses but {} position and {} velocity values in {D}D",
        state.positions.len(),
        state.velocities.len()
    );
    let (given, diffusion, where_uniform) = match from {
        DensityFrom::Summation => (None, T::zero(), false),
        DensityFrom::Integrated {
            rho,
            diffusion,
            summed_where_uniform,
        } => (Some(rho), diffusion, summed_where_uniform),
    };
    assert!(
        given.is_none_or(|p| p.len() == n),
        "forces: {n} particles but {} densities given",
        given.map_or(0, <[T]>::len)
    );
    assert!(
        walls.is_none_or(|w| w.first <= n
            && w.no_slip.len() == n - w.first
            && w.velocity.len() == (n - w.first) * D),
        "forces: the wall state does not fit the {n} particles"
    );
    let pairs = Pairs::<T, D>::of(physics, state.positions);
    let first = walls.map_or(n, |w| w.first);
    let mut density = match given {
        Some(rho) => rho.to_vec(),
        None => density::<T, R, D>(rule, nl, &pairs, state.mass, None, first),
    };
    let summed = if where_uniform {
        summation_where_uniform::<T, R, D>(rule, nl, &pairs, state.mass, first, &mut density)
    } else {
        Vec::new()
    };
    let eos = physics.eos;
    if physics.free_surface {
        // a particle near the free surface misses neighbours: its sum falls below rho0,
        // which would be a tension; the surface's pressure is zero instead
        let rho0 = T::of(eos.rho0);
        density[..first]
            .par_iter_mut()
            .for_each(|r| *r = r.max(rho0));
    }
    let mut pressure: Vec<T> = density
        .par_iter()
        .map(|&r| T::of(eos.pressure(r.f64())))
        .collect();
    let moving = match walls {
        Some(w) => {
            let ghost = wall_pass::<T, R, D>(
                physics,
                rule,
                nl,
                &pairs,
                state,
                w,
                &mut density,
                &mut pressure,
            );
            Some((w, ghost))
        }
        None => None,
    };
    let shift = physics.transport.map(|tv| {
        let scale = -tv.tau * tv.pressure;
        transport_shift::<T, R, D>(rule, nl, &pairs, state.mass, &density, scale, first)
    });
    let vol: Vec<T> = state
        .mass
        .par_iter()
        .zip(&density)
        .map(|(&m, &r)| m / r)
        .collect();
    let fields = Fields {
        rho: &density,
        vol: &vol,
        pressure: &pressure,
        shift: shift.as_deref(),
        walls: moving.as_ref().map(|(w, ghost)| (*w, ghost.as_slice())),
        artificial: (physics.artificial_viscosity > 0.0).then(|| {
            let h = physics.kernel.h;
            (
                T::of(physics.artificial_viscosity * h * physics.sound_speed),
                T::of(0.01 * h * h),
            )
        }),
    };
    let acceleration = momentum::<T, R, D>(physics, rule, nl, &pairs, state, &fields);
    let density_rate = given.is_some().then(|| {
        continuity::<T, R, D>(rule, nl, &pairs, state, &fields, first, diffusion, &summed)
    });
    let wall_force = match (measure, &moving) {
        (true, Some((w, _))) => {
            wall_forces::<T, R, D>(physics, rule, nl, &pairs, state, &fields, w)
        }
        _ => Vec::new(),
    };
    Forces {
        density,
        density_rate,
        summed,
        acceleration,
        shift,
        wall_force,
    }
}

/// Eq. (10) `rho_i = sum_j m_j W_ij`, or with `previous` eq. (11), divided by
/// `sum_j V_j W_ij`; the self term included. In eq. (10) a wall neighbour (`j >= first`)
/// counts with particle `i`'s own mass, as in Adami, Hu & Adams (2012),
/// `rho_i = m_i sum_j W_ij`: the wall then reads as fluid of `i`'s density (the same sum
/// where all masses are equal). Eq. (11) leaves wall neighbours out: it is normalised, so
/// it needs no full support.
fn density<T: Real, R: PairRule<T>, const D: usize>(
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    mass: &[T],
    previous: Option<&[T]>,
    first: usize,
) -> Vec<T> {
    (0..mass.len())
        .into_par_iter()
        .map(|i| {
            let own = rule.self_kernel(i);
            let vol = |j: usize| previous.map_or(T::zero(), |rho| mass[j] / rho[j]);
            let mut num = mass[i] * own.w0;
            let mut den = vol(i) * own.w0;
            for &j in nl.senders_of(i) {
                let j = j as usize;
                if previous.is_some() && j >= first {
                    continue;
                }
                let k = rule.kernel(i, j);
                let (_, r2) = pairs.offset(i, j);
                if r2 < k.support2 {
                    let w = k.kernel.w(r2.sqrt());
                    num = num + mass[if j < first { j } else { i }] * w;
                    if previous.is_some() {
                        den = den + vol(j) * w;
                    }
                }
            }
            if previous.is_some() { num / den } else { num }
        })
        .collect()
}

/// Sets `density[i]` to eq. (10) at each fluid particle `i < first` whose support (the
/// listed neighbours within the pair's kernel support, walls included) holds only
/// particles of its own size, and returns those flags (`[n]`, walls `false`).
fn summation_where_uniform<T: Real, R: PairRule<T>, const D: usize>(
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    mass: &[T],
    first: usize,
    density: &mut [T],
) -> Vec<bool> {
    let mut summed = vec![false; mass.len()];
    density[..first]
        .par_iter_mut()
        .zip(&mut summed[..first])
        .enumerate()
        .for_each(|(i, (rho, flag))| {
            let mut sum = mass[i] * rule.self_kernel(i).w0;
            for &j in nl.senders_of(i) {
                let j = j as usize;
                let k = rule.kernel(i, j);
                let (_, r2) = pairs.offset(i, j);
                if r2 < k.support2 {
                    if !rule.same_size(i, j) {
                        return;
                    }
                    sum = sum + mass[if j < first { j } else { i }] * k.kernel.w(r2.sqrt());
                }
            }
            *rho = sum;
            *flag = true;
        });
    summed
}

/// The continuity equation `d rho_i / dt = rho_i sum_j V_j (v_i - v_j) . grad_i W_ij`,
/// `V_j = m_j / rho_j`, for the fluid particles (zero for walls): the volume form, which
/// gives `-rho div v` for a linear velocity field whatever the particles' masses, so it
/// holds across a resolution interface. With a transport velocity the particles move
/// with `v + tau b`, but the fluid is compressed by `v`: along such a path `D rho / Dt =
/// -rho div v + (tau b) . grad rho`, and the second term (the shift times the density
/// gradient) is left out. Measured on the crossing RPF scene: with `v + tau b` in this
/// sum, the shift's push at the resolution interface compresses the density there and
/// the profile error at t = 2 rose from 2.1% to 12%. A wall neighbour enters with its
/// wall's velocity.
///
/// With `diffusion = delta c0 > 0` the rate gains the density diffusion term of Molteni &
/// Colagrossi (2009), `delta h_ij c0 sum_j V_j 2 (rho_i - rho_j) (dW/dr) / r`: a Laplacian
/// of the density (Morris's form) that damps the particle-scale noise the integrated
/// density accumulates, zero on a uniform density; a wall neighbour enters with the
/// density the wall pass extrapolated. Its total `sum_i V_i D_i` vanishes pair by pair.
///
/// The particles flagged in `summed` (empty: none) took eq. (10) this evaluation; their
/// rate is left zero.
#[allow(clippy::too_many_arguments)]
fn continuity<T: Real, R: PairRule<T>, const D: usize>(
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    state: State<'_, T>,
    fields: &Fields<'_, T>,
    first: usize,
    diffusion: T,
    summed: &[bool],
) -> Vec<T> {
    let vel = state.velocities;
    let mut rate = vec![T::zero(); state.mass.len()];
    rate[..first]
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, out)| {
            if summed.get(i).copied().unwrap_or(false) {
                return;
            }
            let mut sum = T::zero();
            let mut diffused = T::zero();
            for &j in nl.senders_of(i) {
                let j = j as usize;
                let k = rule.kernel(i, j);
                let (d, r2) = pairs.offset(i, j);
                if r2 >= k.support2 || r2 == T::zero() {
                    continue;
                }
                let u_j = match fields.walls {
                    Some((w, _)) if j >= first => &w.velocity[(j - first) * D..(j - first + 1) * D],
                    _ => &vel[j * D..(j + 1) * D],
                };
                let mut vd = T::zero();
                for (kk, dk) in d.iter().enumerate() {
                    vd = vd + (vel[i * D + kk] - u_j[kk]) * *dk;
                }
                let r = r2.sqrt();
                let f = fields.vol[j] * k.kernel.dw_dr(r) / r;
                sum = sum + f * vd;
                if diffusion > T::zero() {
                    let h = T::of(k.kernel.h);
                    diffused = diffused + h * (fields.rho[i] - fields.rho[j]) * f;
                }
            }
            *out = fields.rho[i] * sum + T::of(2.0) * diffusion * diffused;
        });
    rate
}

/// The wall particles' pressure, density and ghost velocity from their fluid neighbours
/// (Adami, Hu & Adams 2012): `p_w = [sum_f p_f W_wf + sum_f rho_f g_f . x_wf W_wf] /
/// sum_f W_wf`, `rho_w` from the inverse equation of state, and the velocity the viscous
/// term reads, `2 u_wall - sum_f v_f W_wf / sum_f W_wf`, returned `[n_wall * D]`. A wall
/// particle without fluid neighbours (which no fluid particle sees either) gets the
/// reference density, its pressure and its wall's velocity.
#[allow(clippy::too_many_arguments)]
fn wall_pass<T: Real, R: PairRule<T>, const D: usize>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    state: State<'_, T>,
    walls: &WallState<T>,
    density: &mut [T],
    pressure: &mut [T],
) -> Vec<T> {
    let first = walls.first;
    let eos = physics.eos;
    let fluid_rho = &density[..first];
    let fluid_p = &pressure[..first];
    let n_wall = density.len() - first;
    // body force per fluid particle, only where one acts
    let g: Option<Vec<T>> = physics.body_force.is_some().then(|| {
        let mut g = vec![T::zero(); first * D];
        g.par_chunks_exact_mut(D).enumerate().for_each(|(f, out)| {
            physics.body_force_at(&state.positions[f * D..(f + 1) * D], out);
        });
        g
    });
    let rows: Vec<(T, T, [T; D])> = (0..n_wall)
        .into_par_iter()
        .map(|k| {
            let w = first + k;
            let (mut sw, mut sp) = (T::zero(), T::zero());
            let mut sv = [T::zero(); D];
            for &j in nl.senders_of(w) {
                let f = j as usize;
                if f >= first {
                    continue;
                }
                let kern = rule.kernel(w, f);
                let (d, r2) = pairs.offset(w, f);
                if r2 >= kern.support2 {
                    continue;
                }
                let wt = kern.kernel.w(r2.sqrt());
                let mut gd = T::zero();
                if let Some(g) = &g {
                    for (kk, dk) in d.iter().enumerate() {
                        gd = gd + g[f * D + kk] * *dk;
                    }
                }
                sw = sw + wt;
                sp = sp + (fluid_p[f] + fluid_rho[f] * gd) * wt;
                for (kk, v) in sv.iter_mut().enumerate() {
                    *v = *v + state.velocities[f * D + kk] * wt;
                }
            }
            let u = &walls.velocity[k * D..(k + 1) * D];
            if sw > T::zero() {
                let p = sp / sw;
                let rho = T::of(eos.density(p.f64()));
                let ghost = std::array::from_fn(|kk| T::of(2.0) * u[kk] - sv[kk] / sw);
                (rho, p, ghost)
            } else {
                let rho = T::of(eos.rho0);
                (
                    rho,
                    T::of(eos.pressure(eos.rho0)),
                    std::array::from_fn(|kk| u[kk]),
                )
            }
        })
        .collect();
    let mut ghost = vec![T::zero(); n_wall * D];
    for (k, (rho, p, v)) in rows.into_iter().enumerate() {
        density[first + k] = rho;
        pressure[first + k] = p;
        ghost[k * D..(k + 1) * D].copy_from_slice(&v);
    }
    ghost
}

/// The transport-velocity shift `tau b_i = -(tau p_b / m_i) sum_j w(V_i, V_j) dW/dr
/// x_ij / r` with the rule's pair weight and the volumes of `rho`; `scale = -tau p_b`.
/// Particles from `first` on (walls) get none.
fn transport_shift<T: Real, R: PairRule<T>, const D: usize>(
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    mass: &[T],
    rho: &[T],
    scale: f64,
    first: usize,
) -> Vec<T> {
    let scale = T::of(scale);
    let mut shift = vec![T::zero(); mass.len() * D];
    shift[..first * D]
        .par_chunks_exact_mut(D)
        .enumerate()
        .for_each(|(i, s)| {
            let vol_i = mass[i] / rho[i];
            let mut f = [T::zero(); D];
            for &j in nl.senders_of(i) {
                let j = j as usize;
                let k = rule.kernel(i, j);
                let (d, r2) = pairs.offset(i, j);
                if r2 >= k.support2 || r2 == T::zero() {
                    continue;
                }
                let r = r2.sqrt();
                let coef = R::weight(vol_i, mass[j] / rho[j]) * k.kernel.dw_dr(r) / r;
                for (fk, dk) in f.iter_mut().zip(d) {
                    *fk = *fk + coef * dk;
                }
            }
            let scale = scale / mass[i];
            for (sk, fk) in s.iter_mut().zip(f) {
                *sk = scale * fk;
            }
        });
    shift
}

/// The per-particle fields the momentum equation reads.
#[derive(Clone, Copy)]
struct Fields<'a, T> {
    /// `[n]` density (wall particles': from their extrapolated pressure).
    rho: &'a [T],
    /// `[n]` volume `m / rho` with that density.
    vol: &'a [T],
    /// `[n]` pressure.
    pressure: &'a [T],
    /// `[n * D]` transport-velocity shift, if any.
    shift: Option<&'a [T]>,
    /// The walls and their ghost velocities `[n_wall * D]`, if any.
    walls: Option<(&'a WallState<T>, &'a [T])>,
    /// Artificial viscosity: `(alpha h c0, 0.01 h^2)`, if any.
    artificial: Option<(T, T)>,
}

/// Eq. (12): `a_i = 1/m_i sum_j w(V_i, V_j) dW/dr / r [-p~_ij x_ij + eta v_ij] + g_i` with
/// `p~_ij = (rho_j p_i + rho_i p_j)/(rho_i + rho_j)`, plus `(A_i + A_j)/2 . x_ij`,
/// `A = rho v (x) tau b`, when there is a transport velocity. A wall neighbour `j` enters
/// with its extrapolated pressure and density and, at a no-slip wall, its ghost velocity
/// in `v_ij` (at a free-slip wall without the viscous term); wall particles themselves
/// get zero.
fn momentum<T: Real, R: PairRule<T>, const D: usize>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    state: State<'_, T>,
    fields: &Fields<'_, T>,
) -> Vec<T> {
    let mass = state.mass;
    let first = fields.walls.map_or(mass.len(), |(w, _)| w.first);
    let eta = T::of(physics.viscosity);
    let mut acc = vec![T::zero(); mass.len() * D];
    acc[..first * D]
        .par_chunks_exact_mut(D)
        .enumerate()
        .for_each(|(i, a)| {
            let mut f = [T::zero(); D];
            for &j in nl.senders_of(i) {
                add_pair_term(
                    rule, pairs, state, fields, eta, first, i, j as usize, &mut f,
                );
            }
            let x = &state.positions[i * D..(i + 1) * D];
            let mut g = [T::zero(); D];
            physics.body_force_at(x, &mut g);
            for k in 0..D {
                a[k] = f[k] / mass[i] + g[k];
            }
            physics.add_damping(x, &state.velocities[i * D..(i + 1) * D], a);
        });
    acc
}

/// Adds to `f` the pair term of eq. (12) that neighbour `j` contributes to fluid particle
/// `i`'s `m_i a_i` (nothing outside the support or for coincident particles, where
/// `dW/dr(0) = 0`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn add_pair_term<T: Real, R: PairRule<T>, const D: usize>(
    rule: &R,
    pairs: &Pairs<'_, T, D>,
    state: State<'_, T>,
    fields: &Fields<'_, T>,
    eta: T,
    first: usize,
    i: usize,
    j: usize,
    f: &mut [T; D],
) {
    let vel = state.velocities;
    let Fields {
        rho,
        vol,
        pressure,
        shift,
        walls,
        artificial,
    } = *fields;
    let k = rule.kernel(i, j);
    let (d, r2) = pairs.offset(i, j);
    if r2 >= k.support2 || r2 == T::zero() {
        return;
    }
    let r = r2.sqrt();
    let (rho_i, p_i) = (rho[i], pressure[i]);
    let (rho_j, p_j) = (rho[j], pressure[j]);
    let p_avg = (rho_j * p_i + rho_i * p_j) / (rho_i + rho_j);
    let coef = R::weight(vol[i], vol[j]) * k.kernel.dw_dr(r) / r;
    if let Some(shift) = shift {
        let (mut sd_i, mut sd_j) = (T::zero(), T::zero());
        for (kk, dk) in d.iter().enumerate() {
            sd_i = sd_i + shift[i * D + kk] * *dk;
            sd_j = sd_j + shift[j * D + kk] * *dk;
        }
        let (a_i, a_j) = (T::HALF * rho_i * sd_i, T::HALF * rho_j * sd_j);
        for (kk, fk) in f.iter_mut().enumerate() {
            *fk = *fk + coef * (a_i * vel[i * D + kk] + a_j * vel[j * D + kk]);
        }
    }
    // a wall neighbour's viscous term reads its ghost velocity, none at free slip
    let (visc, v_j) = match walls {
        Some((w, ghost)) if j >= first => {
            let k = j - first;
            let visc = if w.no_slip[k] { eta } else { T::zero() };
            (visc, &ghost[k * D..(k + 1) * D])
        }
        _ => (eta, &vel[j * D..(j + 1) * D]),
    };
    for (kk, fk) in f.iter_mut().enumerate() {
        let v_ij = vel[i * D + kk] - v_j[kk];
        *fk = *fk + coef * (visc * v_ij - p_avg * d[kk]);
    }
    if let Some((alpha_hc, eps2)) = artificial {
        // Monaghan: approaching pairs only; a wall neighbour moves with its wall
        let u_j = match walls {
            Some((w, _)) if j >= first => &w.velocity[(j - first) * D..(j - first + 1) * D],
            _ => &vel[j * D..(j + 1) * D],
        };
        let mut approach = T::zero();
        for (kk, dk) in d.iter().enumerate() {
            approach = approach + (vel[i * D + kk] - u_j[kk]) * *dk;
        }
        if approach < T::zero() {
            let mu = approach / (r2 + eps2);
            let m = state.mass;
            let c =
                m[i] * m[j] * alpha_hc * mu * T::of(2.0) / (rho_i + rho_j) * k.kernel.dw_dr(r) / r;
            for (fk, dk) in f.iter_mut().zip(d) {
                *fk = *fk + c * dk;
            }
        }
    }
}

/// The force the fluid exerts on each wall, `[walls * D]` in f64: minus the sum of the
/// pair terms ([`add_pair_term`]) of every wall particle on each of its fluid neighbours,
/// summed per wall particle in parallel, then over the particles in index order.
fn wall_forces<T: Real, R: PairRule<T>, const D: usize>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    pairs: &Pairs<'_, T, D>,
    state: State<'_, T>,
    fields: &Fields<'_, T>,
    walls: &WallState<T>,
) -> Vec<f64> {
    let first = walls.first;
    let eta = T::of(physics.viscosity);
    let per_particle: Vec<[f64; D]> = (first..state.mass.len())
        .into_par_iter()
        .map(|w| {
            let mut total = [0.0; D];
            for &i in nl.senders_of(w) {
                let i = i as usize;
                if i >= first {
                    continue;
                }
                let mut f = [T::zero(); D];
                add_pair_term(rule, pairs, state, fields, eta, first, i, w, &mut f);
                for (t, fk) in total.iter_mut().zip(f) {
                    *t -= fk.f64();
                }
            }
            total
        })
        .collect();
    let mut out = vec![0.0; walls.walls * D];
    for (k, f) in per_particle.iter().enumerate() {
        let g = walls.wall[k];
        for (o, fk) in out[g * D..(g + 1) * D].iter_mut().zip(f) {
            *o += fk;
        }
    }
    out
}

/// Eq. (10) alone, `rho_i = sum_j m_j W_ij` with the rule's kernels.
pub fn summation_density<T: Real, R: PairRule<T>>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
) -> Vec<T> {
    fn run<T: Real, R: PairRule<T>, const D: usize>(
        physics: &Physics,
        rule: &R,
        nl: &NeighborList,
        state: State<'_, T>,
    ) -> Vec<T> {
        let pairs = Pairs::<T, D>::of(physics, state.positions);
        density::<T, R, D>(rule, nl, &pairs, state.mass, None, state.mass.len())
    }
    match physics.dim {
        2 => run::<T, R, 2>(physics, rule, nl, state),
        _ => run::<T, R, 3>(physics, rule, nl, state),
    }
}

/// Eq. (11) alone, `rho_i = sum_j m_j W_ij / sum_j V_j W_ij` with the volumes
/// `V_j = m_j / rho_j` of `rho`, over the fluid particles `..first` (the particles from
/// `first` on are walls, left out of the sums and returned as they were in `rho`).
///
/// # Panics
/// If `rho` does not have one value per particle.
pub fn normalised_density<T: Real, R: PairRule<T>>(
    physics: &Physics,
    rule: &R,
    nl: &NeighborList,
    state: State<'_, T>,
    rho: &[T],
    first: usize,
) -> Vec<T> {
    fn run<T: Real, R: PairRule<T>, const D: usize>(
        physics: &Physics,
        rule: &R,
        nl: &NeighborList,
        state: State<'_, T>,
        rho: &[T],
        first: usize,
    ) -> Vec<T> {
        let pairs = Pairs::<T, D>::of(physics, state.positions);
        let mut out = density::<T, R, D>(rule, nl, &pairs, state.mass, Some(rho), first);
        out[first..].copy_from_slice(&rho[first..]);
        out
    }
    assert_eq!(rho.len(), state.mass.len(), "one density per particle");
    match physics.dim {
        2 => run::<T, R, 2>(physics, rule, nl, state, rho, first),
        _ => run::<T, R, 3>(physics, rule, nl, state, rho, first),
    }
}

/// The largest Euclidean norm of the rows of `v` (`[n * dim]`), as `f64`.
pub fn max_norm<T: Real>(v: &[T], dim: usize) -> f64 {
    v.par_chunks_exact(dim)
        .map(|x| x.iter().fold(T::zero(), |s, &y| s + y * y))
        .reduce(T::zero, |a, b| a.max(b))
        .sqrt()
        .f64()
}

#[cfg(test)]
mod tests {
    use super::{DensityFrom, State, TwoLevels, Uniform, evaluate};
    use crate::kernel::QuinticKernel;
    use crate::simulation::uniform_list;
    use crate::{Particles, Physics, Scene};

    /// A periodic unit square at rest, dx = 0.02 (2,500 particles), c0 = 10.
    const SQUARE: &str = r#"
name: square
box: [1.0, 1.0]
periodic: [true, true]
dx: 0.02
fluid: {density: 1.0, viscosity: 0.01, sound_speed: 10.0}
t_end: 1.0
output: {every: 100}
"#;

    /// The continuity rate at rest on the lattice with densities `rho` and diffusion
    /// coefficient `diffusion` (= delta c0), and the lattice's positions.
    fn rate_at_rest(
        rho: impl Fn(&[f64]) -> f64,
        diffusion: f64,
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>, f64) {
        let scene = Scene::from_yaml(SQUARE, std::path::Path::new("square.yaml"), &[]).unwrap();
        let physics = Physics::from_scene(&scene).unwrap();
        let p = Particles::lattice(&scene);
        let n = p.mass.len();
        let rho: Vec<f64> = p.positions.chunks_exact(2).map(&rho).collect();
        let nl = uniform_list(&p.positions, &physics, 0.0).unwrap();
        let vel = vec![0.0; 2 * n];
        let state = State {
            positions: &p.positions,
            velocities: &vel,
            mass: &p.mass,
        };
        let rule = Uniform::new(physics.kernel);
        let f = evaluate(
            &physics,
            &rule,
            &nl,
            state,
            DensityFrom::Integrated {
                rho: &rho,
                diffusion,
                summed_where_uniform: false,
            },
        );
        (
            f.density_rate.unwrap(),
            p.positions.clone(),
            rho,
            physics.kernel.h,
        )
    }

    #[test]
    fn the_density_diffusion_is_a_laplacian_of_the_density() {
        // rho = 1 + eps sin(2 pi x) at rest: the rate is delta c0 h laplacian(rho) =
        // -delta c0 h (2 pi)^2 eps sin(2 pi x). Measured on the 50 x 50 lattice: largest
        // error 0.21% of the amplitude (tested: 1%)
        let (eps, k, diffusion) = (1e-3, std::f64::consts::TAU, 0.1 * 10.0);
        let (rate, pos, rho, h) = rate_at_rest(|x| 1.0 + eps * (k * x[0]).sin(), diffusion);
        let amplitude = diffusion * h * k * k * eps;
        let worst = rate
            .iter()
            .zip(pos.chunks_exact(2))
            .map(|(r, x)| (r + amplitude * (k * x[0]).sin()).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.01 * amplitude,
            "largest error {worst:e} of amplitude {amplitude:e}"
        );
        // the term moves volume between particles and creates none: sum_i V_i D_i = 0
        let dx2 = 0.02 * 0.02;
        let net: f64 = rate.iter().zip(&rho).map(|(r, rho)| dx2 / rho * r).sum();
        let scale: f64 = rate
            .iter()
            .zip(&rho)
            .map(|(r, rho)| (dx2 / rho * r).abs())
            .sum();
        assert!(net.abs() < 1e-12 * scale, "net {net:e} of {scale:e}");
    }

    #[test]
    fn the_hybrid_density_is_eq_10_exactly_where_the_support_is_of_one_size() {
        // the periodic square with its right half coarse (mass 4x, h 2x): brute force
        // over all pairs (minimum image, support 3 h_ij, h_ij the pair's mean) decides
        // which particles see only their own size and what eq. (10) gives them; the
        // evaluation must take eq. (10) there (tested 1e-12 relative) and the given
        // density elsewhere (exactly)
        let scene = Scene::from_yaml(SQUARE, std::path::Path::new("square.yaml"), &[]).unwrap();
        let physics = Physics::from_scene(&scene).unwrap();
        let p = Particles::lattice(&scene);
        let n = p.mass.len();
        let h = physics.kernel.h;
        let coarse: Vec<bool> = p.positions.chunks_exact(2).map(|x| x[0] > 0.5).collect();
        let mass: Vec<f64> = coarse
            .iter()
            .map(|&c| if c { 4.0 * 4e-4 } else { 4e-4 })
            .collect();
        let rho: Vec<f64> = (0..n).map(|i| 1.0 + 1e-3 * (i % 7) as f64).collect();
        let nl = uniform_list(&p.positions, &physics, 3.0 * h).unwrap();
        let vel = vec![0.0; 2 * n];
        let state = State {
            positions: &p.positions,
            velocities: &vel,
            mass: &mass,
        };
        let rule = TwoLevels::new(2, h, &coarse);
        let f = evaluate(
            &physics,
            &rule,
            &nl,
            state,
            DensityFrom::Integrated {
                rho: &rho,
                diffusion: 0.0,
                summed_where_uniform: true,
            },
        );
        let size = |i: usize| if coarse[i] { 2.0 * h } else { h };
        let x = |i: usize| &p.positions[2 * i..2 * i + 2];
        let mut flagged = 0;
        for i in 0..n {
            let mut own = true;
            let mut sum = mass[i] * QuinticKernel::new(2, size(i)).w(0.0);
            for j in (0..n).filter(|&j| j != i) {
                let r = (0..2)
                    .map(|a| {
                        let d = (x(i)[a] - x(j)[a]).abs();
                        d.min(1.0 - d).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt();
                let hij = 0.5 * (size(i) + size(j));
                if r < 3.0 * hij {
                    own &= coarse[i] == coarse[j];
                    sum += mass[j] * QuinticKernel::new(2, hij).w(r);
                }
            }
            assert_eq!(f.summed[i], own, "particle {i} at {:?}", x(i));
            if own {
                flagged += 1;
                assert!(
                    (f.density[i] - sum).abs() < 1e-12 * sum,
                    "particle {i}: {} against eq. (10) {sum}",
                    f.density[i]
                );
            } else {
                assert_eq!(f.density[i], rho[i], "particle {i}");
            }
        }
        // the interface bands (x = 0 and 0.5) are 3 h_ij = 4.5 h wide on either side
        assert!(flagged > n / 2 && flagged < n, "{flagged} of {n}");
    }

    #[test]
    fn the_density_diffusion_leaves_a_uniform_density_and_is_off_at_zero() {
        let (uniform, ..) = rate_at_rest(|_| 1.01, 1.0);
        assert!(
            uniform.iter().all(|r| r.abs() < 1e-12),
            "a uniform density diffuses"
        );
        let (off, ..) = rate_at_rest(|x| 1.0 + 1e-3 * (std::f64::consts::TAU * x[0]).sin(), 0.0);
        assert!(
            off.iter().all(|r| *r == 0.0),
            "a density changes at rest without diffusion"
        );
    }
}
