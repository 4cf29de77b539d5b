//! Scene files: what a simulation needs, and nothing more (YAML, `configs/scenes/`).
//!
//! A scene states its box, periodic axes, particle spacing, fluid, the body force only if
//! one acts, the initial velocity only if the fluid does not start at rest, duration and
//! output stride. Unknown keys, wrong types and impossible values are errors that name
//! the file, the key and the value.

use std::path::Path;

use mrflow_graphs::BodyForce;
use mrflow_io::{Invalid, Validate};
use serde::{Deserialize, Serialize};

use crate::SphError;
use crate::kernel::quintic::SUPPORT;

/// A complete scene (see `configs/scenes/*.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name of the scene, written into the dataset metadata.
    pub name: String,
    /// Box edge lengths (length units); the box spans `[0, L_k)` and its length gives the
    /// spatial dimension (2 or 3).
    #[serde(rename = "box")]
    pub box_size: Vec<f64>,
    /// Which axes are periodic, one flag per axis. A non-periodic axis is open unless
    /// `walls` closes a side of it.
    pub periodic: Vec<bool>,
    /// Initial particle spacing `dx` (length units); particles start on a square lattice.
    pub dx: f64,
    /// Smoothing length in units of `dx` (default: `1.0`, as JAX-SPH). The quintic kernel
    /// reaches `3 h`.
    #[serde(default = "default_h_factor")]
    pub h_factor: f64,
    /// Fluid properties.
    pub fluid: Fluid,
    /// Body force per unit mass (see [`BodyForce`]); absent when none acts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_force: Option<BodyForce>,
    /// Solid walls (see [`Wall`] and [`crate::walls`]); empty when the scene has none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub walls: Vec<Wall>,
    /// Initial velocity field; absent means the fluid starts at rest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_velocity: Option<InitialVelocity>,
    /// Two resolutions with splitting and merging (see [`MultiResolution`]); absent means
    /// one resolution, `dx`, everywhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multi_resolution: Option<MultiResolution>,
    /// Holds the fluid's mean velocity along an axis at a target by adjusting the body
    /// force (see [`FlowControl`]); absent means the body force is the scene's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_control: Option<FlowControl>,
    /// A damping zone that relaxes the fluid crossing it to an inflow velocity (see
    /// [`crate::damping`]); absent means none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<crate::damping::DampingZone>,
    /// Transport-velocity correction (Adami et al. 2013); absent means particles move
    /// with the fluid velocity, as in the scheme of Bohaju et al. 2023 (appendix F).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transport_velocity: Option<TransportVelocity>,
    /// Simulated duration (time units).
    pub t_end: f64,
    /// Fixed time step (time units), checked against eq. (17) at every step; absent means
    /// the largest step eq. (17) allows, recomputed every step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Output: which frames go into the dataset.
    pub output: Output,
    /// Floating-point precision of the state and arithmetic (default: `f64`).
    #[serde(default)]
    pub precision: Precision,
    /// Which implementation evaluates the forces (default: `fused`, the CPU kernel; `tensor`
    /// runs on any Burn device).
    #[serde(default)]
    pub engine: EngineKind,
    /// Random displacement of the initial lattice, uniform in `[-a, a] dx` per axis
    /// (default: `0.0`, a perfect lattice). Breaks the lattice's symmetry, as a relaxed
    /// or noisy initial state does.
    #[serde(default)]
    pub position_noise: f64,
    /// Seed of the random numbers a scene uses (default: `0`).
    #[serde(default)]
    pub seed: u64,
    /// Where the particles start (see [`Start`]); absent means on the lattice, jittered by
    /// `position_noise`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Start>,
    /// Verlet skin of the neighbour list in units of `h` (default: `0.3`): pairs within
    /// `3h + skin` are listed and the list is rebuilt when a particle moved half the skin.
    #[serde(default = "default_skin")]
    pub neighbor_skin: f64,
}

/// A solid wall, modelled by wall particles (Adami, Hu & Adams 2012; [`crate::walls`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Wall {
    /// One side of the box: the face `x_axis = 0` (`low`) or `x_axis = L_axis` (`high`) of
    /// a non-periodic axis; the wall particles fill the slab behind it.
    Side {
        /// The axis the wall is normal to.
        axis: usize,
        /// Which face.
        side: Side,
        /// The boundary condition (default `no_slip`).
        #[serde(default)]
        slip: Slip,
        /// The wall's velocity (a lid), tangential to it (default: at rest).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        velocity: Option<Vec<f64>>,
    },
    /// A fixed solid disc (2D) or sphere (3D) inside the fluid: the lattice sites within
    /// `radius` of `centre` are not fluid, and those of them within the wall thickness of
    /// its surface are its wall particles. At rest.
    #[serde(alias = "sphere")]
    Disc {
        /// The centre, one coordinate per axis.
        centre: Vec<f64>,
        /// The radius (length units).
        radius: f64,
        /// The boundary condition (default `no_slip`).
        #[serde(default)]
        slip: Slip,
    },
    /// A fixed solid box `[lo, hi)` inside the fluid, axis-aligned: the lattice sites in
    /// it are not fluid, and those of them within the wall thickness of a face are its
    /// wall particles. At rest.
    Block {
        /// The lower corner, one coordinate per axis.
        lo: Vec<f64>,
        /// The upper corner.
        hi: Vec<f64>,
        /// The boundary condition (default `no_slip`).
        #[serde(default)]
        slip: Slip,
    },
}

impl Wall {
    /// The boundary condition.
    pub fn slip(&self) -> Slip {
        match self {
            Wall::Side { slip, .. } | Wall::Disc { slip, .. } | Wall::Block { slip, .. } => *slip,
        }
    }

    /// The wall's velocity, `dim` components (zeros at rest).
    pub fn velocity(&self, dim: usize) -> Vec<f64> {
        match self {
            Wall::Side { velocity, .. } => velocity.clone().unwrap_or_else(|| vec![0.0; dim]),
            Wall::Disc { .. } | Wall::Block { .. } => vec![0.0; dim],
        }
    }

    /// Whether the point `x` lies inside the solid, behind the wall surface, where no
    /// fluid may be: behind the face of a side (`x_axis < 0` or `> L_axis`, `box_size`
    /// the fluid's box), within the radius of a disc (periodic images are not
    /// considered: a disc lies inside the box).
    pub fn contains(&self, x: &[f64], box_size: &[f64]) -> bool {
        self.penetration(x, box_size).is_some()
    }

