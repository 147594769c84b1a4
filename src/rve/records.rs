//! The lab's records: the contract between a sweep and the fit.
//!
//! - [`YieldRow`]: one row of a sweep's `yield_points.csv` — the test's shape, friction,
//!   contact law, confining pressure and target Lode angle, then one yield point in
//!   compression-positive principal stresses (s1 ≥ s2 ≥ s3, Pa), its p, q, Lode angle and
//!   solid fraction, then the test's packing seed and the standard errors of the point's
//!   sin φ and solid fraction (empty where none was measured; a file without these three
//!   columns is read as having none);
//! - [`ElasticRow`]: one row of `elastic.csv` — a modulus at a strain (`bulk`: against the
//!   volumetric Hencky strain from the stress-free state; `shear_secant`, `shear_tangent`:
//!   against the deviatoric strain norm) with the pressure it was measured at;
//! - [`Modulus`]: the same modulus as one test's `summary.json` lists it (`elastic`);
//! - [`StateRecord`]: a packing's state as a summary gives it;
//! - [`TestSummary`]: what a sweep and the fit read back of a test's `summary.json`
//!   (written as a [`super::lab::TestReport`]).
//!
//! The CSV files are written and read through these types with the `csv` crate and serde:
//! the columns are the fields, in order ([`YIELD_COLUMNS`], [`ELASTIC_COLUMNS`]), numbers in
//! shortest round-trip form, so what the fit reads is bit for bit what the tests measured.
//! A reader names the file, the line and the column of any fault.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::dem::Measurement;

/// Columns of yield_points.csv, in order (the fields of [`YieldRow`]).
pub const YIELD_COLUMNS: [&str; 16] = [
    "shape",
    "friction",
    "contact_law",
    "pressure_pa",
    "lode_target_deg",
    "kind",
    "s1_pa",
    "s2_pa",
    "s3_pa",
    "p_pa",
    "q_pa",
    "lode_deg",
    "solid_fraction",
    "seed",
    "sin_phi_standard_error",
    "solid_fraction_standard_error",
];

/// The columns a reader of yield_points.csv needs: all but the last three, which came later
/// (a file without them has no seeds and no standard errors).
pub const YIELD_REQUIRED: &[&str] = YIELD_COLUMNS.as_slice().split_at(13).0;

/// Columns of elastic.csv, in order (the fields of [`ElasticRow`]).
pub const ELASTIC_COLUMNS: [&str; 8] = [
    "shape",
    "friction",
    "contact_law",
    "kind",
    "strain",
    "stress_pa",
    "modulus_pa",
    "p_pa",
];

/// One row of yield_points.csv (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct YieldRow {
    pub shape: String,
    pub friction: f64,
    pub contact_law: String,
    pub pressure_pa: f64,
    /// −30 triaxial compression, 30 extension, the target of a true-triaxial test; empty for
    /// a path without one.
    pub lode_target_deg: Option<f64>,
    /// peak | critical | dissipation
    pub kind: String,
    pub s1_pa: f64,
    pub s2_pa: f64,
    pub s3_pa: f64,
    pub p_pa: f64,
    pub q_pa: f64,
    pub lode_deg: f64,
    pub solid_fraction: f64,
    /// The test's packing seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The standard errors of the point's sin φ = (s1 − s3)/(s1 + s3) and solid fraction
    /// (rve::yield_point, module doc: batch means for the critical point, the local noise for
    /// the peak; empty for the dissipation point).
    #[serde(default)]
    pub sin_phi_standard_error: Option<f64>,
    #[serde(default)]
    pub solid_fraction_standard_error: Option<f64>,
}

impl YieldRow {
    /// The friction angle's standard error, degrees
    /// ([`super::yield_point::friction_angle_error_deg`]).
    pub fn friction_angle_standard_error_deg(&self) -> Option<f64> {
        let se = self.sin_phi_standard_error?;
        Some(super::yield_point::friction_angle_error_deg(
            self.s1_pa, self.s3_pa, se,
        ))
    }
}

