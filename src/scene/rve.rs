//! The RVE test scene (`sandhom rve`): a packing and one loading path.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::dem::{
    ContactSpec, GrainSpec, IntegratorSpec, PackingSpec, check_setup, packing_plan,
    packing_provenance,
};
use super::{SceneError, deserialize, read_table};
use crate::rve::lab::TestSetup;
use crate::rve::packing::{PackingPlan, packing_key};
use crate::rve::protocol::{LoadPath, PROTOCOLS, Probes, Test};
use crate::rve::sweep::{Grid, Recipe, SweepPoint, packing_path};

/// `[test]`: the loading path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestSpec {
    /// isotropic | triaxial_compression | triaxial_extension | true_triaxial | simple_shear |
    /// simple_shear_constant_p
    pub protocol: String,
    /// true_triaxial: the Lode angle of the stress path, degrees (−30 compression, 30
    /// extension).
    #[serde(default = "default_lode")]
    pub lode_deg: f64,
    /// isotropic: compress to this multiple of the pressure, then unload to `isotropic_min_factor`.
    #[serde(default = "default_iso_max")]
    pub isotropic_max_factor: f64,
    #[serde(default = "default_iso_min")]
    pub isotropic_min_factor: f64,
    /// Loading strains at which to run a shear probe (ascending; empty: none).
    #[serde(default)]
    pub probe_strains: Vec<f64>,
    /// Probe amplitude (tensor shear strain).
    #[serde(default = "default_probe_amplitude")]
    pub probe_amplitude: f64,
    /// Probe strain rate as a fraction of the loading rate.
    #[serde(default = "default_probe_rate")]
    pub probe_rate_fraction: f64,
    /// Target inertial number of the loading, I = rate d sqrt(rho / p).
    #[serde(default = "default_inertial")]
    pub inertial_number: f64,
    /// Loading strain at which the test ends (with `steady_window`, its cap).
    pub max_strain: f64,
    /// Run until the last this much loading strain is steady (rve::protocol, module doc),
    /// `max_strain` the cap; absent: run to `max_strain`.
    #[serde(default)]
    pub steady_window: Option<f64>,
    /// Steps between samples (rows of series.csv).
    #[serde(default = "default_sample_steps")]
    pub sample_steps: u64,
    /// ΔD/ΔW above which the dissipation yield point is taken (supplement D).
    #[serde(default = "default_threshold")]
    pub dissipation_threshold: f64,
    /// Steps between Rerun frames (with --rrd).
    #[serde(default = "default_rerun")]
    pub rerun_interval_steps: u64,
}

fn default_lode() -> f64 {
    -30.0
}
fn default_iso_max() -> f64 {
    4.0
}
fn default_iso_min() -> f64 {
    0.05
}
fn default_probe_amplitude() -> f64 {
    1e-4
}
fn default_probe_rate() -> f64 {
    0.1
}
fn default_inertial() -> f64 {
    2.5e-4
}
fn default_sample_steps() -> u64 {
    500
}
fn default_threshold() -> f64 {
    0.5
}
fn default_rerun() -> u64 {
    2000
}

/// A whole RVE scene. The test's confining pressure is the packing's `pressure_pa`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RveScene {
    #[serde(default)]
    pub description: String,
    pub grain: GrainSpec,
    pub packing: PackingSpec,
    pub contact: ContactSpec,
    #[serde(default)]
    pub integrator: IntegratorSpec,
    pub test: TestSpec,
    /// The grid `sandhom sweep` runs (ignored by `sandhom rve`).
    #[serde(default)]
    pub sweep: Option<SweepSpec>,
}

/// `[sweep]`: a grid of tests, every combination of the lists (empty lists take the scene's
/// single value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    #[serde(default)]
    pub shapes: Vec<String>,
    #[serde(default)]
    pub frictions: Vec<f64>,
    #[serde(default)]
    pub pressures_pa: Vec<f64>,
    /// Lode angles of true-triaxial tests, degrees.
    #[serde(default)]
    pub lode_deg: Vec<f64>,
    /// Packing seeds: every test repeated on each seed's packing (rve::sweep: the seed
    /// spread); empty: the scene's `packing.seed`.
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// Also run an isotropic compression–unloading per shape, friction and pressure (the
    /// bulk modulus for elastic.csv).
    #[serde(default = "default_true")]
    pub bulk: bool,
}

fn default_true() -> bool {
    true
}

impl RveScene {
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, SceneError> {
        let (table, text) = read_table(path, sets)?;
        Self::from_table(path, table, text, sets)
    }

