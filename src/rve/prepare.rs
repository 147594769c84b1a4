//! Packing preparation (docs/DESIGN.md stage 2): servo-controlled isotropic compaction to a
//! quasi-static state, and packing files so every test of a sweep starts from the same state.
//!
//! Compaction starts from a seeded random insertion ([`crate::dem::pack::random_loose`]) and
//! drives the three normal stresses to `−p0` with the [`MixedControl`] servo (shear strain
//! rates held at zero), with a chosen friction (0 gives the densest packing; the test friction
//! gives a loose one) and local damping. It ends only when the packing is **quasi-static**,
//! checked every `check_every_steps` steps, all of:
//! - every normal stress within `axis_tolerance` (default 1%) of `p0`;
//! - the unbalanced-force ratio (mean net force on a grain / mean contact force) below
//!   `max_unbalanced` (default 1e-2);
//! - kinetic / elastic energy below `max_kinetic_over_elastic` (default 1e-4), the kinetic
//!   energy being that of the grains in contact: a rattler spinning or flying in its cage
//!   carries no stress, and local damping (proportional to force) cannot slow it, so it would
//!   hold the ratio up forever (the report gives the ratio with rattlers too).
//!
//! A packing file (JSON, `format = "sandhom-packing"`, `version` = [`PACKING_VERSION`]) holds the
//! cell, every grain's pose and velocity, the contact histories (features and tangential
//! springs), the preparation report, and the caller's provenance (a JSON value: the scene's
//! grain, packing and contact settings), which is compared before a file is reused. Numbers
//! are written in shortest round-trip form, so a loaded packing is bit-identical to the saved.

use std::path::{Path, PathBuf};

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::control::MixedControl;
use crate::dem::{
    Body, ContactHistory, ContactModel, DemError, GrainKind, Integrator, PeriodicCell, World,
};

/// The packing file format's version; files of another version are refused.
pub const PACKING_VERSION: u32 = 1;

/// The name of a packing's cache file: the 64-bit FNV-1a hash of its provenance (the JSON
/// text of the settings that shape it), as 16 hex digits. One key for every cache: a sweep's
/// `packings/` folder and the viewer's.
pub fn packing_key(provenance: &serde_json::Value) -> String {
    let hash = provenance
        .to_string()
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
        });
    format!("{hash:016x}")
}

/// When a packing counts as quasi-static (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QuasiStatic {
    pub axis_tolerance: f64,
    pub max_unbalanced: f64,
    pub max_kinetic_over_elastic: f64,
    pub check_every_steps: u64,
}

impl Default for QuasiStatic {
    fn default() -> Self {
        Self {
            axis_tolerance: 0.01,
            max_unbalanced: 1e-2,
            max_kinetic_over_elastic: 1e-4,
            check_every_steps: 200,
        }
    }
}

/// How to compact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compaction {
    /// Target pressure p0, Pa (compression positive).
    pub pressure_pa: f64,
    /// Largest strain rate of the servo, 1/s.
    pub max_rate_per_s: f64,
    /// Servo response time, in time steps.
    pub response_steps: f64,
    pub criteria: QuasiStatic,
    /// Give up after this many steps.
    pub max_steps: u64,
}

/// The state a preparation ended in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrepReport {
    pub steps: u64,
    /// The three normal stresses, compression positive, Pa.
    pub normal_stress_pa: [f64; 3],
    pub unbalanced_force_ratio: f64,
    /// Kinetic energy of the grains in contact over the elastic energy.
    pub kinetic_over_elastic: f64,
    /// The same with every grain's kinetic energy.
    pub total_kinetic_over_elastic: f64,
    pub solid_fraction: f64,
    pub coordination: f64,
    pub criteria: QuasiStatic,
}

/// What the quasi-static checks see now.
pub fn quasi_static_state(world: &World, steps: u64, criteria: QuasiStatic) -> PrepReport {
    let m = world.measure();
    let s = m.stress_pa;
    PrepReport {
        steps,
        normal_stress_pa: [-s.x_axis.x, -s.y_axis.y, -s.z_axis.z],
        unbalanced_force_ratio: world.unbalanced_force_ratio(),
        kinetic_over_elastic: world.kinetic_energy_in_contact()
            / world.elastic_energy().max(1e-300),
        total_kinetic_over_elastic: world.kinetic_energy() / world.elastic_energy().max(1e-300),
        solid_fraction: m.solid_fraction,
        coordination: m.coordination,
        criteria,
    }
}

