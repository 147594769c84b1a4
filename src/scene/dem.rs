//! The DEM scene: a packing under an imposed velocity gradient (`sandhom dem`).

use std::path::Path;

use glam::DMat3;
use serde::{Deserialize, Serialize};

use super::{SceneError, deserialize, read_table};
use crate::dem::contact::law::stiffness_number;
use crate::dem::{ContactModel, DemError, GrainKind, Integrator, Law};
use crate::grain::{self, Grain, RodShape};
use crate::rve::packing::PackingPlan;
use crate::rve::prepare::{Compaction, QuasiStatic};

/// `[grain]`: the shape of every grain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainSpec {
    /// sphere | hexapod | dolos | dodecafang | path to a .obj mesh (relative to the scene).
    pub shape: String,
    #[serde(default)]
    pub radius_m: Option<f64>,
    #[serde(default)]
    pub size_m: Option<f64>,
    #[serde(default)]
    pub aspect: Option<f64>,
    #[serde(default = "default_density")]
    pub density_kgm3: f64,
}

fn default_density() -> f64 {
    grain::DEFAULT_DENSITY_KGM3
}

/// The built-in shapes; any other `grain.shape` is a mesh path.
pub const BUILTIN_SHAPES: [&str; 4] = ["sphere", "hexapod", "dolos", "dodecafang"];

impl GrainSpec {
    /// The mesh file this grain is read from (relative to the scene), if it is not built in.
    pub fn mesh_path(&self) -> Option<&str> {
        (!BUILTIN_SHAPES.contains(&self.shape.as_str())).then_some(self.shape.as_str())
    }

    /// Build the grain (mesh paths are relative to `base`).
    pub fn build(&self, base: &Path) -> Result<Grain, grain::GrainError> {
        let rho = self.density_kgm3;
        let rods = |k| {
            Grain::rods(
                k,
                self.size_m.unwrap_or(grain::DEFAULT_SIZE_M),
                self.aspect.unwrap_or(grain::DEFAULT_ASPECT),
                rho,
                grain::DEFAULT_MASS_CELLS,
            )
        };
        match (self.shape.as_str(), RodShape::from_name(&self.shape)) {
            ("sphere", _) => Grain::sphere(self.radius_m.unwrap_or(grain::DEFAULT_RADIUS_M), rho),
            (_, Some(k)) => rods(k),
            (path, None) => Grain::from_obj(&base.join(path), rho, self.size_m),
        }
    }
}

/// `[packing]`: how the initial packing is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingSpec {
    pub grains: usize,
    #[serde(default)]
    pub seed: u64,
    /// Solid fraction of the random insertion.
    #[serde(default = "default_initial_fraction")]
    pub initial_solid_fraction: f64,
    /// Isotropic compaction target, Pa.
    pub pressure_pa: f64,
    /// Friction during compaction (0 gives a dense packing).
    #[serde(default)]
    pub compaction_friction: f64,
    /// Largest compaction strain rate, 1/s.
    #[serde(default = "default_compaction_rate")]
    pub max_compaction_rate_per_s: f64,
    /// Local damping during compaction.
    #[serde(default = "default_compaction_damping")]
    pub compaction_local_damping: f64,
    /// Quasi-static criteria ending the compaction (`rve::prepare`): every normal stress
    /// within this fraction of the target,
    #[serde(default = "default_axis_tolerance")]
    pub axis_tolerance: f64,
    /// the unbalanced-force ratio below this,
    #[serde(default = "default_unbalanced")]
    pub max_unbalanced: f64,
    /// and kinetic / elastic energy below this.
    #[serde(default = "default_kinetic_ratio")]
    pub max_kinetic_over_elastic: f64,
    /// Give up compacting after this many steps.
    #[serde(default = "default_compaction_steps")]
    pub max_compaction_steps: u64,
}

fn default_axis_tolerance() -> f64 {
    0.01
}
fn default_unbalanced() -> f64 {
    1e-2
}
fn default_kinetic_ratio() -> f64 {
    1e-4
}
fn default_compaction_steps() -> u64 {
    2_000_000
}

fn default_initial_fraction() -> f64 {
    0.3
}
fn default_compaction_rate() -> f64 {
    20.0
}
fn default_compaction_damping() -> f64 {
    0.3
}