    /// How far behind the wall's surface the point `x` lies (positive behind it), `None`
    /// in front of it: for a side its distance behind the face, for a body its
    /// [`Wall::depth`].
    pub fn penetration(&self, x: &[f64], box_size: &[f64]) -> Option<f64> {
        match self {
            Wall::Side { axis, side, .. } => {
                let behind = match side {
                    Side::Low => -x[*axis],
                    Side::High => x[*axis] - box_size[*axis],
                };
                (behind > 0.0).then_some(behind)
            }
            body => body.depth(x),
        }
    }

    /// Whether the point `x` lies in the body or within `margin` of it (false for a side).
    pub fn within(&self, x: &[f64], margin: f64) -> bool {
        match self {
            Wall::Side { .. } => false,
            Wall::Disc { centre, radius, .. } => {
                let r2: f64 = x.iter().zip(centre).map(|(a, c)| (a - c) * (a - c)).sum();
                r2 < (radius + margin) * (radius + margin)
            }
            Wall::Block { lo, hi, .. } => x
                .iter()
                .zip(lo.iter().zip(hi))
                .all(|(c, (l, h))| *c >= l - margin && *c < h + margin),
        }
    }

    /// How deep under the surface of a body the point `x` lies (0 at the surface, positive
    /// inside), `None` for a side or a point outside: for a disc `R - |x - c|`, for a block
    /// the distance to its nearest face.
    pub fn depth(&self, x: &[f64]) -> Option<f64> {
        match self {
            Wall::Side { .. } => None,
            Wall::Disc { centre, radius, .. } => {
                let r2: f64 = x.iter().zip(centre).map(|(a, c)| (a - c) * (a - c)).sum();
                (r2 < radius * radius).then(|| radius - r2.sqrt())
            }
            Wall::Block { lo, hi, .. } => {
                let inside = x
                    .iter()
                    .zip(lo.iter().zip(hi))
                    .all(|(c, (l, h))| c >= l && c < h);
                inside.then(|| {
                    x.iter()
                        .zip(lo.iter().zip(hi))
                        .map(|(c, (l, h))| (c - l).min(h - c))
                        .fold(f64::INFINITY, f64::min)
                })
            }
        }
    }
}

/// A face of the box along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// `x_axis = 0`.
    Low,
    /// `x_axis = L_axis`.
    High,
}

/// A wall's boundary condition.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Slip {
    /// The fluid's velocity at the wall is the wall's (viscous stress from the wall).
    #[default]
    NoSlip,
    /// No viscous stress from the wall: it pushes the fluid by its pressure only.
    FreeSlip,
}

/// The weakly compressible model holds while the flow's Mach number stays below about 0.1:
/// a wall may move at most this fraction of the sound speed.
pub const MAX_WALL_MACH: f64 = 0.1;

fn default_h_factor() -> f64 {
    1.0
}

fn default_skin() -> f64 {
    0.3
}

/// Dual resolution (Hu et al. 2017, CMAME 324:278; `docs/equations.md`, dual resolution): fine particles of spacing `dx` inside
/// `fine_region`, coarse ones of spacing `2 dx` elsewhere, smoothing length and mass per
/// particle, pairwise `h_ij = (h_i + h_j)/2`, density by the continuity equation, reset by eq. (11) of Bohaju et al. 2023. Coarse particles
/// that enter the fine region split into `2^dim` fine ones; fine particles that enter the
/// coarse region merge in groups of `2^dim`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultiResolution {
    /// Where particles are fine: a list of shapes (`box`, `band`, `sphere`), their union;
    /// empty means everything is coarse.
    pub fine_region: Vec<mrflow_multires::Shape>,
    /// A split/merge pass every this many steps (default `1`).
    #[serde(default = "default_every")]
    pub every: u64,
    /// Hysteresis band in units of `dx` (default `1.0`): coarse particles split once they
    /// are this deep inside the fine region, fine ones merge once they and their group's
    /// centre of mass are this deep inside the coarse region. At least `1/sqrt(2)`.
    #[serde(default = "default_hysteresis")]
    pub hysteresis: f64,
    /// Largest distance of a merge group's members from the group's centre of mass, in
    /// units of `dx` (default `1.0`: a square of four has `0.71`, a column of four `1.5`).
    /// Of a candidate's nearest fellow candidates, the most compact group is merged.
    #[serde(default = "default_group_radius")]
    pub max_group_radius: f64,
    /// Node capacity (default: as many as an all-fine lattice holds, so it never runs
    /// out). A pass that needs more fails with the numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capacity: Option<usize>,
    /// Merge slots and split slots per pass (default: capacity / 16, at least 16); work
    /// beyond them waits for the next pass.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slots: Option<usize>,
    /// The density is integrated by the continuity equation and reset by eq. (11) (its
    /// normalised summation over the current densities' volumes) every this many steps
    /// (default `20`).
    #[serde(default = "default_density_reinit")]
    pub density_reinit: u64,
    /// How the density is found (default `continuity`): `summation` is eq. (10) at every
    /// evaluation, as in single resolution, which is several percent off where kernels of
    /// two lengths meet but follows the particles exactly where all are of one size (an
    /// experiment that separates the density's formulation from the rest of the solver);
    /// `hybrid` is eq. (10) where a particle's support is of one size and the continuity
    /// equation near the interface ([`DualDensity`]).
    #[serde(default)]
    pub density: DualDensity,
    /// With the continuity density in a fluid that fills its box (no free surface), scale
    /// the densities after each reset by eq. (11) so that the fluid's volume
    /// `sum_i m_i / rho_i` is `M / rho0`, the volume it fills (default `true`). Eq. (11)
    /// is normalised, so it keeps whatever mean the continuity equation drifted to. Not
    /// with `density: hybrid`, whose eq. (10) away from the interface holds the volume.
    #[serde(default = "default_true")]
    pub conserve_volume: bool,
    /// The continuity density's diffusion coefficient `delta` (Molteni & Colagrossi 2009):
    /// `d rho_i / dt` gains `delta h c0 sum_j V_j 2 (rho_i - rho_j) (dW/dr) / r`, which
    /// damps the noise the integrated density accumulates between resets (default `0`:
    /// none; `0.1` is the usual value). Ignored with `density: summation`.
    #[serde(default)]
    pub density_diffusion: f64,
    /// What the periodic reset sets the continuity density to (default `normalised`,
    /// eq. 11; [`DensityReset`]).
    #[serde(default)]
    pub density_reset: DensityReset,
}

