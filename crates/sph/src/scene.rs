//! Scene files: what a simulation needs, and nothing more (YAML, `configs/scenes/`).
//!
//! A scene states its box, periodic axes, particle spacing, fluid, the body force only if
//! one acts, the initial velocity only if the fluid does not start at rest, duration and
//! output stride. Unknown keys, wrong types and impossible values are errors that name
//! the file, the key and the value.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_yaml_ng::Value;

use crate::SphError;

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
    /// Which axes are periodic, one flag per axis. Non-periodic axes are open (no walls).
    pub periodic: Vec<bool>,
    /// Initial particle spacing `dx` (length units); particles start on a square lattice.
    pub dx: f64,
    /// Smoothing length in units of `dx` (default: `1.0`, as JAX-SPH). The quintic kernel
    /// reaches `3 h`.
    #[serde(default = "default_h_factor")]
    pub h_factor: f64,
    /// Fluid properties.
    pub fluid: Fluid,
    /// Body force per unit mass; absent when none acts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_force: Option<BodyForce>,
    /// Initial velocity field; absent means the fluid starts at rest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_velocity: Option<InitialVelocity>,
    /// Two resolutions with splitting and merging (see [`MultiResolution`]); absent means
    /// one resolution, `dx`, everywhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub multi_resolution: Option<MultiResolution>,
    /// Transport-velocity correction (Adami et al. 2013); absent means particles move
    /// with the fluid velocity, as in the seed's scheme.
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
    /// Verlet skin of the neighbour list in units of `h` (default: `0.3`): pairs within
    /// `3h + skin` are listed and the list is rebuilt when a particle moved half the skin.
    #[serde(default = "default_skin")]
    pub neighbor_skin: f64,
}

fn default_h_factor() -> f64 {
    1.0
}

fn default_skin() -> f64 {
    0.3
}

/// Dual resolution (REFERENCE.md section 3): fine particles of spacing `dx` inside
/// `fine_region`, coarse ones of spacing `2 dx` elsewhere, smoothing length and mass per
/// particle, pairwise `h_ij = (h_i + h_j)/2`, density by seed eq. (11). Coarse particles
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
}

fn default_every() -> u64 {
    1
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
}

fn default_gamma() -> f64 {
    1.0
}

