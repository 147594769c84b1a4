//! The material card: what the MPM runs (docs/DESIGN.md stages 3 and 4), a versioned TOML file.
//!
//! ```toml
//! schema_version = 1                  # this file's format; other versions are refused
//! name = "sand_mc30"                  # free text
//! density_kgm3 = 1600.0               # bulk density (grain density x solid fraction)
//! dilatancy_angle_deg = 0.0           # plastic potential ψ (0: no volume change in flow)
//!
//! [elasticity]                        # short form: constant moduli
//! bulk_modulus_pa = 1.0e7
//! shear_modulus_pa = 6.0e6
//! # general form instead: tables of tangent modulus against strain
//! # [elasticity.bulk_curve]  strain = [...] (volumetric Hencky strain, compression +)
//! #                          modulus_pa = [...]
//! # [elasticity.shear_curve] strain = [...] (deviatoric Hencky strain norm)
//! #                          modulus_pa = [...]
//! # [elasticity.bulk_power_law], [elasticity.shear_power_law]: reference only
//!
//! [yield]
//! model = "mohr_coulomb"              # the one the MPM uses: mohr_coulomb | nonlinear_mc | drucker_prager
//! [yield.mohr_coulomb]                # (s1 − s3) = 2 c cos φ + (s1 + s3) sin φ
//! friction_angle_deg = 30.0
//! cohesion_pa = 0.0
//! [yield.drucker_prager]              # q = slope p + cohesion_pa
//! slope = 1.2
//! cohesion_pa = 0.0
//! [yield.nonlinear_mc]                # τ = a (σ_n + tension_pa)^exponent, a in Pa^(1 − exponent)
//! a = 0.6
//! tension_pa = 0.0
//! exponent = 1.0
//!
//! [fit]                               # written by `sandhom fit`: quality of every model
//! [provenance]                        # written by `sandhom fit`: where the data came from
//! ```
//!
//! Stresses in the yield models are compression-positive principal stresses (see
//! [`super::surface`], where each surface is defined precisely). Curves are held at
//! their end values outside their strain range ([`super::elasticity`]). Unknown keys are
//! refused, so a key in the wrong unit (`cohesion_kpa`) is an error, not ignored.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::elasticity::{Curve, PowerLaw};
use super::surface::Surface;

/// The card format's version.
pub const SCHEMA_VERSION: u32 = 1;

/// The range of an elastic modulus, Pa: from a jelly to ten times diamond's bulk modulus.
pub const MODULUS_RANGE_PA: (f64, f64) = (1.0, 1e13);

/// Why a card cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CardError {
    #[error("{path}: cannot read the material card: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialCard {
    pub schema_version: u32,
    #[serde(default)]
    pub name: String,
    pub density_kgm3: f64,
    #[serde(default)]
    pub dilatancy_angle_deg: f64,
    pub elasticity: Elasticity,
    #[serde(rename = "yield")]
    pub yield_surface: YieldTable,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitReport>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

/// `[elasticity]`: constants (short form) or curves (general form).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Elasticity {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_modulus_pa: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_modulus_pa: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_curve: Option<Curve>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_curve: Option<Curve>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_power_law: Option<PowerLaw>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_power_law: Option<PowerLaw>,
}