/// The dual-resolution solver's periodic density reset ([`MultiResolution::density_reset`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DensityReset {
    /// Eq. (11) everywhere: the normalised summation over the current densities' volumes,
    /// a smoothing of the current densities that keeps their local errors (and sees no
    /// change of the particles' spacing).
    #[default]
    Normalised,
    /// Eq. (10) for a particle whose neighbours are all of its own size (exact there),
    /// then eq. (11) over those densities for the rest (those near the resolution
    /// interface). With a free surface, eq. (11) everywhere (eq. 10 is deficient there).
    LocalSummation,
}

fn default_true() -> bool {
    true
}

/// How the dual-resolution solver finds the density ([`MultiResolution::density`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DualDensity {
    /// The continuity equation, reset by eq. (11) every `density_reinit` steps.
    #[default]
    Continuity,
    /// Eq. (10) at every evaluation.
    Summation,
    /// Eq. (10) at every evaluation at each particle whose support holds only particles
    /// of its own size (walls count as fine), where it is the particles' own density; the
    /// continuity equation, with its resets, at the others (near the interface). The
    /// Turek channel's dual scenes take it; in the periodic channel with the interface
    /// along its whole length (`cylinder2d_dual_band.yaml`) it reached speeds of 4 to 5 U
    /// and stopped on the time-step bound (docs/experiments.md, stop 35).
    Hybrid,
}

fn default_every() -> u64 {
    1
}

fn default_density_reinit() -> u64 {
    20
}

fn default_hysteresis() -> f64 {
    1.0
}

fn default_group_radius() -> f64 {
    1.0
}

/// The transport-velocity formulation of Adami, Hu & Adams (2013, JCP 241:292): particles
/// move with `v~ = v + tau b`, `b = -(p_b/m_i) sum_j (V_i^2 + V_j^2) dW/dr e_ij`, which
/// pushes them from crowded towards sparse places and keeps the distribution isotropic
/// where the flow stretches it; the momentum equation gains the divergence of
/// `A = rho v (v~ - v)` so that momentum stays exact. Needed where Lagrangian stretching
/// would otherwise align the particles in rows (the Taylor-Green vortex).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportVelocity {
    /// Background pressure `p_b` of the shift (pressure units; default `rho0 c0^2`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background_pressure: Option<f64>,
    /// `tau` in units of `h/c0` (default `0.5`). Adami's `tau = dt/2` at the acoustic
    /// limit `dt = 0.25 h/c0` is `0.125`; tied to `h` rather than `dt`, the correction does
    /// not change when a scene changes its time step.
    #[serde(default = "default_transport_time_scale")]
    pub time_scale: f64,
}

fn default_transport_time_scale() -> f64 {
    0.5
}

/// Where the particles of a single-resolution scene start, instead of the lattice. Either
/// way the scene's initial velocity field (and its pre-compression, see
/// `particles::initial_velocity`) is then set on the positions, unless a state
/// file brings its own velocities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Start {
    /// A relaxed random particle set, the start of LagrangeBench's datasets (JAX-SPH's
    /// `case.mode=rlx`): the lattice displaced by Gaussian noise of standard deviation
    /// `noise dx` per axis (seeded by `seed`), then `steps` steps of the same box and fluid
    /// at rest, without body force, with the transport velocity (the scene's section, or
    /// its defaults) pushing particles from crowded to sparse places until the
    /// distribution is isotropic and near-uniform.
    Relaxed {
        /// Relaxation steps (default `5000`, as JAX-SPH).
        #[serde(default = "default_relax_steps")]
        steps: u64,
        /// Standard deviation of the initial displacement in units of `dx` (default
        /// `0.25`, LagrangeBench's `r0_noise_factor`).
        #[serde(default = "default_relax_noise")]
        noise: f64,
    },
    /// Positions (and optionally velocities) from a state file: an `.npz` with
    /// `positions` `[N, dim]` or `[T, N, dim]` (mrflow's `trajectory.npz` and
    /// `checkpoint.npz` are such files) and optionally `velocities` of the same shape, or,
    /// with the `hdf5` feature, a JAX-SPH state (`.h5` with `r` and `u`) or a LagrangeBench
    /// split file (`.h5`, the first group's `position` `[T, N, dim]`).
    File {
        /// The file (relative to the working directory).
        path: std::path::PathBuf,
        /// Which frame of a `[T, N, dim]` file (default: the last).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        frame: Option<usize>,
        /// Take the velocities from the file too (default `false`: the scene's initial
        /// velocity field, as JAX-SPH's `state0_keys = ["r"]`).
        #[serde(default)]
        velocities: bool,
    },
}

fn default_relax_steps() -> u64 {
    5000
}

fn default_relax_noise() -> f64 {
    0.25
}

/// A flow-rate controller: the constant body force's component along `axis` becomes
/// `g(t) = g0 + (2/tau) e + (1/tau^2) int e dt`, `e = U - <u_axis>` the target mean
/// velocity less the fluid's mass-weighted mean, `g0` the scene's component (a
/// feed-forward guess): a proportional-integral controller, critically damped with time
/// scale `tau` on the mean velocity, whose `d<u>/dt` is the body force less the walls'
/// drag per unit mass. A channel or a wake is then driven at a stated flow rate, and the
/// body force it settles at measures the drag (`12 nu U / H^2` for plane Poiseuille flow).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowControl {
    /// The axis of the flow (periodic).
    pub axis: usize,
    /// The target mean velocity `U`.
    pub mean_velocity: f64,
    /// The controller's time scale `tau` (time units).
    pub time_scale: f64,
}