/// A body force per unit mass.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BodyForce {
    /// The same acceleration everywhere, one component per axis.
    Constant {
        /// Acceleration vector.
        acceleration: Vec<f64>,
    },
    /// Reverse Poiseuille forcing: `f_x = +magnitude` where `y` lies below the box's
    /// mid-height and `-magnitude` above it, `f_y = 0`.
    ReversePoiseuille {
        /// Magnitude `g` of the force (length / time^2).
        magnitude: f64,
    },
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
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, SphError> {
        let text = std::fs::read_to_string(path).map_err(|source| SphError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_yaml(&text, path, overrides)
    }

    /// Parses a scene from YAML text; `source` names it in error messages.
    pub fn from_yaml(text: &str, source: &Path, overrides: &[String]) -> Result<Self, SphError> {
        let syntax = |key: String, message: String| SphError::SceneSyntax {
            path: source.to_path_buf(),
            key,
            message,
        };
        let mut doc: Value =
            serde_yaml_ng::from_str(text).map_err(|e| syntax(".".into(), e.to_string()))?;
        for assignment in overrides {
            apply_override(&mut doc, assignment)?;
        }
        let scene: Scene = serde_path_to_error::deserialize(doc).map_err(|e| {
            let key = e.path().to_string();
            syntax(key, e.into_inner().to_string())
        })?;
        scene.validate(source)?;
        Ok(scene)
    }

    /// Spatial dimension (2 or 3).
    pub fn dim(&self) -> usize {
        self.box_size.len()
    }

    /// Smoothing length `h = h_factor * dx`.
    pub fn h(&self) -> f64 {
        self.h_factor * self.dx
    }

    /// Kinematic viscosity `nu = eta / rho0`.
    pub fn kinematic_viscosity(&self) -> f64 {
        self.fluid.viscosity / self.fluid.density
    }

    /// Connectivity radius written into dataset metadata.
    pub fn connectivity_radius(&self) -> f64 {
        self.output.connectivity_radius.unwrap_or(1.45 * self.dx)
    }

    /// Number of lattice cells per axis, `L_k / dx` rounded.
    pub fn lattice_counts(&self) -> Vec<usize> {
        self.box_size
            .iter()
            .map(|&l| (l / self.dx).round() as usize)
            .collect()
    }

    /// Checks every value for physical and numerical sense.
    pub fn validate(&self, source: &Path) -> Result<(), SphError> {
        let bad = |key: &str, value: String, reason: String| SphError::SceneValue {
            path: source.to_path_buf(),
            key: key.to_string(),
            value,
            reason,
        };
        let positive = |key: &str, v: f64| -> Result<(), SphError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(
                    key,
                    v.to_string(),
                    "must be a finite number > 0".into(),
                ))
            }
        };
        let dim = self.dim();
        if !(dim == 2 || dim == 3) {
            return Err(bad(
                "box",
                format!("{:?}", self.box_size),
                "needs 2 or 3 edge lengths".into(),
            ));
        }
        for (k, &l) in self.box_size.iter().enumerate() {
            positive(&format!("box[{k}]"), l)?;
        }
        if self.periodic.len() != dim {
            return Err(bad(
                "periodic",
                format!("{:?}", self.periodic),
                format!("needs one flag per axis ({dim})"),
            ));
        }
        positive("dx", self.dx)?;
        positive("h_factor", self.h_factor)?;
        positive("fluid.density", self.fluid.density)?;
        positive("fluid.sound_speed", self.fluid.sound_speed)?;
        positive("fluid.gamma", self.fluid.gamma)?;
        if let Some(mr) = &self.multi_resolution {
            let geometry = mrflow_graphs::PeriodicBox::new(
                vec![0.0; dim],
                self.box_size.clone(),
                self.periodic.clone(),
            )
            .map_err(|e| bad("box", format!("{:?}", self.box_size), e.to_string()))?;
            mrflow_multires::Region::new(
                mr.fine_region.clone(),
                geometry,
                "multi_resolution.fine_region",
            )
            .map_err(|e| bad("multi_resolution.fine_region", String::new(), e.to_string()))?;
            for (k, &l) in self.box_size.iter().enumerate() {
                let cells = l / (2.0 * self.dx);
                if (cells - cells.round()).abs() > 1e-9 * cells.max(1.0) {
                    return Err(bad(
                        "dx",
                        self.dx.to_string(),
                        format!("the coarse spacing 2 dx must divide box[{k}] = {l}"),
                    ));
                }
            }
            if mr.every == 0 {
                return Err(bad(
                    "multi_resolution.every",
                    "0".into(),
                    "must be at least 1".into(),
                ));
            }
            if !(mr.hysteresis.is_finite() && mr.hysteresis >= std::f64::consts::FRAC_1_SQRT_2) {
                return Err(bad(
                    "multi_resolution.hysteresis",
                    mr.hysteresis.to_string(),
                    "must be at least 1/sqrt(2) (in units of dx), or daughters merge at once"
                        .into(),
                ));
            }
            if !(mr.max_group_radius.is_finite() && mr.max_group_radius >= 0.75f64.sqrt()) {
                return Err(bad(
                    "multi_resolution.max_group_radius",
                    mr.max_group_radius.to_string(),
                    "must be at least sqrt(3)/2 (in units of dx), the radius of a cube of eight"
                        .into(),
                ));
            }
            if mr.capacity == Some(0) {
                return Err(bad(
                    "multi_resolution.capacity",
                    "0".into(),
                    "must be positive".into(),
                ));
            }
            if mr.slots == Some(0) {
                return Err(bad(
                    "multi_resolution.slots",
                    "0".into(),
                    "must be positive".into(),
                ));
            }
            if self.engine != EngineKind::Fused || self.precision != Precision::F64 {
                return Err(bad(
                    "multi_resolution",
                    format!(
                        "engine {:?}, precision {}",
                        self.engine,
                        self.precision.name()
                    ),
                    "dual resolution runs on the fused engine in f64 (for now)".into(),
                ));
            }
        }
        if let Some(tv) = &self.transport_velocity {
            if let Some(pb) = tv.background_pressure {
                positive("transport_velocity.background_pressure", pb)?;
            }
            positive("transport_velocity.time_scale", tv.time_scale)?;
        }
        if !(self.fluid.viscosity.is_finite() && self.fluid.viscosity >= 0.0) {
            return Err(bad(
                "fluid.viscosity",
                self.fluid.viscosity.to_string(),
                "must be finite and >= 0".into(),
            ));
        }
        if !self.fluid.background_pressure.is_finite() {
            return Err(bad(
                "fluid.background_pressure",
                self.fluid.background_pressure.to_string(),
                "must be finite".into(),
            ));
        }
        positive("t_end", self.t_end)?;
        if let Some(dt) = self.dt {
            positive("dt", dt)?;
            if dt > self.t_end {
                return Err(bad(
                    "dt",
                    dt.to_string(),
                    format!("is longer than t_end = {}", self.t_end),
                ));
            }
        }
        if self.output.every == 0 {
            return Err(bad("output.every", "0".into(), "must be >= 1 step".into()));
        }
        if let Some(r) = self.output.connectivity_radius {
            positive("output.connectivity_radius", r)?;
        }
        if !(self.position_noise.is_finite() && (0.0..0.5).contains(&self.position_noise)) {
            return Err(bad(
                "position_noise",
                self.position_noise.to_string(),
                "must be in [0, 0.5) (units of dx)".into(),
            ));
        }
        if !(self.neighbor_skin.is_finite() && self.neighbor_skin >= 0.0) {
            return Err(bad(
                "neighbor_skin",
                self.neighbor_skin.to_string(),
                "must be finite and >= 0".into(),
            ));
        }
        for (k, &l) in self.box_size.iter().enumerate() {
            let n = l / self.dx;
            if (n - n.round()).abs() > 1e-6 * n.max(1.0) {
                return Err(bad(
                    "dx",
                    self.dx.to_string(),
                    format!("box[{k}] = {l} is not a whole number of spacings ({n})"),
                ));
            }
            if n.round() < 1.0 {
                return Err(bad(
                    "dx",
                    self.dx.to_string(),
                    format!("is larger than box[{k}] = {l}"),
                ));
            }
            // coarse particles of a dual-resolution scene have twice the smoothing length
            let h_max = if self.multi_resolution.is_some() {
                2.0 * self.h()
            } else {
                self.h()
            };
            let reach = crate::kernel::quintic::SUPPORT * h_max + self.neighbor_skin * self.h();
            if self.periodic[k] && 2.0 * reach > l {
                return Err(bad(
                    "dx",
                    self.dx.to_string(),
                    format!(
                        "the kernel reach {reach} (3h + skin, h of the coarsest particles) \
                         exceeds half of the periodic box[{k}] = {l}: use a smaller dx or a \
                         larger box"
                    ),
                ));
            }
        }
        let count: f64 = self
            .box_size
            .iter()
            .map(|l| (l / self.dx).round())
            .product();
        if count > u32::MAX as f64 {
            return Err(bad(
                "dx",
                self.dx.to_string(),
                format!(
                    "the box needs {count:.3e} particles; at most {} are supported",
                    u32::MAX
                ),
            ));
        }
        match &self.body_force {
            Some(BodyForce::Constant { acceleration }) => {
                if acceleration.len() != dim {
                    return Err(bad(
                        "body_force.acceleration",
                        format!("{acceleration:?}"),
                        format!("needs {dim} components"),
                    ));
                }
                if acceleration.iter().any(|a| !a.is_finite()) {
                    return Err(bad(
                        "body_force.acceleration",
                        format!("{acceleration:?}"),
                        "must be finite".into(),
                    ));
                }
            }
            Some(BodyForce::ReversePoiseuille { magnitude }) if !magnitude.is_finite() => {
                return Err(bad(
                    "body_force.magnitude",
                    magnitude.to_string(),
                    "must be finite".into(),
                ));
            }
            Some(BodyForce::ReversePoiseuille { .. }) | None => {}
        }
        if let Some(InitialVelocity::TaylorGreen { amplitude }) = &self.initial_velocity {
            if !amplitude.is_finite() {
                return Err(bad(
                    "initial_velocity.amplitude",
                    amplitude.to_string(),
                    "must be finite".into(),
                ));
            }
            if dim != 2 {
                return Err(bad(
                    "initial_velocity.kind",
                    "taylor_green".into(),
                    "is a 2D field; the box is 3D".into(),
                ));
            }
        }
        Ok(())
    }
}