    /// A scene from its text (`path` names it in errors; built-in scenes).
    pub fn parse(path: &Path, text: &str, sets: &[String]) -> Result<Self, SceneError> {
        let (table, text) = super::parse_table(path, text.to_owned(), sets)?;
        Self::from_table(path, table, text, sets)
    }

    fn from_table(
        path: &Path,
        table: toml::Table,
        text: String,
        sets: &[String],
    ) -> Result<Self, SceneError> {
        let scene: Self = deserialize(path, table, &text, sets)?;
        let invalid = |message: String| SceneError::Invalid {
            path: path.to_owned(),
            message,
        };
        check_setup(
            &scene.grain,
            &scene.packing,
            &scene.contact,
            &scene.integrator,
        )
        .map_err(invalid)?;
        let t = &scene.test;
        let Some(path) = t.path() else {
            return Err(invalid(format!(
                "test.protocol must be one of {}, got {:?}",
                PROTOCOLS.join(", "),
                t.protocol
            )));
        };
        if !(t.lode_deg >= -30.0 && t.lode_deg <= 30.0) {
            return Err(invalid(format!(
                "test.lode_deg must be in [-30, 30], got {}",
                t.lode_deg
            )));
        }
        if !(t.isotropic_max_factor > 1.0
            && t.isotropic_min_factor > 0.0
            && t.isotropic_min_factor < 1.0)
        {
            return Err(invalid(format!(
                "test.isotropic_max_factor must exceed 1 and isotropic_min_factor be in (0, 1), got {} and {}",
                t.isotropic_max_factor, t.isotropic_min_factor
            )));
        }
        if t.probe_strains.windows(2).any(|w| w[1] < w[0])
            || !t.probe_strains.iter().all(|e| *e >= 0.0)
        {
            return Err(invalid(format!(
                "test.probe_strains must be ascending and non-negative, got {:?}",
                t.probe_strains
            )));
        }
        let probe_ok = t.probe_amplitude > 0.0
            && t.probe_amplitude < 0.01
            && t.probe_rate_fraction > 0.0
            && t.probe_rate_fraction <= 1.0;
        if !probe_ok {
            return Err(invalid(format!(
                "test.probe_amplitude must be in (0, 0.01) and probe_rate_fraction in (0, 1], got {} and {}",
                t.probe_amplitude, t.probe_rate_fraction
            )));
        }
        if let Some(sw) = &scene.sweep {
            if sw.lode_deg.iter().any(|l| !(*l >= -30.0 && *l <= 30.0)) {
                return Err(invalid(format!(
                    "sweep.lode_deg must lie in [-30, 30], got {:?}",
                    sw.lode_deg
                )));
            }
            if !sw.pressures_pa.iter().all(|p| *p > 0.0) || !sw.frictions.iter().all(|m| *m >= 0.0)
            {
                return Err(invalid(
                    "sweep.pressures_pa must be positive and sweep.frictions >= 0".into(),
                ));
            }
        }
        if !(t.inertial_number > 0.0 && t.inertial_number < 0.1) {
            return Err(invalid(format!(
                "test.inertial_number must be in (0, 0.1), got {}",
                t.inertial_number
            )));
        }
        let most = path.strain_limit();
        if !(t.max_strain > 0.0 && t.max_strain < most) {
            return Err(invalid(format!(
                "test.max_strain must be in (0, {most}) for {}, got {}",
                t.protocol, t.max_strain
            )));
        }
        if let Some(w) = t.steady_window
            && !(w > 0.0 && w < t.max_strain)
        {
            return Err(invalid(format!(
                "test.steady_window must be in (0, test.max_strain = {}), got {w}",
                t.max_strain
            )));
        }
        if t.steady_window.is_some() && !path.shears() {
            return Err(invalid(
                "test.steady_window is for shearing paths; the isotropic path has no critical state"
                    .into(),
            ));
        }
        if t.sample_steps == 0 || t.rerun_interval_steps == 0 {
            return Err(invalid("test intervals must be at least 1 step".into()));
        }
        Ok(scene)
    }
}

impl TestSpec {
    /// The loading path this spec names.
    pub fn path(&self) -> Option<LoadPath> {
        let mut path = LoadPath::from_name(&self.protocol, self.lode_deg)?;
        if let LoadPath::Isotropic {
            max_factor,
            min_factor,
        } = &mut path
        {
            *max_factor = self.isotropic_max_factor;
            *min_factor = self.isotropic_min_factor;
        }
        Some(path)
    }