/// One row of elastic.csv (module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElasticRow {
    pub shape: String,
    pub friction: f64,
    pub contact_law: String,
    /// bulk | shear_secant | shear_tangent
    pub kind: String,
    pub strain: f64,
    pub stress_pa: f64,
    pub modulus_pa: f64,
    pub p_pa: f64,
}

/// A modulus at a strain, as a test's summary.json lists it (rve::protocol module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Modulus {
    /// bulk | shear_secant | shear_tangent
    pub kind: String,
    /// bulk: volumetric Hencky strain from the stress-free state; shear: deviatoric strain norm.
    pub strain: f64,
    /// bulk: p; shear: ‖s − s₀‖ (secant) or the probe's Δσ_xy (tangent), Pa.
    pub stress_pa: f64,
    pub modulus_pa: f64,
    pub p_pa: f64,
}

/// The state of a packing as a test's summary.json gives it (`prepared`, `final`) and
/// `sandhom dem`'s summary: time, the stress invariants (compression positive), the stress
/// and strain tensors by rows (tension positive), structure and energies.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StateRecord {
    pub time_s: f64,
    pub step: u64,
    pub p_pa: f64,
    pub q_pa: f64,
    pub lode_deg: f64,
    pub principal_compression_pa: [f64; 3],
    pub stress_pa: [[f64; 3]; 3],
    pub strain: [[f64; 3]; 3],
    pub antisymmetric_pa: f64,
    pub solid_fraction: f64,
    pub coordination: f64,
    pub coordination_no_rattlers: f64,
    pub rattler_fraction: f64,
    pub contacts: usize,
    pub contact_points: usize,
    pub kinetic_j: f64,
    pub elastic_j: f64,
}

impl From<&Measurement> for StateRecord {
    fn from(m: &Measurement) -> Self {
        Self {
            time_s: m.time_s,
            step: m.step,
            p_pa: m.invariants.p_pa,
            q_pa: m.invariants.q_pa,
            lode_deg: m.invariants.lode_deg,
            principal_compression_pa: m.invariants.principal_pa,
            stress_pa: crate::math::rows(m.stress_pa),
            strain: crate::math::rows(m.strain),
            antisymmetric_pa: m.antisymmetric_pa,
            solid_fraction: m.solid_fraction,
            coordination: m.coordination,
            coordination_no_rattlers: m.coordination_no_rattlers,
            rattler_fraction: m.rattler_fraction,
            contacts: m.contacts,
            contact_points: m.contact_points,
            kinetic_j: m.kinetic_j,
            elastic_j: m.elastic_j,
        }
    }
}

/// A yield point as a test's summary.json lists it (`rve::yield_point::YieldPoint`); a value
/// that was not finite is written there as null and read back as NaN.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct YieldRecord {
    pub kind: String,
    #[serde(deserialize_with = "null_as_nan")]
    pub s1_pa: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub s2_pa: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub s3_pa: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub p_pa: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub q_pa: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub lode_deg: f64,
    #[serde(deserialize_with = "null_as_nan")]
    pub solid_fraction: f64,
    #[serde(default)]
    pub sin_phi_standard_error: Option<f64>,
    #[serde(default)]
    pub solid_fraction_standard_error: Option<f64>,
}

fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// What a sweep and the fit read of one test's summary.json (the other keys are the test's
/// own report).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TestSummary {
    pub shape: String,
    pub friction: f64,
    pub contact_law: String,
    pub pressure_pa: f64,
    /// The loading path's name (`rve::LoadPath::name`).
    pub protocol: String,
    #[serde(default)]
    pub lode_target_deg: Option<f64>,
    pub seed: u64,
    pub grains: u64,
    #[serde(default)]
    pub yield_points: Vec<YieldRecord>,
    #[serde(default)]
    pub elastic: Vec<Modulus>,
}

