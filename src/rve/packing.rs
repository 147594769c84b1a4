//! Packings kept: the packing file, its cache key, and [`PackingPlan`], which prepares a
//! packing (compaction by [`super::prepare`]) or reuses a saved one (docs/DESIGN.md stage 2).
//!
//! A packing file (JSON, `format = "sandhom-packing"`, `version` = [`PACKING_VERSION`]) holds the
//! cell, every grain's pose and velocity, the contact histories (features and tangential
//! springs), the preparation report, and the caller's provenance (a JSON value: the scene's
//! grain, packing and contact settings), which is compared before a file is reused. Numbers
//! are written in shortest round-trip form, so a loaded packing is bit-identical to the saved.
//! Every cache of packings (a sweep's `packings/`, the viewer's) names its files by
//! [`packing_key`].

use std::path::{Path, PathBuf};

use anyhow::Context;
use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::prepare::{Compaction, PrepReport, compact};
use crate::dem::{
    Body, ContactHistory, ContactModel, DemError, GrainKind, Integrator, PeriodicCell, World,
};

/// The packing file format's version; files of another version are refused.
pub const PACKING_VERSION: u32 = 1;

/// The name of a packing's cache file: the 64-bit FNV-1a hash of its provenance (the JSON
/// text of the settings that shape it), as 16 hex digits. One key for every cache: a sweep's
/// `packings/` folder and the viewer's.
pub fn packing_key(provenance: &serde_json::Value) -> String {
    fnv1a(provenance.to_string().as_bytes())
}

/// The 64-bit FNV-1a hash of `bytes`, as 16 hex digits.
pub fn fnv1a(bytes: &[u8]) -> String {
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    });
    format!("{hash:016x}")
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

/// How a packing is made: the grain, the contact model and integrator of the test, the random
/// insertion and the compaction (module doc of [`super::prepare`]), and the provenance that
/// names it. The scene builds one (`scene::dem::packing_plan`); [`PackingPlan::prepare`] runs
/// it, and [`PackingPlan::load`], [`PackingPlan::start`] and [`PackingPlan::finish`] are its
/// steps apart, for callers that step the compaction themselves (the live viewer).
#[derive(Debug, Clone)]
pub struct PackingPlan {
    pub kind: GrainKind,
    /// The model the prepared world gets (the test's friction).
    pub model: ContactModel,
    /// The integrator the prepared world gets.
    pub integrator: Integrator,
    pub grains: usize,
    pub seed: u64,
    /// Solid fraction of the random insertion.
    pub initial_solid_fraction: f64,
    /// Friction and local damping during compaction.
    pub compaction_friction: f64,
    pub compaction_local_damping: f64,
    pub compaction: Compaction,
    /// What the packing file must have been made with to be reused: every setting that shapes
    /// the packing (the test friction is not one, it is applied after loading).
    pub provenance: serde_json::Value,
}

/// A packing ready for a test.
pub struct Prepared {
    pub world: World,
    pub report: PrepReport,
    /// Read from a packing file rather than compacted now.
    pub loaded: bool,
}

impl PackingPlan {
    /// Make the packing: insert at random, then compact isotropically to the target pressure
    /// at the compaction friction and damping, until quasi-static. With `file`, a packing
    /// already there (made with the same settings) is loaded instead, and a new one is saved
    /// there. Either way the world comes from the saved form, so a test from a fresh packing
    /// and from its file are identical. The world comes back at rest with the test's contact
    /// friction and integrator, its ledger restarted. `on_step` sees every compaction step.
    pub fn prepare(
        &self,
        file: Option<&Path>,
        on_step: impl FnMut(&World),
    ) -> anyhow::Result<Prepared> {
        if let Some(path) = file.filter(|f| f.exists()) {
            return self.load(path);
        }
        let (mut world, compaction) = self.start()?;
        let report = compact(&mut world, &compaction, on_step).context("compacting the packing")?;
        self.finish(&world, report, file)
    }

    /// The file of this packing in the cache folder `dir`.
    pub fn cache_file(&self, dir: &Path) -> PathBuf {
        dir.join(format!("{}.json", packing_key(&self.provenance)))
    }

    /// The friction the prepared world gets (not part of the provenance: a packing is reused
    /// at any test friction).
    pub fn set_friction(&mut self, mu: f64) {
        self.model = self.model.with_friction(mu);
    }

    /// Load a packing saved with the same settings (the provenance is checked).
    pub fn load(&self, path: &Path) -> anyhow::Result<Prepared> {
        let saved = PackingFile::load(path)?;
        saved.check_provenance(path, &self.provenance)?;
        let world = saved.world(vec![self.kind.clone()], self.model, self.integrator)?;
        Ok(Prepared {
            world,
            report: saved.report,
            loaded: true,
        })
    }

    /// The random insertion, set up for compaction (its friction and damping), and how to
    /// compact it.
    pub fn start(&self) -> anyhow::Result<(World, Compaction)> {
        let (cell, bodies) = crate::dem::pack::random_loose(
            &self.kind,
            self.grains,
            self.initial_solid_fraction,
            self.seed,
        )?;
        let model = self.model.with_friction(self.compaction_friction);
        let integrator = Integrator {
            local_damping: self.compaction_local_damping,
            ..self.integrator
        };
        let world = World::new(cell, vec![self.kind.clone()], bodies, model, integrator)?;
        Ok((world, self.compaction))
    }

    /// The compacted world, saved to `file` if given and rebuilt from its saved form with the
    /// test's friction and integrator.
    pub fn finish(
        &self,
        world: &World,
        report: PrepReport,
        file: Option<&Path>,
    ) -> anyhow::Result<Prepared> {
        let saved = PackingFile::capture(world, self.provenance.clone(), report);
        if let Some(path) = file {
            saved
                .save(path)
                .with_context(|| format!("writing the packing {}", path.display()))?;
        }
        let world = saved.world(vec![self.kind.clone()], self.model, self.integrator)?;
        Ok(Prepared {
            world,
            report,
            loaded: false,
        })
    }
}