/// `[contact]`: the contact law and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// linear | hertz
    pub law: String,
    /// Linear: normal stiffness, N/m (or give youngs_pa: kn = E R_eq).
    #[serde(default)]
    pub kn_npm: Option<f64>,
    /// Linear: tangential stiffness, N/m (default kt_over_kn kn).
    #[serde(default)]
    pub kt_npm: Option<f64>,
    #[serde(default = "default_kt_ratio")]
    pub kt_over_kn: f64,
    /// Hertz: Young's modulus of the grains, Pa; linear: kn = E R_eq when kn_npm is absent.
    #[serde(default)]
    pub youngs_pa: Option<f64>,
    #[serde(default = "default_poisson")]
    pub poisson: f64,
    pub friction: f64,
    #[serde(default = "default_restitution")]
    pub restitution: f64,
}

fn default_kt_ratio() -> f64 {
    0.3
}
fn default_poisson() -> f64 {
    0.25
}
fn default_restitution() -> f64 {
    0.5
}

impl ContactSpec {
    /// The contact model for grains of equivalent radius `r_eq` (m).
    pub fn model(&self, r_eq: f64) -> Result<ContactModel, String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(format!("contact.{name} must be positive, got {v}"))
            }
        };
        let law = match self.law.as_str() {
            "linear" => {
                let kn = match (self.kn_npm, self.youngs_pa) {
                    (Some(k), _) => positive("kn_npm", k)?,
                    (None, Some(e)) => positive("youngs_pa", e)? * r_eq,
                    (None, None) => return Err("a linear contact needs kn_npm or youngs_pa".into()),
                };
                let kt = match self.kt_npm {
                    Some(k) => positive("kt_npm", k)?,
                    None => positive("kt_over_kn", self.kt_over_kn)? * kn,
                };
                Law::Linear {
                    kn_npm: kn,
                    kt_npm: kt,
                }
            }
            "hertz" => {
                let e = self.youngs_pa.ok_or("a hertz contact needs youngs_pa")?;
                if !(self.poisson > -1.0 && self.poisson < 0.5) {
                    return Err(format!(
                        "contact.poisson must be in (-1, 0.5), got {}",
                        self.poisson
                    ));
                }
                Law::Hertz {
                    youngs_pa: positive("youngs_pa", e)?,
                    poisson: self.poisson,
                }
            }
            other => {
                return Err(format!(
                    "contact.law must be linear or hertz, got {other:?}"
                ));
            }
        };
        ContactModel::new(law, self.friction, self.restitution).map_err(|e| e.to_string())
    }
}

/// `[integrator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSpec {
    #[serde(default = "default_dt_fraction")]
    pub dt_fraction: f64,
    #[serde(default)]
    pub local_damping: f64,
    #[serde(default = "default_margin")]
    pub margin_fraction: f64,
}

fn default_dt_fraction() -> f64 {
    0.2
}
fn default_margin() -> f64 {
    0.2
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        Self {
            dt_fraction: default_dt_fraction(),
            local_damping: 0.0,
            margin_fraction: default_margin(),
        }
    }
}

/// `[loading]`: the imposed velocity gradient and when to stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadingSpec {
    /// L, 1/s, row-major: `velocity_gradient_per_s[i][j] = ∂v_i/∂x_j`.
    pub velocity_gradient_per_s: [[f64; 3]; 3],
    /// The run ends when the largest component of ∫ L dt reaches this (engineering shear
    /// for simple shear, axial strain for compression).
    pub strain: f64,
    /// Steps between rows of series.csv.
    #[serde(default = "default_output_interval")]
    pub output_interval_steps: u64,
    /// Steps between Rerun frames (with --rrd).
    #[serde(default = "default_rerun_interval")]
    pub rerun_interval_steps: u64,
}

fn default_output_interval() -> u64 {
    200
}
fn default_rerun_interval() -> u64 {
    1000
}

impl LoadingSpec {
    pub fn velocity_gradient(&self) -> DMat3 {
        DMat3::from_cols_array_2d(&self.velocity_gradient_per_s).transpose()
    }
}