impl TestSummary {
    /// The summary.json at `path`, or `None` if there is none or it is not a finished test's.
    pub fn load(path: &Path) -> Option<Self> {
        let text = std::fs::read_to_string(path).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The target Lode angle of the test's path: −30 in triaxial compression, 30 in
    /// extension, the true-triaxial target, or none.
    pub fn lode_target_deg(&self) -> Option<f64> {
        match self.protocol.as_str() {
            "triaxial_compression" => Some(-30.0),
            "triaxial_extension" => Some(30.0),
            _ => self.lode_target_deg,
        }
    }

    /// The test's rows of yield_points.csv.
    pub fn yield_rows(&self) -> impl Iterator<Item = YieldRow> + '_ {
        let lode_target = self.lode_target_deg();
        self.yield_points.iter().map(move |q| YieldRow {
            shape: self.shape.clone(),
            friction: self.friction,
            contact_law: self.contact_law.clone(),
            pressure_pa: self.pressure_pa,
            lode_target_deg: lode_target,
            kind: q.kind.clone(),
            s1_pa: q.s1_pa,
            s2_pa: q.s2_pa,
            s3_pa: q.s3_pa,
            p_pa: q.p_pa,
            q_pa: q.q_pa,
            lode_deg: q.lode_deg,
            solid_fraction: q.solid_fraction,
            seed: Some(self.seed),
            sin_phi_standard_error: q.sin_phi_standard_error,
            solid_fraction_standard_error: q.solid_fraction_standard_error,
        })
    }

    /// The test's rows of elastic.csv.
    pub fn elastic_rows(&self) -> impl Iterator<Item = ElasticRow> + '_ {
        self.elastic.iter().map(|m| ElasticRow {
            shape: self.shape.clone(),
            friction: self.friction,
            contact_law: self.contact_law.clone(),
            kind: m.kind.clone(),
            strain: m.strain,
            stress_pa: m.stress_pa,
            modulus_pa: m.modulus_pa,
            p_pa: m.p_pa,
        })
    }
}

/// Why a records file cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordsError {
    #[error("{path}: cannot read: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: empty file")]
    Empty { path: PathBuf },
    #[error("{path}: missing column {column:?} (has {has})")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        has: String,
    },
    #[error("{path}:{line}: {message}")]
    Row {
        path: PathBuf,
        line: u64,
        message: String,
    },
}

/// The rows of a records CSV file (`columns` must all be in its header; others are ignored),
/// each with its line number; a number that is not finite is refused, naming its column.
pub fn read<T: DeserializeOwned>(
    path: &Path,
    columns: &[&'static str],
    finite: impl Fn(&T) -> Option<&'static str>,
) -> Result<Vec<(u64, T)>, RecordsError> {
    let text = std::fs::read_to_string(path).map_err(|cause| RecordsError::Io {
        path: path.to_owned(),
        cause,
    })?;
    if text.trim().is_empty() {
        return Err(RecordsError::Empty {
            path: path.to_owned(),
        });
    }
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let row_error = |line: u64, message: String| RecordsError::Row {
        path: path.to_owned(),
        line,
        message,
    };
    let header = reader
        .headers()
        .map_err(|e| row_error(1, e.to_string()))?
        .clone();
    for column in columns {
        if !header.iter().any(|h| h == *column) {
            return Err(RecordsError::MissingColumn {
                path: path.to_owned(),
                column,
                has: header.iter().collect::<Vec<_>>().join(","),
            });
        }
    }
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            row_error(line, e.to_string())
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let row: T = record
            .deserialize(Some(&header))
            .map_err(|e| row_error(line, e.to_string()))?;
        if let Some(column) = finite(&row) {
            return Err(row_error(line, format!("column {column} is not finite")));
        }
        rows.push((line, row));
    }
    Ok(rows)
}

/// The first column of a yield row that is not finite.
pub fn yield_row_finite(r: &YieldRow) -> Option<&'static str> {
    let numbers = [
        ("friction", r.friction),
        ("pressure_pa", r.pressure_pa),
        ("s1_pa", r.s1_pa),
        ("s2_pa", r.s2_pa),
        ("s3_pa", r.s3_pa),
        ("solid_fraction", r.solid_fraction),
    ];
    numbers
        .iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(c, _)| *c)
}