/// Fluid properties of the weakly compressible model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fluid {
    /// Reference density `rho0` (mass / length^dim).
    pub density: f64,
    /// Dynamic viscosity `eta` (kinematic viscosity is `eta / rho0`).
    pub viscosity: f64,
    /// Artificial speed of sound `c0` (length / time); the Tait reference pressure is
    /// `p0 = rho0 c0^2 / gamma`.
    pub sound_speed: f64,
    /// Tait exponent `gamma` (default: `1.0`, as the JAX-SPH RPF and TGV setups).
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Background pressure `chi` added by the equation of state (default: `0.0`).
    #[serde(default)]
    pub background_pressure: f64,
    /// The box the fluid fills at the start (see [`FluidRegion`]); absent means the whole
    /// box less its bodies. A region gives the fluid a free surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<FluidRegion>,
    /// Monaghan's artificial viscosity `alpha` (default: `0.0`, none): approaching pairs
    /// feel `-m_j Pi_ij grad W_ij` with `Pi_ij = -alpha h c0 (v_ij . x_ij) / (rho_ij
    /// (r_ij^2 + 0.01 h^2))`, as JAX-SPH's dam break (`alpha = 0.1`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub artificial_viscosity: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// The part of the box a free-surface fluid fills at the start: the lattice sites with
/// `lo <= x < hi` on every axis. The rest of the box is empty (air, not modelled): the
/// fluid's density is summed as everywhere, but never below `rho0`, so the pressure at the
/// free surface is zero instead of the tension a particle with neighbours on one side
/// only would see (see [`crate::forces`]); under a constant body force the particles'
/// masses start in hydrostatic balance ([`crate::particles::Particles::lattice`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidRegion {
    /// Lower corner (length units).
    pub lo: Vec<f64>,
    /// Upper corner (length units).
    pub hi: Vec<f64>,
}

impl FluidRegion {
    /// Whether `x` lies in `[lo, hi)`.
    pub fn contains(&self, x: &[f64]) -> bool {
        x.iter()
            .zip(self.lo.iter().zip(&self.hi))
            .all(|(&c, (&l, &h))| c >= l && c < h)
    }
}

fn default_gamma() -> f64 {
    1.0
}

/// An initial velocity field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum InitialVelocity {
    /// 2D Taylor-Green vortex in a unit-periodic box:
    /// `u = -U cos(2 pi x) sin(2 pi y)`, `v = U sin(2 pi x) cos(2 pi y)`.
    TaylorGreen {
        /// Amplitude `U` (length / time).
        amplitude: f64,
    },
}

/// Which frames go into the dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Write a frame every this many solver steps (the first frame is the initial state).
    pub every: u64,
    /// Connectivity radius recorded in the dataset for learned models (length units;
    /// default: `1.45 dx`, the LagrangeBench RPF-2D choice).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub connectivity_radius: Option<f64>,
}

/// Floating-point precision.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// 32-bit floats.
    F32,
    /// 64-bit floats (the default on CPU).
    #[default]
    F64,
}

impl Precision {
    /// The Burn dtype.
    pub fn dtype(self) -> burn::tensor::DType {
        match self {
            Precision::F32 => burn::tensor::DType::F32,
            Precision::F64 => burn::tensor::DType::F64,
        }
    }

    /// `"f32"` or `"f64"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

/// Force evaluation implementation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EngineKind {
    /// One pass over the neighbours per particle, rayon across particles, on the host.
    #[default]
    Fused,
    /// Burn tensors over the edge list: gather, per-edge arithmetic, scatter-add; any device.
    Tensor,
}