/// The most grains a packing may have (each with its contacts takes about a kilobyte).
pub const MAX_GRAINS: usize = 10_000_000;

/// The least dimensionless contact stiffness κ a packing may be compacted at (see
/// [`stiffness_number`]): below it the grains overlap by more than about a tenth of their
/// size, and the contact law no longer describes touching grains.
pub const MIN_STIFFNESS_NUMBER: f64 = 10.0;

/// Checks shared by every scene that makes a packing.
pub fn check_setup(
    g: &GrainSpec,
    p: &PackingSpec,
    contact: &ContactSpec,
    i: &IntegratorSpec,
) -> Result<(), String> {
    let (lo, hi) = grain::SIZE_RANGE_M;
    for (key, v) in [("radius_m", g.radius_m), ("size_m", g.size_m)] {
        if let Some(v) = v
            && !(v >= lo && v <= hi)
        {
            return Err(format!(
                "grain.{key} must be in [{lo:e}, {hi:e}] m, got {v:e}"
            ));
        }
    }
    if let Some(a) = g.aspect
        && !(a > 0.0 && a <= 1.0)
    {
        return Err(format!("grain.aspect must be in (0, 1], got {a:e}"));
    }
    let (lo, hi) = grain::DENSITY_RANGE_KGM3;
    if !(g.density_kgm3 >= lo && g.density_kgm3 <= hi) {
        return Err(format!(
            "grain.density_kgm3 must be in [{lo:e}, {hi:e}] kg/m3, got {:e}",
            g.density_kgm3
        ));
    }
    if p.grains < 2 || p.grains > MAX_GRAINS {
        return Err(format!(
            "packing.grains must be 2 to {MAX_GRAINS}, got {}",
            p.grains
        ));
    }
    if !(p.pressure_pa > 0.0 && p.pressure_pa.is_finite()) {
        return Err(format!(
            "packing.pressure_pa must be positive, got {}",
            p.pressure_pa
        ));
    }
    if !(p.initial_solid_fraction >= 1e-3 && p.initial_solid_fraction < 0.5) {
        // Below a thousandth the cell is ten times a dense one's size and more: a gas that
        // takes for ever to compact, and at 1e-300 a cell no grid can cover.
        return Err(format!(
            "packing.initial_solid_fraction must be in [1e-3, 0.5), got {}",
            p.initial_solid_fraction
        ));
    }
    if !(p.axis_tolerance > 0.0 && p.max_unbalanced > 0.0 && p.max_kinetic_over_elastic > 0.0) {
        return Err(format!(
            "packing.axis_tolerance, max_unbalanced and max_kinetic_over_elastic must be positive, got {}, {}, {}",
            p.axis_tolerance, p.max_unbalanced, p.max_kinetic_over_elastic
        ));
    }
    if !(p.compaction_friction >= 0.0 && p.max_compaction_rate_per_s > 0.0) {
        return Err(format!(
            "packing.compaction_friction must be >= 0 and max_compaction_rate_per_s > 0, got {} and {}",
            p.compaction_friction, p.max_compaction_rate_per_s
        ));
    }
    contact.model(1.0)?;
    if !(i.dt_fraction > 0.0 && i.dt_fraction <= 0.5) {
        return Err(format!(
            "integrator.dt_fraction must be in (0, 0.5], got {}",
            i.dt_fraction
        ));
    }
    if !(0.0..1.0).contains(&i.local_damping) {
        return Err(format!(
            "integrator.local_damping must be in [0, 1), got {}",
            i.local_damping
        ));
    }
    Ok(())
}

/// A whole DEM scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemScene {
    #[serde(default)]
    pub description: String,
    pub grain: GrainSpec,
    pub packing: PackingSpec,
    pub contact: ContactSpec,
    #[serde(default)]
    pub integrator: IntegratorSpec,
    pub loading: LoadingSpec,
}