impl Elasticity {
    /// Tangent bulk modulus at volumetric Hencky strain `ev` (compression positive), Pa.
    pub fn bulk_modulus(&self, ev: f64) -> f64 {
        match (&self.bulk_curve, self.bulk_modulus_pa) {
            (Some(c), _) => c.at(ev),
            (None, Some(b)) => b,
            _ => f64::NAN,
        }
    }
    /// Tangent shear modulus at deviatoric strain norm `ed`, Pa.
    pub fn shear_modulus(&self, ed: f64) -> f64 {
        match (&self.shear_curve, self.shear_modulus_pa) {
            (Some(c), _) => c.at(ed),
            (None, Some(m)) => m,
            _ => f64::NAN,
        }
    }
    /// The largest moduli anywhere (for the MPM's time step), Pa.
    pub fn max_moduli(&self) -> (f64, f64) {
        let max = |c: &Option<Curve>, k: Option<f64>| match (c, k) {
            (Some(c), _) => c.modulus_pa.iter().copied().fold(0.0, f64::max),
            (None, Some(k)) => k,
            _ => f64::NAN,
        };
        (
            max(&self.bulk_curve, self.bulk_modulus_pa),
            max(&self.shear_curve, self.shear_modulus_pa),
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MohrCoulombCard {
    pub friction_angle_deg: f64,
    pub cohesion_pa: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DruckerPragerCard {
    /// q = slope p + cohesion_pa at yield.
    pub slope: f64,
    pub cohesion_pa: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NonlinearMcCard {
    /// τ = a (σ_n + tension_pa)^exponent, a in Pa^(1 − exponent).
    pub a: f64,
    pub tension_pa: f64,
    pub exponent: f64,
}

/// `[yield]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YieldTable {
    /// mohr_coulomb | nonlinear_mc | drucker_prager: the model the MPM uses.
    pub model: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mohr_coulomb: Option<MohrCoulombCard>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drucker_prager: Option<DruckerPragerCard>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nonlinear_mc: Option<NonlinearMcCard>,
}

impl YieldTable {
    /// The surface of the chosen model.
    pub fn surface(&self) -> Option<Surface> {
        self.surface_of(&self.model)
    }
    pub fn surface_of(&self, model: &str) -> Option<Surface> {
        match model {
            "mohr_coulomb" => self.mohr_coulomb.map(|m| Surface::MohrCoulomb {
                friction_angle_deg: m.friction_angle_deg,
                cohesion_pa: m.cohesion_pa,
            }),
            "drucker_prager" => self.drucker_prager.map(|d| Surface::DruckerPrager {
                slope: d.slope,
                cohesion_pa: d.cohesion_pa,
            }),
            "nonlinear_mc" => self.nonlinear_mc.map(|n| Surface::NonlinearMc {
                a: n.a,
                tension_pa: n.tension_pa,
                exponent: n.exponent,
            }),
            _ => None,
        }
    }
}

/// Fit quality (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    pub points: usize,
    pub parameters: usize,
    pub rms_pa: f64,
    /// RMS over the mean pressure of the points.
    pub rms_relative: f64,
    pub r_squared: f64,
    pub aic: f64,
}

/// A parameter with its 95% bootstrap interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub name: String,
    pub value: f64,
    pub ci95: [f64; 2],
}

/// One model's fit in `[fit]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFit {
    pub model: String,
    pub parameters: Vec<Estimate>,
    pub quality: Quality,
}

/// One model's intercept (cohesion or tension) tested against zero (`fit::yield_surface`'s
/// module doc): which the card kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NestedChoice {
    pub model: String,
    /// cohesion_pa | tension_pa
    pub parameter: String,
    /// The intercept fitted free, Pa.
    pub free_value_pa: f64,
    /// The likelihood ratio of free against zero, and its 5% critical value.
    pub statistic: f64,
    pub critical: f64,
    /// "zero" (the simpler model) or "free" (the data reject zero).
    pub kept: String,
}

/// `[fit]`: how the card was fitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitReport {
    /// peak | critical | dissipation
    pub kind: String,
    pub best_by_aic: String,
    pub bootstrap_resamples: usize,
    /// The points that came with a standard error, by which the fit weighted them and the
    /// bootstrap drew them (fit::yield_surface, module doc); the others took the median.
    #[serde(default)]
    pub weighted_points: usize,
    /// The range of the fitted points' mean pressures p, Pa: outside it a scene extrapolates
    /// (`sandhom mpm` reports how much).
    #[serde(default)]
    pub pressure_range_pa: Option<[f64; 2]>,
    /// Each model's intercept against zero; `models` holds the variant kept.
    #[serde(default)]
    pub nested: Vec<NestedChoice>,
    pub models: Vec<ModelFit>,
}

/// `[provenance]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    pub source: String,
    pub shapes: Vec<String>,
    pub frictions: Vec<f64>,
    pub contact_laws: Vec<String>,
    pub grains: Vec<u64>,
    pub seeds: Vec<u64>,
    pub sandhom_version: String,
    pub git_commit: String,
}