/// The first column of an elastic row that is not finite.
pub fn elastic_row_finite(r: &ElasticRow) -> Option<&'static str> {
    let numbers = [
        ("strain", r.strain),
        ("modulus_pa", r.modulus_pa),
        ("p_pa", r.p_pa),
    ];
    numbers
        .iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(c, _)| *c)
}

/// Write `rows` to `path` atomically (a temporary name beside it, then a rename), the
/// header `columns` first even when there are no rows.
pub fn write<T: Serialize>(
    path: &Path,
    columns: &[&str],
    rows: impl IntoIterator<Item = T>,
) -> std::io::Result<usize> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(columns)?;
    let mut n = 0;
    for row in rows {
        w.serialize(row)?;
        n += 1;
    }
    let bytes = w.into_inner().map_err(|e| e.into_error())?;
    crate::output::write_atomic(path, &bytes)?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header constants are the rows' fields in order: a row serialized with its own
    /// header gives [`YIELD_COLUMNS`] and [`ELASTIC_COLUMNS`].
    #[test]
    fn the_columns_are_the_fields_in_order() {
        fn header_of<T: Serialize>(row: T) -> String {
            let mut w = csv::Writer::from_writer(Vec::new());
            w.serialize(row).unwrap();
            let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
            text.lines().next().unwrap().to_owned()
        }
        let y = YieldRow {
            shape: "sphere".into(),
            friction: 0.5,
            contact_law: "linear".into(),
            pressure_pa: 5e4,
            lode_target_deg: None,
            kind: "peak".into(),
            s1_pa: 1.0,
            s2_pa: 1.0,
            s3_pa: 1.0,
            p_pa: 1.0,
            q_pa: 0.0,
            lode_deg: 0.0,
            solid_fraction: 0.6,
            seed: Some(1),
            sin_phi_standard_error: Some(0.01),
            solid_fraction_standard_error: None,
        };
        assert_eq!(header_of(&y), YIELD_COLUMNS.join(","));
        let e = ElasticRow {
            shape: "sphere".into(),
            friction: 0.5,
            contact_law: "linear".into(),
            kind: "bulk".into(),
            strain: 1e-3,
            stress_pa: 5e4,
            modulus_pa: 1e7,
            p_pa: 5e4,
        };
        assert_eq!(header_of(&e), ELASTIC_COLUMNS.join(","));
    }

    /// Numbers are written in shortest round-trip form and read back to the same bits; an
    /// empty target Lode angle is `None`.
    #[test]
    fn rows_read_back_bit_for_bit() {
        let dir = std::env::temp_dir().join(format!("sandhom-records-{}", std::process::id()));
        let path = dir.join("yield_points.csv");
        let rows: Vec<YieldRow> = (0..20)
            .map(|k| {
                let x = 1.0 / (k as f64 + 3.0);
                YieldRow {
                    shape: "dolos".into(),
                    friction: 0.1 * k as f64,
                    contact_law: "hertz".into(),
                    pressure_pa: 1e5 * x,
                    lode_target_deg: (k % 2 == 0).then_some(-30.0 + x),
                    kind: "critical".into(),
                    s1_pa: 3e5 * x,
                    s2_pa: 2e5 * x.sqrt(),
                    s3_pa: 1e-300 * x,
                    p_pa: x.exp(),
                    q_pa: x.ln(),
                    lode_deg: -x,
                    solid_fraction: x,
                    seed: (k % 3 != 0).then_some(k as u64),
                    sin_phi_standard_error: (k % 2 == 1).then_some(x * 1e-3),
                    solid_fraction_standard_error: Some(x * 1e-4),
                }
            })
            .collect();
        assert_eq!(write(&path, &YIELD_COLUMNS, &rows).unwrap(), rows.len());
        let back: Vec<YieldRow> = read(&path, &YIELD_COLUMNS, yield_row_finite)
            .unwrap()
            .into_iter()
            .map(|(_, r)| r)
            .collect();
        assert_eq!(back, rows);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.lines().nth(2).unwrap().contains(",hertz,"));
        assert!(text.lines().nth(2).unwrap().split(',').nth(4) == Some(""));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