    /// The test at confining pressure `pressure_pa`.
    pub fn test(&self, pressure_pa: f64) -> Test {
        Test {
            path: self.path().expect("checked when loaded"),
            pressure_pa,
            inertial_number: self.inertial_number,
            max_strain: self.max_strain,
            sample_steps: self.sample_steps,
            probes: Probes {
                pre_strains: self.probe_strains.clone(),
                amplitude: self.probe_amplitude,
                rate_fraction: self.probe_rate_fraction,
            },
            steady_window: self.steady_window,
        }
    }
}

impl RveScene {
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

    /// The lab test of this scene, read from `path` with the overrides `sets` (which the
    /// report names; mesh paths are relative to the scene's folder).
    pub fn setup(&self, path: &Path, sets: &[String]) -> anyhow::Result<TestSetup> {
        let base = path.parent().unwrap_or(Path::new("."));
        Ok(TestSetup {
            plan: self.packing_plan(base)?,
            test: self.test.test(self.packing.pressure_pa),
            dissipation_threshold: self.test.dissipation_threshold,
            scene: path.to_owned(),
            sets: sets.to_vec(),
            shape: self.grain.shape.clone(),
            contact_law: self.contact.law.clone(),
        })
    }

    /// The grid of the `[sweep]` table, empty lists filled with the scene's value; `None`
    /// without a table.
    pub fn grid(&self) -> Option<Grid> {
        let sw = self.sweep.as_ref()?;
        let or = |v: &Vec<f64>, d: f64| if v.is_empty() { vec![d] } else { v.clone() };
        Some(Grid {
            shapes: if sw.shapes.is_empty() {
                vec![self.grain.shape.clone()]
            } else {
                sw.shapes.clone()
            },
            frictions: or(&sw.frictions, self.contact.friction),
            pressures_pa: or(&sw.pressures_pa, self.packing.pressure_pa),
            lode_deg: sw.lode_deg.clone(),
            seeds: sw.seeds.clone(),
            bulk: sw.bulk,
            protocol: self.test.protocol.clone(),
            scene_lode_deg: self.test.lode_deg,
        })
    }

    /// The sweep's tests (`rve::sweep`) of the scene read from `path` with `sets`, their
    /// packings under `out`; `None` without a `[sweep]` table.
    pub fn sweep_points(
        &self,
        path: &Path,
        sets: &[String],
        out: &Path,
    ) -> Option<Vec<SweepPoint<SceneTest>>> {
        let points = self.grid()?.points();
        Some(
            points
                .into_iter()
                .map(|g| {
                    let mut s = self.clone();
                    s.sweep = None;
                    s.grain.shape = g.shape.clone();
                    s.contact.friction = g.friction;
                    s.packing.pressure_pa = g.pressure_pa;
                    s.test.protocol = g.protocol.clone();
                    s.test.lode_deg = g.lode_deg;
                    if let Some(seed) = g.seed {
                        s.packing.seed = seed;
                    }
                    if g.bulk {
                        s.test.probe_strains.clear();
                    }
                    let provenance =
                        packing_provenance(&s.grain, &s.packing, &s.contact, &s.integrator);
                    SweepPoint {
                        packing: packing_path(out, &g, &packing_key(&provenance)),
                        grid: g,
                        recipe: SceneTest {
                            scene: s,
                            path: path.to_owned(),
                            sets: sets.to_vec(),
                        },
                    }
                })
                .collect(),
        )
    }
}

/// One test of a sweep as the scene makes it: the scene with the grid point's values.
pub struct SceneTest {
    pub scene: RveScene,
    pub path: PathBuf,
    pub sets: Vec<String>,
}

impl Recipe for SceneTest {
    fn setup(&self) -> anyhow::Result<TestSetup> {
        self.scene.setup(&self.path, &self.sets)
    }

    /// The scene with the grid point's values (its description aside: it shapes nothing),
    /// the hash of a mesh grain's file, and sandhom's version.
    fn identity(&self) -> serde_json::Value {
        let mut scene = self.scene.clone();
        scene.description.clear();
        let mesh = scene.grain.mesh_path().map(|mesh| {
            let base = self.path.parent().unwrap_or(Path::new("."));
            std::fs::read(base.join(mesh))
                .map(|bytes| crate::rve::packing::fnv1a(&bytes))
                .unwrap_or_else(|e| format!("unreadable: {e}"))
        });
        serde_json::json!({
            "scene": scene,
            "mesh_fnv1a": mesh,
            "sandhom": env!("CARGO_PKG_VERSION"),
            "physics_revision": crate::dem::PHYSICS_REVISION,
            "lab_revision": crate::rve::protocol::LAB_REVISION,
        })
    }
}