/// Sets `a.b.c = value` in a YAML document; the value is parsed as YAML (`2`, `f32`,
/// `[1.0, 2.0]`). Creates missing intermediate mappings, so a typo still fails when the
/// typed scene is parsed (unknown key).
fn apply_override(doc: &mut Value, assignment: &str) -> Result<(), SphError> {
    let err = |reason: &str| SphError::Override {
        assignment: assignment.to_string(),
        reason: reason.to_string(),
    };
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| err("expected key=value"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(err("empty key"));
    }
    let value: Value = serde_yaml_ng::from_str(raw.trim())
        .map_err(|e| err(&format!("value is not valid YAML: {e}")))?;
    let mut node = doc;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let map = match node {
            Value::Mapping(m) => m,
            Value::Null => {
                *node = Value::Mapping(Default::default());
                match node {
                    Value::Mapping(m) => m,
                    _ => unreachable!("just assigned a mapping"),
                }
            }
            _ => return Err(err(&format!("`{}` is not a mapping", parts[..i].join(".")))),
        };
        let k = Value::String((*part).to_string());
        if i + 1 == parts.len() {
            map.insert(k, value);
            return Ok(());
        }
        node = map.entry(k).or_insert(Value::Null);
    }
    Ok(())
}

/// A name for scene text that did not come from a file.
pub fn inline_source() -> PathBuf {
    PathBuf::from("<string>")
}