impl Scene {
    /// Reads a scene file and applies `key=value` overrides (dotted keys, YAML values).
    ///
    /// # Errors
    /// [`SphError::Config`] naming the file, the key and the value.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, SphError> {
        Ok(mrflow_io::load(path, overrides)?)
    }

    /// Parses a scene from YAML text; `source` names it in error messages.
    ///
    /// # Errors
    /// [`SphError::Config`] naming the source, the key and the value.
    pub fn from_yaml(text: &str, source: &Path, overrides: &[String]) -> Result<Self, SphError> {
        Ok(mrflow_io::parse(
            text,
            source,
            mrflow_io::Format::Yaml,
            overrides,
        )?)
    }

    /// Checks a scene changed in code (named `source` in errors), as [`Scene::load`]
    /// checks one read from a file.
    ///
    /// # Errors
    /// [`SphError::Config`] naming `source`, the key and the value.
    pub fn revalidate(&self, source: &Path) -> Result<(), SphError> {
        Ok(self.validate().map_err(|e| e.in_file(source))?)
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.box_size.len()
    }

    /// Smoothing length `h = h_factor * dx`.
    pub fn h(&self) -> f64 {
        self.h_factor * self.dx
    }

    /// The index of the first wall in which the point `x` lies ([`Wall::contains`]):
    /// behind a side's face or in a body.
    pub fn wall_containing(&self, x: &[f64]) -> Option<usize> {
        self.walls
            .iter()
            .position(|w| w.contains(x, &self.box_size))
    }

    /// Whether the point `x` lies inside a wall ([`Scene::wall_containing`]).
    pub fn is_solid(&self, x: &[f64]) -> bool {
        self.wall_containing(x).is_some()
    }

    /// The fluid's lattice sites, `[n * dim]`: the cell centres `(i + 0.5) dx` of the box
    /// (last axis fastest) that lie in the fluid's region (if it has one) and in no body.
    pub fn fluid_sites(&self) -> Vec<f64> {
        let dim = self.dim();
        let counts = self.lattice_counts();
        let total: usize = counts.iter().product();
        let mut sites = Vec::with_capacity(total * dim);
        let mut index = vec![0usize; dim];
        let mut x = vec![0.0; dim];
        for _ in 0..total {
            for (xk, &i) in x.iter_mut().zip(&index) {
                *xk = (i as f64 + 0.5) * self.dx;
            }
            let in_fluid = self.fluid.region.as_ref().is_none_or(|r| r.contains(&x));
            if in_fluid && !self.is_solid(&x) {
                sites.extend_from_slice(&x);
            }
            // odometer over the lattice, last axis fastest
            for k in (0..dim).rev() {
                index[k] += 1;
                if index[k] < counts[k] {
                    break;
                }
                index[k] = 0;
            }
        }
        sites
    }

    /// Kinematic viscosity `nu = eta / rho0`.
    pub fn kinematic_viscosity(&self) -> f64 {
        self.fluid.viscosity / self.fluid.density
    }

    /// Connectivity radius written into dataset metadata.
    pub fn connectivity_radius(&self) -> f64 {
        self.output
            .connectivity_radius
            .unwrap_or(DEFAULT_CONNECTIVITY_RADIUS * self.dx)
    }

    /// Number of lattice cells per axis, `L_k / dx` rounded.
    pub fn lattice_counts(&self) -> Vec<usize> {
        self.box_size
            .iter()
            .map(|&l| (l / self.dx).round() as usize)
            .collect()
    }

    /// The box `[0, L)` with the scene's periodic axes.
    ///
    /// # Errors
    /// When the box lengths or flags are invalid (a validated scene's never are).
    pub fn geometry(&self) -> Result<mrflow_graphs::PeriodicBox, SphError> {
        Ok(mrflow_graphs::PeriodicBox::new(
            vec![0.0; self.dim()],
            self.box_size.clone(),
            self.periodic.clone(),
        )?)
    }

    /// The box, its axes and the lattice: dimension, lengths, flags, `dx` dividing every
    /// length, the particle count, and the kernel reach against the periodic lengths.
    fn validate_box(&self) -> Result<(), Invalid> {
        let dim = self.dim();
        Invalid::check(
            dim == 2 || dim == 3,
            "box",
            format!("{:?}", self.box_size),
            "needs 2 or 3 edge lengths",
        )?;
        for (k, &l) in self.box_size.iter().enumerate() {
            Invalid::positive(format!("box[{k}]"), l)?;
        }
        Invalid::check(
            self.periodic.len() == dim,
            "periodic",
            format!("{:?}", self.periodic),
            format!("needs one flag per axis ({dim})"),
        )?;
        Invalid::positive("dx", self.dx)?;
        Invalid::positive("h_factor", self.h_factor)?;
        Invalid::non_negative("neighbor_skin", self.neighbor_skin)?;
        // coarse particles of a dual-resolution scene have twice the smoothing length
        let h_max = if self.multi_resolution.is_some() {
            2.0 * self.h()
        } else {
            self.h()
        };
        let reach = SUPPORT * h_max + self.neighbor_skin * self.h();
        for (k, &l) in self.box_size.iter().enumerate() {
            let n = l / self.dx;
            Invalid::check(
                (n - n.round()).abs() <= 1e-6 * n.max(1.0),
                "dx",
                self.dx,
                format!("box[{k}] = {l} is not a whole number of spacings ({n})"),
            )?;
            Invalid::check(
                n.round() >= 1.0,
                "dx",
                self.dx,
                format!("is larger than box[{k}] = {l}"),
            )?;
            Invalid::check(
                !(self.periodic[k] && 2.0 * reach > l),
                "dx",
                self.dx,
                format!(
                    "the kernel reach {reach} (3h + skin, h of the coarsest particles) \
                     exceeds half of the periodic box[{k}] = {l}: use a smaller dx or a \
                     larger box"
                ),
            )?;
        }
        let count: f64 = self
            .box_size
            .iter()
            .map(|l| (l / self.dx).round())
            .product();
        Invalid::check(
            count <= u32::MAX as f64,
            "dx",
            self.dx,
            format!(
                "the box needs {count:.3e} particles; at most {} are supported",
                u32::MAX
            ),
        )
    }

    /// The fluid, the initial lattice noise, the forces and the initial velocity.
    fn validate_physics(&self) -> Result<(), Invalid> {
        let f = &self.fluid;
        Invalid::positive("fluid.density", f.density)?;
        Invalid::positive("fluid.sound_speed", f.sound_speed)?;
        Invalid::positive("fluid.gamma", f.gamma)?;
        Invalid::non_negative("fluid.viscosity", f.viscosity)?;
        Invalid::finite("fluid.background_pressure", f.background_pressure)?;
        Invalid::check(
            self.position_noise.is_finite() && (0.0..0.5).contains(&self.position_noise),
            "position_noise",
            self.position_noise,
            "must be in [0, 0.5) (units of dx)",
        )?;
        if let Some(force) = &self.body_force {
            force
                .validate(self.dim())
                .map_err(|e| e.within("body_force"))?;
        }
        if let Some(InitialVelocity::TaylorGreen { amplitude }) = &self.initial_velocity {
            Invalid::finite("initial_velocity.amplitude", *amplitude)?;
            Invalid::check(
                self.dim() == 2,
                "initial_velocity.kind",
                "taylor_green",
                "is a 2D field; the box is 3D",
            )?;
        }
        match &self.start {
            Some(Start::Relaxed { steps, noise }) => {
                Invalid::check(*steps >= 1, "start.steps", steps, "must be at least 1")?;
                Invalid::check(
                    noise.is_finite() && (0.0..=1.0).contains(noise),
                    "start.noise",
                    noise,
                    "must be in [0, 1] (units of dx)",
                )?;
            }
            Some(Start::File { path, .. }) => Invalid::check(
                !path.as_os_str().is_empty(),
                "start.path",
                "\"\"",
                "must name a state file",
            )?,
            None => {}
        }
        Invalid::check(
            self.start.is_none() || self.multi_resolution.is_none(),
            "start.kind",
            "relaxed/file",
            "dual-resolution scenes start on their lattice (for now)",
        )?;
        self.validate_free_surface()?;
        self.validate_flow_control()?;
        self.validate_damping()?;
        if let Some(tv) = &self.transport_velocity {
            if let Some(pb) = tv.background_pressure {
                Invalid::positive("transport_velocity.background_pressure", pb)?;
            }
            Invalid::positive("transport_velocity.time_scale", tv.time_scale)?;
        }
        Ok(())
    }

    /// The flow controller: a periodic axis of the box, a finite target, a positive time
    /// scale, a constant body force to adjust, one resolution.
    fn validate_flow_control(&self) -> Result<(), Invalid> {
        let Some(fc) = &self.flow_control else {
            return Ok(());
        };
        let dim = self.dim();
        Invalid::check(
            fc.axis < dim && self.periodic[fc.axis],
            "flow_control.axis",
            fc.axis,
            format!(
                "must be a periodic axis of the box (periodic: {:?})",
                self.periodic
            ),
        )?;
        Invalid::finite("flow_control.mean_velocity", fc.mean_velocity)?;
        Invalid::positive("flow_control.time_scale", fc.time_scale)?;
        Invalid::check(
            matches!(self.body_force, Some(BodyForce::Constant { .. })),
            "flow_control",
            "present",
            "adjusts a constant body force: give body_force: {kind: constant, acceleration: \
             [..]} (its component along the axis is the starting guess)",
        )
    }

    /// The damping zone: its own rules, not beside a flow controller (both would drive
    /// the flow), and a fixed time step it keeps stable (`rate dt <= 0.5`).
    fn validate_damping(&self) -> Result<(), Invalid> {
        let Some(zone) = &self.damping else {
            return Ok(());
        };
        zone.validate(&self.box_size, &self.periodic)
            .map_err(|e| e.within("damping"))?;
        Invalid::check(
            self.flow_control.is_none(),
            "damping",
            "present",
            "drives the flow to its target, as flow_control would: give one of them",
        )?;
        if let Some(dt) = self.dt {
            Invalid::check(
                zone.rate * dt <= 0.5,
                "damping.rate",
                zone.rate,
                format!(
                    "times dt = {dt} must be at most 0.5 for the explicit step to relax, not overshoot"
                ),
            )?;
        }
        Ok(())
    }

    /// The artificial viscosity and the free surface: a region inside the box with
    /// lattice sites in it, no background pressure, no transport velocity, one resolution,
    /// no relaxed start.
    fn validate_free_surface(&self) -> Result<(), Invalid> {
        let f = &self.fluid;
        Invalid::check(
            f.artificial_viscosity.is_finite() && f.artificial_viscosity >= 0.0,
            "fluid.artificial_viscosity",
            f.artificial_viscosity,
            "must be a finite alpha >= 0",
        )?;
        let Some(region) = &f.region else {
            return Ok(());
        };
        let dim = self.dim();
        for (name, v) in [("lo", &region.lo), ("hi", &region.hi)] {
            Invalid::check(
                v.len() == dim && v.iter().all(|c| c.is_finite()),
                format!("fluid.region.{name}"),
                format!("{v:?}"),
                format!("needs {dim} finite coordinates"),
            )?;
        }
        for (a, ((&l, &h), &len)) in region
            .lo
            .iter()
            .zip(&region.hi)
            .zip(&self.box_size)
            .enumerate()
        {
            Invalid::check(
                l < h,
                "fluid.region.hi",
                format!("{:?}", region.hi),
                format!("must exceed lo = {l} on axis {a}"),
            )?;
            Invalid::check(
                l >= 0.0 && h <= len,
                "fluid.region",
                format!("lo {:?}, hi {:?}", region.lo, region.hi),
                format!(
                    "the fluid must lie inside the box (the tank): [{l}, {h}] on axis {a} \
                     is outside [0, {len}]"
                ),
            )?;
        }
        Invalid::check(
            !self.fluid_sites().is_empty(),
            "fluid.region",
            format!("lo {:?}, hi {:?}", region.lo, region.hi),
            format!(
                "holds no lattice site (dx = {}) outside the bodies",
                self.dx
            ),
        )?;
        Invalid::check(
            f.background_pressure == 0.0,
            "fluid.background_pressure",
            f.background_pressure,
            "a free surface (fluid.region) needs 0: the surface's pressure is zero",
        )?;
        Invalid::check(
            self.transport_velocity.is_none(),
            "transport_velocity",
            "present",
            "a free surface (fluid.region) has none: its background pressure would push \
             the surface apart",
        )?;
        Invalid::check(
            self.multi_resolution.is_none(),
            "fluid.region",
            "present",
            "dual-resolution scenes fill their box (for now)",
        )?;
        Invalid::check(
            !matches!(self.start, Some(Start::Relaxed { .. })),
            "start.kind",
            "relaxed",
            "a relaxed start fills the whole box: a free surface (fluid.region) starts on \
             the lattice or from a file",
        )
    }

    /// The walls: each on a side of a non-periodic axis, no side twice, tangential wall
    /// velocities below [`MAX_WALL_MACH`] of the sound speed, bodies inside the box, and the
    /// solver features that model walls (one resolution, a lattice or file start).
    fn validate_walls(&self) -> Result<(), Invalid> {
        for (k, w) in self.walls.iter().enumerate() {
            match w {
                Wall::Side {
                    axis,
                    side,
                    velocity,
                    ..
                } => self.validate_side(k, *axis, *side, velocity.as_deref())?,
                Wall::Block { lo, hi, .. } => self.validate_block(k, lo, hi)?,
                Wall::Disc { centre, radius, .. } => self.validate_disc(k, centre, *radius)?,
            }
        }
        if self.walls.is_empty() {
            return Ok(());
        }
        Invalid::check(
            !matches!(self.start, Some(Start::Relaxed { .. })),
            "start.kind",
            "relaxed",
            "a relaxed start does not keep particles out of the walls (for now): start on \
             the lattice or from a file",
        )
    }

    /// A wall on one side of the box (`walls[k]`): a non-periodic axis of the box, no side
    /// twice, a tangential velocity below [`MAX_WALL_MACH`] of the sound speed.
    fn validate_side(
        &self,
        k: usize,
        axis: usize,
        side: Side,
        velocity: Option<&[f64]>,
    ) -> Result<(), Invalid> {
        let dim = self.dim();
        let key = |f: &str| format!("walls[{k}].{f}");
        Invalid::check(
            axis < dim,
            key("axis"),
            axis,
            format!("the box has {dim} axes (0 to {})", dim - 1),
        )?;
        Invalid::check(
            !self.periodic[axis],
            key("axis"),
            axis,
            format!("axis {axis} is periodic: a wall needs periodic[{axis}] = false"),
        )?;
        Invalid::check(
            !self.walls[..k].iter().any(
                |o| matches!(o, Wall::Side { axis: a, side: s, .. } if *a == axis && *s == side),
            ),
            key("side"),
            format!("{side:?}").to_lowercase(),
            format!("axis {axis} has a wall on that side already"),
        )?;
        if let Some(v) = velocity {
            Invalid::check(
                v.len() == dim && v.iter().all(|c| c.is_finite()),
                key("velocity"),
                format!("{v:?}"),
                format!("needs {dim} finite components"),
            )?;
            Invalid::check(
                v[axis] == 0.0,
                key("velocity"),
                format!("{v:?}"),
                format!("a wall moves along itself: its component {axis}, normal to it, must be 0"),
            )?;
            let speed = v.iter().map(|c| c * c).sum::<f64>().sqrt();
            Invalid::check(
                speed <= MAX_WALL_MACH * self.fluid.sound_speed,
                key("velocity"),
                format!("{v:?}"),
                format!(
                    "the wall's speed {speed} exceeds {MAX_WALL_MACH} of fluid.sound_speed \
                     = {}: the weakly compressible model needs sound_speed >= {}",
                    self.fluid.sound_speed,
                    speed / MAX_WALL_MACH
                ),
            )?;
        }
        Ok(())
    }

    /// A block (`walls[k]`): `lo` and `hi` with a finite coordinate per axis, at least
    /// 4 dx across on every axis, inside the box.
    fn validate_block(&self, k: usize, lo: &[f64], hi: &[f64]) -> Result<(), Invalid> {
        let dim = self.dim();
        let key = |f: &str| format!("walls[{k}].{f}");
        for (name, v) in [("lo", lo), ("hi", hi)] {
            Invalid::check(
                v.len() == dim && v.iter().all(|c| c.is_finite()),
                key(name),
                format!("{v:?}"),
                format!("needs {dim} finite coordinates"),
            )?;
        }
        for (a, ((&l, &h), &len)) in lo.iter().zip(hi).zip(&self.box_size).enumerate() {
            Invalid::check(
                h - l >= 4.0 * self.dx,
                key("hi"),
                format!("{hi:?}"),
                format!(
                    "a body narrower than 4 dx (dx = {}) holds too few wall particles for \
                     the fluid to see it: {} on axis {a}",
                    self.dx,
                    h - l
                ),
            )?;
            Invalid::check(
                l >= 0.0 && h <= len,
                key("lo"),
                format!("{lo:?}"),
                format!(
                    "the body must lie inside the box: [{l}, {h}] on axis {a} is outside \
                     [0, {len}]"
                ),
            )?;
        }
        Ok(())
    }

    /// A disc or sphere (`walls[k]`): a finite centre per axis, a radius of at least 2 dx,
    /// inside the box.
    fn validate_disc(&self, k: usize, centre: &[f64], radius: f64) -> Result<(), Invalid> {
        let dim = self.dim();
        let key = |f: &str| format!("walls[{k}].{f}");
        Invalid::check(
            centre.len() == dim && centre.iter().all(|c| c.is_finite()),
            key("centre"),
            format!("{centre:?}"),
            format!("needs {dim} finite coordinates"),
        )?;
        Invalid::positive(key("radius"), radius)?;
        Invalid::check(
            radius >= 2.0 * self.dx,
            key("radius"),
            radius,
            format!(
                "a body narrower than 4 dx (dx = {}) holds too few wall particles for the \
                 fluid to see it",
                self.dx
            ),
        )?;
        for (a, (&c, &l)) in centre.iter().zip(&self.box_size).enumerate() {
            Invalid::check(
                c - radius >= 0.0 && c + radius <= l,
                key("centre"),
                format!("{centre:?}"),
                format!(
                    "the body (radius {radius}) must lie inside the box: [{}, {}] on axis {a} \
                     is outside [0, {l}]",
                    c - radius,
                    c + radius
                ),
            )?;
        }
        Ok(())
    }

    /// Duration, time step and output stride.
    fn validate_time(&self) -> Result<(), Invalid> {
        Invalid::positive("t_end", self.t_end)?;
        if let Some(dt) = self.dt {
            Invalid::positive("dt", dt)?;
            Invalid::check(
                dt <= self.t_end,
                "dt",
                dt,
                format!("is longer than t_end = {}", self.t_end),
            )?;
        }
        Invalid::check(
            self.output.every >= 1,
            "output.every",
            0,
            "must be >= 1 step",
        )?;
        if let Some(r) = self.output.connectivity_radius {
            Invalid::positive("output.connectivity_radius", r)?;
        }
        Ok(())
    }
}