impl DemScene {
    /// Read `path` with `--set` overrides and check the values.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, SceneError> {
        let (table, text) = read_table(path, sets)?;
        let scene: Self = deserialize(path, table, &text, sets)?;
        scene.check().map_err(|message| SceneError::Invalid {
            path: path.to_owned(),
            message,
        })?;
        Ok(scene)
    }

    fn check(&self) -> Result<(), String> {
        check_setup(&self.grain, &self.packing, &self.contact, &self.integrator)?;
        let l = &self.loading;
        if !(l.strain > 0.0 && l.strain.is_finite()) {
            return Err(format!("loading.strain must be positive, got {}", l.strain));
        }
        if l.velocity_gradient()
            .to_cols_array()
            .iter()
            .all(|v| *v == 0.0)
        {
            return Err("loading.velocity_gradient_per_s is all zero: nothing would happen".into());
        }
        if l.output_interval_steps == 0 || l.rerun_interval_steps == 0 {
            return Err("loading intervals must be at least 1 step".into());
        }
        Ok(())
    }

    pub fn integrator(&self) -> Integrator {
        self.integrator.integrator()
    }
}

impl IntegratorSpec {
    pub fn integrator(&self) -> Integrator {
        Integrator {
            dt_fraction: self.dt_fraction,
            local_damping: self.local_damping,
            margin_fraction: self.margin_fraction,
        }
    }
}

impl DemScene {
    /// How the scene's packing is made (mesh paths are relative to `base`).
    pub fn packing_plan(&self, base: &Path) -> anyhow::Result<PackingPlan> {
        packing_plan(
            &self.grain,
            &self.packing,
            &self.contact,
            &self.integrator,
            base,
        )
    }
}

/// What a packing file must have been made with to be reused: every setting that shapes the
/// packing (the test friction is not one, it is applied after loading).
pub fn packing_provenance(
    grain: &GrainSpec,
    packing: &PackingSpec,
    contact: &ContactSpec,
    integrator: &IntegratorSpec,
) -> serde_json::Value {
    let mut contact = serde_json::to_value(contact).expect("contact spec serializes");
    if let Some(c) = contact.as_object_mut() {
        c.remove("friction");
    }
    serde_json::json!({
        "grain": grain,
        "packing": packing,
        "contact": contact,
        "integrator": integrator,
        "physics_revision": crate::dem::PHYSICS_REVISION,
    })
}

/// The packing plan of these settings (`rve::packing`): the grain built (mesh paths relative
/// to `base`), the contact model at the scene's friction, the compaction of `[packing]`.
pub fn packing_plan(
    grain: &GrainSpec,
    packing: &PackingSpec,
    contact: &ContactSpec,
    integrator: &IntegratorSpec,
    base: &Path,
) -> anyhow::Result<PackingPlan> {
    let built = grain.build(base)?;
    let kind = GrainKind::from_grain(&built);
    let model = contact
        .model(kind.equivalent_radius_m)
        .map_err(anyhow::Error::msg)?;
    let p = packing;
    let kappa = stiffness_number(model.law(), kind.equivalent_radius_m, p.pressure_pa);
    if kappa.is_nan() || kappa < MIN_STIFFNESS_NUMBER {
        return Err(DemError::Invalid(format!(
            "packing.pressure_pa {:e} Pa is too high for the contact stiffness (contact.{}): the \
             stiffness number κ is {kappa:.3e}, under {MIN_STIFFNESS_NUMBER}, so the grains \
             would overlap by about 1/κ of their size; lower the pressure or stiffen the contacts",
            p.pressure_pa,
            if matches!(model.law(), Law::Hertz { .. }) {
                "youngs_pa"
            } else {
                "kn_npm or youngs_pa"
            },
        ))
        .into());
    }
    Ok(PackingPlan {
        kind,
        model,
        integrator: integrator.integrator(),
        grains: p.grains,
        seed: p.seed,
        initial_solid_fraction: p.initial_solid_fraction,
        compaction_friction: p.compaction_friction,
        compaction_local_damping: p.compaction_local_damping,
        compaction: Compaction {
            pressure_pa: p.pressure_pa,
            max_rate_per_s: p.max_compaction_rate_per_s,
            response_steps: 200.0,
            criteria: QuasiStatic {
                axis_tolerance: p.axis_tolerance,
                max_unbalanced: p.max_unbalanced,
                max_kinetic_over_elastic: p.max_kinetic_over_elastic,
                check_every_steps: 200,
            },
            max_steps: p.max_compaction_steps,
        },
        provenance: packing_provenance(grain, packing, contact, integrator),
    })
}