impl MaterialCard {
    /// A card with constant moduli and a Mohr–Coulomb surface.
    pub fn mohr_coulomb(
        density_kgm3: f64,
        bulk_pa: f64,
        shear_pa: f64,
        friction_angle_deg: f64,
        cohesion_pa: f64,
    ) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            name: String::new(),
            density_kgm3,
            dilatancy_angle_deg: 0.0,
            elasticity: Elasticity {
                bulk_modulus_pa: Some(bulk_pa),
                shear_modulus_pa: Some(shear_pa),
                ..Default::default()
            },
            yield_surface: YieldTable {
                model: "mohr_coulomb".into(),
                mohr_coulomb: Some(MohrCoulombCard {
                    friction_angle_deg,
                    cohesion_pa,
                }),
                drucker_prager: None,
                nonlinear_mc: None,
            },
            fit: None,
            provenance: None,
        }
    }

    pub fn load(path: &Path) -> Result<Self, CardError> {
        let text = std::fs::read_to_string(path).map_err(|cause| CardError::Io {
            path: path.to_owned(),
            cause,
        })?;
        Self::parse(path, &text)
    }

    pub fn parse(path: &Path, text: &str) -> Result<Self, CardError> {
        let parse_error = |e: toml::de::Error| CardError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let value: toml::Value = toml::from_str(text).map_err(parse_error)?;
        if let Some((key, v)) = crate::input::non_finite(&value, "", &[]) {
            return Err(CardError::Invalid {
                path: path.to_owned(),
                message: crate::input::not_finite_message(&key, v),
            });
        }
        let card: Self = toml::from_str(text).map_err(parse_error)?;
        card.check().map_err(|message| CardError::Invalid {
            path: path.to_owned(),
            message,
        })?;
        Ok(card)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a card serializes")
    }

    /// Check the card's values (the messages name the key): each in its stated range ([`MODULUS_RANGE_PA`],
    /// [`crate::grain::DENSITY_RANGE_KGM3`], the surfaces' own), finite, the tables consistent.
    pub fn check(&self) -> Result<(), String> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(format!(
                "schema_version {} is not supported (this sandhom reads {SCHEMA_VERSION})",
                self.schema_version
            ));
        }
        let within = |name: &str, v: f64, (lo, hi): (f64, f64), unit: &str| {
            if v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!(
                    "{name} must be in [{lo:e}, {hi:e}] {unit}, got {v:e}"
                ))
            }
        };
        let pos = |name: &str, v: f64| within(name, v, MODULUS_RANGE_PA, "Pa");
        within(
            "density_kgm3",
            self.density_kgm3,
            crate::grain::DENSITY_RANGE_KGM3,
            "kg/m3",
        )?;
        let e = &self.elasticity;
        match (
            e.bulk_modulus_pa,
            e.shear_modulus_pa,
            &e.bulk_curve,
            &e.shear_curve,
        ) {
            (Some(b), Some(m), None, None) => {
                pos("elasticity.bulk_modulus_pa", b)?;
                pos("elasticity.shear_modulus_pa", m)?;
            }
            (None, None, Some(b), Some(m)) => {
                for (name, c) in [("bulk_curve", b), ("shear_curve", m)] {
                    if c.strain.is_empty() || c.strain.len() != c.modulus_pa.len() {
                        return Err(format!(
                            "elasticity.{name} needs strain and modulus_pa of one non-zero length, got {} and {}",
                            c.strain.len(),
                            c.modulus_pa.len()
                        ));
                    }
                    if !c.strain.windows(2).all(|w| w[1] > w[0]) {
                        return Err(format!("elasticity.{name}.strain must increase"));
                    }
                    for v in &c.modulus_pa {
                        pos(&format!("elasticity.{name}.modulus_pa"), *v)?;
                    }
                }
            }
            _ => {
                return Err("[elasticity] needs either bulk_modulus_pa and shear_modulus_pa (constant moduli) or bulk_curve and shear_curve (tables), not a mix".into());
            }
        }
        let y = &self.yield_surface;
        if let Some(m) = y.mohr_coulomb {
            if !(0.0..90.0).contains(&m.friction_angle_deg) {
                return Err(format!(
                    "yield.mohr_coulomb.friction_angle_deg must be in [0, 90) degrees, got {}",
                    m.friction_angle_deg
                ));
            }
            if !(m.cohesion_pa >= 0.0 && m.cohesion_pa.is_finite()) {
                return Err(format!(
                    "yield.mohr_coulomb.cohesion_pa must be >= 0, got {}",
                    m.cohesion_pa
                ));
            }
        }
        if let Some(d) = y.drucker_prager
            && !(d.slope >= 0.0
                && d.slope < 3.0
                && d.cohesion_pa >= 0.0
                && d.cohesion_pa.is_finite())
        {
            return Err(format!(
                "yield.drucker_prager needs 0 <= slope < 3 and cohesion_pa >= 0, got {} and {}",
                d.slope, d.cohesion_pa
            ));
        }
        if let Some(n) = y.nonlinear_mc
            && !(n.a > 0.0
                && n.a.is_finite()
                && n.tension_pa >= 0.0
                && n.tension_pa.is_finite()
                && (0.5..=1.0).contains(&n.exponent))
        {
            return Err(format!(
                "yield.nonlinear_mc needs a > 0, tension_pa >= 0 and exponent in [0.5, 1], got {}, {}, {}",
                n.a, n.tension_pa, n.exponent
            ));
        }
        if y.surface().is_none() {
            return Err(format!(
                "yield.model = {:?} needs its table [yield.{}] (models: mohr_coulomb, nonlinear_mc, drucker_prager)",
                y.model, y.model
            ));
        }
        let phi = match y.surface() {
            Some(Surface::MohrCoulomb {
                friction_angle_deg, ..
            }) => friction_angle_deg,
            _ => 90.0,
        };
        if !(self.dilatancy_angle_deg >= 0.0 && self.dilatancy_angle_deg <= phi) {
            return Err(format!(
                "dilatancy_angle_deg must be in [0, friction angle {phi}], got {}",
                self.dilatancy_angle_deg
            ));
        }
        Ok(())
    }
}