#[cfg(test)]
mod tests {
    use super::*;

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
                matches!(e, SphError::SceneValue { .. }) && msg.contains(key),
                "{ov}: {msg}"
            );
        }
    }

    #[test]
    fn transport_velocity_defaults_to_adamis_background_pressure() {
        let s = parse(RPF, &["transport_velocity={}"]).unwrap();
        let tv = crate::Physics::from_scene(&s).transport.unwrap();
        let f = &s.fluid;
        assert_eq!(tv.pressure, f.density * f.sound_speed * f.sound_speed);
        assert!((tv.tau - 0.5 * s.h() / f.sound_speed).abs() < 1e-15);
        assert!(parse(RPF, &["transport_velocity.tau=1"]).is_err());
        assert!(
            crate::Physics::from_scene(&parse(RPF, &[]).unwrap())
                .transport
                .is_none()
        );
    }

    #[test]
    fn malformed_overrides_are_errors() {
        for ov in ["t_end", "=3", "a..b=1", "dx=[1"] {
            assert!(
                matches!(parse(RPF, &[ov]), Err(SphError::Override { .. })),
                "{ov}"
            );
        }
        // an override through a scalar
        assert!(matches!(
            parse(RPF, &["dx.x=1"]),
            Err(SphError::Override { .. })
        ));
    }
}