impl PrepReport {
    /// Whether every criterion holds at target pressure `p0`.
    pub fn settled(&self, p0: f64) -> bool {
        let c = &self.criteria;
        self.normal_stress_pa
            .iter()
            .all(|s| (s / p0 - 1.0).abs() < c.axis_tolerance)
            && self.unbalanced_force_ratio < c.max_unbalanced
            && self.kinetic_over_elastic < c.max_kinetic_over_elastic
    }
}

/// Compact `world` isotropically to `c.pressure_pa` with its current friction and integrator
/// until it is quasi-static (module doc). The cell is left at rest. `on_step` sees the world
/// after every step.
pub fn compact(
    world: &mut World,
    c: &Compaction,
    mut on_step: impl FnMut(&World),
) -> Result<PrepReport, DemError> {
    let mut compactor = Compactor::new(*c, world);
    loop {
        if let Some(report) = compactor.step(world)? {
            return Ok(report);
        }
        on_step(world);
    }
}

/// The compaction of [`compact`] one step at a time, for callers that interleave it with
/// other work (the live viewer).
#[derive(Debug, Clone)]
pub struct Compactor {
    pub compaction: Compaction,
    servo: MixedControl,
    /// Steps taken.
    pub steps: u64,
}

impl Compactor {
    pub fn new(c: Compaction, world: &World) -> Self {
        let servo =
            MixedControl::isotropic(c.pressure_pa, c.max_rate_per_s, c.response_steps * world.dt);
        Self {
            compaction: c,
            servo,
            steps: 0,
        }
    }

    /// Check the criteria when due, then take one step. `Some(report)` when the packing is
    /// quasi-static (no step taken; the cell is left at rest); an error when it is not after
    /// `max_steps`.
    pub fn step(&mut self, world: &mut World) -> Result<Option<PrepReport>, DemError> {
        let c = &self.compaction;
        let steps = self.steps;
        if steps.is_multiple_of(c.criteria.check_every_steps.max(1)) {
            world.refresh_time_step();
            self.servo.response_s = c.response_steps * world.dt;
            if steps > 0 {
                let report = quasi_static_state(world, steps, c.criteria);
                if report.settled(c.pressure_pa) {
                    world.set_velocity_gradient(DMat3::ZERO);
                    return Ok(Some(report));
                }
                if steps >= c.max_steps {
                    world.set_velocity_gradient(DMat3::ZERO);
                    return Err(DemError::Invalid(format!(
                        "compaction to {:e} Pa is not quasi-static after {steps} steps: normal \
                         stresses {:.4e} {:.4e} {:.4e} Pa, unbalanced force {:.2e} (max {:.0e}), \
                         kinetic/elastic {:.2e} (max {:.0e})",
                        c.pressure_pa,
                        report.normal_stress_pa[0],
                        report.normal_stress_pa[1],
                        report.normal_stress_pa[2],
                        report.unbalanced_force_ratio,
                        c.criteria.max_unbalanced,
                        report.kinetic_over_elastic,
                        c.criteria.max_kinetic_over_elastic,
                    )));
                }
            }
        }
        let l = self.servo.velocity_gradient(world, world.dt);
        world.set_velocity_gradient(l);
        world.step()?;
        self.steps += 1;
        Ok(None)
    }
}

/// Why a packing file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PackingError {
    #[error("{path}: cannot read the packing: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: not a sandhom packing file: {message}")]
    Format { path: PathBuf, message: String },
    #[error(
        "{path}: packing file version {found}, this sandhom reads version {PACKING_VERSION}; \
         delete it to prepare the packing again"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: {message}")]
    Mismatch { path: PathBuf, message: String },
}

/// One grain in a packing file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SavedBody {
    pub kind: u32,
    pub position_m: [f64; 3],
    /// Body-to-world rotation, x y z w.
    pub orientation: [f64; 4],
    pub velocity_ms: [f64; 3],
    pub angular_momentum: [f64; 3],
}

