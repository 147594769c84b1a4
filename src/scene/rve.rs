//! The RVE test scene (`sandhom rve`): a packing and one loading path.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::dem::{ContactSpec, GrainSpec, IntegratorSpec, PackingSpec, check_setup};
use super::{SceneError, deserialize, read_table};

/// `[test]`: the loading path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TestSpec {
    /// triaxial_compression | triaxial_extension
    pub protocol: String,
    /// Target inertial number of the loading, I = rate d sqrt(rho / p).
    #[serde(default = "default_inertial")]
    pub inertial_number: f64,
    /// Axial strain at which the test ends.
    pub max_strain: f64,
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
}

impl RveScene {
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, SceneError> {
        let (table, text) = read_table(path, sets)?;
        let scene: Self = deserialize(path, table, &text)?;
        let invalid = |message: String| SceneError::Invalid {
            path: path.to_owned(),
            message,
        };
        check_setup(&scene.packing, &scene.contact, &scene.integrator).map_err(invalid)?;
        let t = &scene.test;
        if !matches!(
            t.protocol.as_str(),
            "triaxial_compression" | "triaxial_extension"
        ) {
            return Err(invalid(format!(
                "test.protocol must be triaxial_compression or triaxial_extension, got {:?}",
                t.protocol
            )));
        }
        if !(t.inertial_number > 0.0 && t.inertial_number < 0.1) {
            return Err(invalid(format!(
                "test.inertial_number must be in (0, 0.1), got {}",
                t.inertial_number
            )));
        }
        if !(t.max_strain > 0.0 && t.max_strain < 1.0) {
            return Err(invalid(format!(
                "test.max_strain must be in (0, 1), got {}",
                t.max_strain
            )));
        }
        if t.sample_steps == 0 || t.rerun_interval_steps == 0 {
            return Err(invalid("test intervals must be at least 1 step".into()));
        }
        Ok(scene)
    }
}