impl Validate for Scene {
    fn validate(&self) -> Result<(), Invalid> {
        self.validate_box()?;
        self.validate_physics()?;
        self.validate_time()?;
        self.validate_walls()?;
        if let Some(mr) = &self.multi_resolution {
            for (k, &l) in self.box_size.iter().enumerate() {
                let cells = l / (2.0 * self.dx);
                Invalid::check(
                    (cells - cells.round()).abs() <= 1e-9 * cells.max(1.0),
                    "dx",
                    self.dx,
                    format!("the coarse spacing 2 dx must divide box[{k}] = {l}"),
                )?;
            }
            mr.validate_for(self)
                .map_err(|e| e.within("multi_resolution"))?;
        }
        Ok(())
    }
}

impl MultiResolution {
    /// A body's wall particles sit on the fine lattice and its neighbourhood is fine: every
    /// fine lattice site within `3 dx` of a body lies in the fine region at the start.
    fn bodies_in_fine_particles(
        scene: &Scene,
        region: &mrflow_multires::Region,
    ) -> Result<(), Invalid> {
        let bodies: Vec<(usize, &Wall)> = (scene.walls.iter().enumerate())
            .filter(|(_, w)| !matches!(w, Wall::Side { .. }))
            .collect();
        if bodies.is_empty() {
            return Ok(());
        }
        let dim = scene.dim();
        let counts = scene.lattice_counts();
        let margin = 3.0 * scene.dx;
        let mut x = vec![0.0; dim];
        for site in 0..counts.iter().product::<usize>() {
            let mut rem = site;
            for (xk, &c) in x.iter_mut().zip(&counts) {
                *xk = ((rem % c) as f64 + 0.5) * scene.dx;
                rem /= c;
            }
            for &(k, w) in &bodies {
                if w.within(&x, margin) && region.depth(&x, 0.0) <= 0.0 {
                    return Err(Invalid::new(
                        "fine_region",
                        format!("walls[{k}]"),
                        format!(
                            "a body in a dual-resolution scene must lie inside the fine \
                             region with 3 dx ({margin}) to spare; the site {x:?} beside \
                             it is coarse"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Checks the section against its scene; keys are relative to `multi_resolution`.
    fn validate_for(&self, scene: &Scene) -> Result<(), Invalid> {
        // the box itself was checked before this section
        let geometry = scene
            .geometry()
            .map_err(|e| Invalid::new("fine_region", "", e.to_string()))?;
        let region =
            mrflow_multires::Region::new(self.fine_region.clone(), geometry, "fine_region")
                .map_err(|e| match e {
                    mrflow_multires::MultiresError::Region { key, value, reason } => {
                        Invalid::new(key, value, reason)
                    }
                    other => Invalid::new("fine_region", "", other.to_string()),
                })?;
        Self::bodies_in_fine_particles(scene, &region)?;
        Invalid::check(self.every >= 1, "every", self.every, "must be at least 1")?;
        Invalid::check(
            self.density_reinit >= 1,
            "density_reinit",
            self.density_reinit,
            "must be at least 1 (steps between resets of the density by eq. 11)",
        )?;
        Invalid::check(
            self.density_diffusion.is_finite() && (0.0..=1.0).contains(&self.density_diffusion),
            "density_diffusion",
            self.density_diffusion,
            "must be between 0 and 1 (the usual value is 0.1)",
        )?;
        Invalid::check(
            self.hysteresis.is_finite() && self.hysteresis >= std::f64::consts::FRAC_1_SQRT_2,
            "hysteresis",
            self.hysteresis,
            "must be at least 1/sqrt(2) (in units of dx), or daughters merge at once",
        )?;
        Invalid::check(
            self.max_group_radius.is_finite() && self.max_group_radius >= 0.75f64.sqrt(),
            "max_group_radius",
            self.max_group_radius,
            "must be at least sqrt(3)/2 (in units of dx), the radius of a cube of eight",
        )?;
        Invalid::check(self.capacity != Some(0), "capacity", 0, "must be positive")?;
        Invalid::check(self.slots != Some(0), "slots", 0, "must be positive")?;
        Invalid::check(
            scene.engine == EngineKind::Fused && scene.precision == Precision::F64,
            "",
            format!(
                "engine {:?}, precision {}",
                scene.engine,
                scene.precision.name()
            ),
            "dual resolution runs on the fused engine in f64 (for now)",
        )
    }
}

/// The connectivity radius of a dataset in units of `dx` when the scene does not set one:
/// about LagrangeBench's RPF-2D radius (0.036 at `dx = 0.025`, i.e. `1.44 dx`).
pub const DEFAULT_CONNECTIVITY_RADIUS: f64 = 1.45;

#[cfg(test)]
mod tests {
    use super::*;
    use mrflow_io::ConfigError;

    const RPF: &str = r#"
name: rpf2d
box: [1.0, 2.0]
periodic: [true, true]
dx: 0.025
fluid: { density: 1.0, viscosity: 0.1, sound_speed: 10.0, gamma: 1.0, background_pressure: 5.0 }
body_force: { kind: reverse_poiseuille, magnitude: 1.0 }
t_end: 1.0
dt: 0.0005
output: { every: 100 }
"#;

    fn parse(text: &str, overrides: &[&str]) -> Result<Scene, SphError> {
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        Scene::from_yaml(text, Path::new("test.yaml"), &o)
    }

    #[test]
    fn parses_with_defaults() {
        let s = parse(RPF, &[]).unwrap();
        assert_eq!(s.dim(), 2);
        assert_eq!(s.h_factor, 1.0);
        assert_eq!(s.precision, Precision::F64);
        assert_eq!(s.engine, EngineKind::Fused);
        assert_eq!(s.lattice_counts(), vec![40, 80]);
        assert!((s.connectivity_radius() - 0.03625).abs() < 1e-12);
    }

    #[test]
    fn overrides_set_nested_keys() {
        let s = parse(RPF, &["t_end=2", "fluid.viscosity=0.05", "precision=f32"]).unwrap();
        assert_eq!(s.t_end, 2.0);
        assert_eq!(s.fluid.viscosity, 0.05);
        assert_eq!(s.precision, Precision::F32);
    }

    #[test]
    fn unknown_key_names_file_and_key() {
        let e = parse(RPF, &["fluid.viscosty=0.05"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("test.yaml") && e.contains("viscosty"), "{e}");
        let e = parse(&format!("{RPF}\nwalls: true\n"), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("walls"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_key() {
        let e = parse(RPF, &["dx=fine"]).unwrap_err().to_string();
        assert!(e.contains("test.yaml") && e.contains("`dx`"), "{e}");
        let e = parse(RPF, &["body_force.magnitude=[1]"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("body_force"), "{e}");
    }

    #[test]
    fn impossible_values_name_key_and_value() {
        for (ov, key) in [
            ("dx=-0.1", "dx"),
            ("dx=0.03", "dx"),
            ("dx=0.3", "dx"),
            ("t_end=0", "t_end"),
            ("fluid.viscosity=-1", "fluid.viscosity"),
            ("fluid.sound_speed=.nan", "fluid.sound_speed"),
            ("output.every=0", "output.every"),
            ("periodic=[true]", "periodic"),
            ("box=[1.0]", "box"),
            ("dt=5", "dt"),
            ("dx=1e-6", "dx"),
            (
                "transport_velocity.time_scale=0",
                "transport_velocity.time_scale",
            ),
            (
                "transport_velocity.background_pressure=-5",
                "transport_velocity.background_pressure",
            ),
        ] {
            let e = parse(RPF, &[ov]).unwrap_err();
            let msg = e.to_string();
            assert!(
                matches!(&e, SphError::Config(ConfigError::Value { key: k, .. }) if k == key),
                "{ov}: {msg}"
            );
        }
    }

    #[test]
    fn transport_velocity_defaults_to_adamis_background_pressure() {
        let s = parse(RPF, &["transport_velocity={}"]).unwrap();
        let tv = crate::Physics::from_scene(&s).unwrap().transport.unwrap();
        let f = &s.fluid;
        assert_eq!(tv.pressure, f.density * f.sound_speed * f.sound_speed);
        assert!((tv.tau - 0.5 * s.h() / f.sound_speed).abs() < 1e-15);
        assert!(parse(RPF, &["transport_velocity.tau=1"]).is_err());
        assert!(
            crate::Physics::from_scene(&parse(RPF, &[]).unwrap())
                .unwrap()
                .transport
                .is_none()
        );
    }

    #[test]
    fn malformed_overrides_are_errors() {
        for ov in ["t_end", "=3", "a..b=1", "dx=[1"] {
            assert!(
                matches!(
                    parse(RPF, &[ov]),
                    Err(SphError::Config(ConfigError::Override { .. }))
                ),
                "{ov}"
            );
        }
        // an override through a scalar
        assert!(matches!(
            parse(RPF, &["dx.x=1"]),
            Err(SphError::Config(ConfigError::Override { .. }))
        ));
    }
}