/// A saved packing (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PackingFile {
    pub format: String,
    pub version: u32,
    pub sandhom_version: String,
    /// The caller's description of how the packing was made; compared on reuse.
    pub provenance: serde_json::Value,
    pub report: PrepReport,
    /// Lattice matrix, columns are the cell vectors, m.
    pub cell_h_m: [[f64; 3]; 3],
    /// Cumulated strain ∫ sym(L) dt of the preparation.
    pub cell_strain: [[f64; 3]; 3],
    pub time_s: f64,
    pub step: u64,
    pub bodies: Vec<SavedBody>,
    pub contacts: Vec<ContactHistory>,
}

impl PackingFile {
    /// Capture `world` (at rest: its velocity gradient is not saved).
    pub fn capture(world: &World, provenance: serde_json::Value, report: PrepReport) -> Self {
        Self {
            format: "sandhom-packing".into(),
            version: PACKING_VERSION,
            sandhom_version: env!("CARGO_PKG_VERSION").into(),
            provenance,
            report,
            cell_h_m: world.cell.h().to_cols_array_2d(),
            cell_strain: world.cell.strain.to_cols_array_2d(),
            time_s: world.time_s,
            step: world.step,
            bodies: world
                .bodies
                .iter()
                .map(|b| SavedBody {
                    kind: b.kind,
                    position_m: b.position_m.to_array(),
                    orientation: b.orientation.to_array(),
                    velocity_ms: b.velocity_ms.to_array(),
                    angular_momentum: b.angular_momentum.to_array(),
                })
                .collect(),
            contacts: world.contact_histories(),
        }
    }

    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        crate::output::write_json(path, self)
    }

    pub fn load(path: &Path) -> Result<Self, PackingError> {
        let text = std::fs::read_to_string(path).map_err(|cause| PackingError::Io {
            path: path.to_owned(),
            cause,
        })?;
        let format = |message: String| PackingError::Format {
            path: path.to_owned(),
            message,
        };
        let head: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| format(e.to_string()))?;
        if head.get("format").and_then(|f| f.as_str()) != Some("sandhom-packing") {
            return Err(format("no `format: \"sandhom-packing\"`".into()));
        }
        let found = head.get("version").and_then(|v| v.as_u64()).unwrap_or(0) as u32;
        if found != PACKING_VERSION {
            return Err(PackingError::Version {
                path: path.to_owned(),
                found,
            });
        }
        serde_json::from_value(head).map_err(|e| format(e.to_string()))
    }

    /// Check that the file was made as `provenance` says.
    pub fn check_provenance(
        &self,
        path: &Path,
        provenance: &serde_json::Value,
    ) -> Result<(), PackingError> {
        if &self.provenance == provenance {
            return Ok(());
        }
        Err(PackingError::Mismatch {
            path: path.to_owned(),
            message: format!(
                "the packing was prepared with other settings ({}) than asked ({}); delete it or \
                 point to another file",
                self.provenance, provenance
            ),
        })
    }

    /// The world this packing describes, with the given grains, contact model and integrator.
    pub fn world(
        &self,
        kinds: Vec<GrainKind>,
        model: ContactModel,
        integrator: Integrator,
    ) -> Result<World, DemError> {
        let cell = {
            let mut c = PeriodicCell::new(DMat3::from_cols_array_2d(&self.cell_h_m));
            c.strain = DMat3::from_cols_array_2d(&self.cell_strain);
            c
        };
        let bodies = self
            .bodies
            .iter()
            .map(|b| Body {
                kind: b.kind,
                position_m: DVec3::from_array(b.position_m),
                orientation: DQuat::from_array(b.orientation),
                velocity_ms: DVec3::from_array(b.velocity_ms),
                angular_momentum: DVec3::from_array(b.angular_momentum),
            })
            .collect();
        let mut w = World::with_histories(
            cell,
            kinds,
            bodies,
            model,
            integrator,
            self.contacts.clone(),
        )?;
        w.time_s = self.time_s;
        w.step = self.step;
        w.refresh_time_step();
        w.ledger.start(w.kinetic_energy(), w.elastic_energy());
        Ok(w)
    }
}
