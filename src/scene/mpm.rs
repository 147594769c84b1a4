//! MPM scenes (`sandhom mpm`): a column collapse, a tilting box, a rotating drum. Each scene
//! file has a `[numerics]` table and exactly one of `[column]`, `[slope]`, `[drum]`, from which
//! the grid, the particles and the colliders are built (y is up). Fields: scenes/README.md.

use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{SceneError, deserialize, read_table};
use crate::mpm::{Collider, Motion, Params, Shape};

/// `[numerics]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Numerics {
    /// Cell size, m (default: the scene's own choice).
    #[serde(default)]
    pub dx_m: Option<f64>,
    /// Particles per cell along each axis (2 -> 8 per cell).
    #[serde(default = "default_ppc")]
    pub particles_per_cell_axis: usize,
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    /// Simulated time at which the run ends, s.
    pub end_time_s: f64,
    /// Interval of frames (--frames, --rrd) and of the measurements, s.
    #[serde(default = "default_frame")]
    pub frame_interval_s: f64,
    /// Stop earlier once the 99th-percentile particle speed is below this (m/s), after
    /// `min_time_s` (column collapse: the deposit at rest).
    #[serde(default)]
    pub rest_speed_ms: Option<f64>,
    #[serde(default)]
    pub min_time_s: f64,
    #[serde(default = "default_gravity")]
    pub gravity_ms2: f64,
}

fn default_ppc() -> usize {
    2
}
fn default_cfl() -> f64 {
    0.4
}
fn default_frame() -> f64 {
    0.05
}
fn default_gravity() -> f64 {
    9.81
}

/// `[column]`: a quasi-2D (plane-strain) column against the back wall x = 0 on a rough
/// floor, released at t = 0; it spreads along +x. z walls are frictionless.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Column {
    /// Initial width L0 (along x), m.
    #[serde(default = "default_w0")]
    pub width_m: f64,
    /// a = h0 / L0.
    pub aspect: f64,
    /// Thickness along z, in cells (plane strain: a few suffice).
    #[serde(default = "default_depth_cells")]
    pub depth_cells: usize,
    /// Floor friction coefficient (`inf` = sticky).
    #[serde(default = "default_floor_mu")]
    pub floor_friction: f64,
}

fn default_w0() -> f64 {
    0.2
}
fn default_depth_cells() -> usize {
    6
}
fn default_floor_mu() -> f64 {
    0.6
}

/// `[slope]`: a box of sand tilted about the z axis through its lower front edge, until its
/// surface fails.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Slope {
    pub length_m: f64,
    pub height_m: f64,
    pub depth_m: f64,
    pub fill_height_m: f64,
    pub tilt_rate_deg_per_s: f64,
    pub max_tilt_deg: f64,
    #[serde(default = "default_floor_mu")]
    pub wall_friction: f64,
}

/// `[drum]`: a closed drum (axis z) rotating at a constant rate, partly filled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drum {
    pub radius_m: f64,
    pub depth_m: f64,
    pub rate_deg_per_min: f64,
    #[serde(default = "default_floor_mu")]
    pub wall_friction: f64,
    /// Filled fraction of the drum's volume.
    #[serde(default = "default_fill")]
    pub fill_fraction: f64,
    /// The dynamic angle is averaged over frames after this time, s.
    #[serde(default)]
    pub measure_after_s: f64,
}

fn default_fill() -> f64 {
    0.5
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpmScene {
    #[serde(default)]
    pub description: String,
    pub numerics: Numerics,
    #[serde(default)]
    pub column: Option<Column>,
    #[serde(default)]
    pub slope: Option<Slope>,
    #[serde(default)]
    pub drum: Option<Drum>,
}

/// What a scene measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measure {
    /// Runout from the back wall at x0; L0.
    Column {
        x0_m: f64,
        y0_m: f64,
        l0_m: f64,
    },
    /// The tilting container's motion (its angle is the container inclination).
    Slope {
        motion_index: usize,
    },
    Drum {
        measure_after_s: f64,
    },
}

/// A built scene.
pub struct Setup {
    pub params: Params,
    pub positions: Vec<DVec3>,
    pub particle_volume_m3: f64,
    pub colliders: Vec<Collider>,
    pub measure: Measure,
}

fn lattice(lo: DVec3, hi: DVec3, spacing: f64, keep: impl Fn(DVec3) -> bool) -> Vec<DVec3> {
    let n = ((hi - lo) / spacing).floor();
    let mut out = Vec::new();
    for k in 0..n.z as usize {
        for j in 0..n.y as usize {
            for i in 0..n.x as usize {
                let x = lo + (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * spacing;
                if keep(x) {
                    out.push(x);
                }
            }
        }
    }
    out
}

impl MpmScene {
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
        let kinds = [
            self.column.is_some(),
            self.slope.is_some(),
            self.drum.is_some(),
        ];
        if kinds.iter().filter(|k| **k).count() != 1 {
            return Err("an MPM scene needs exactly one of [column], [slope], [drum]".into());
        }
        let n = &self.numerics;
        if !(n.end_time_s > 0.0 && n.frame_interval_s > 0.0) {
            return Err("numerics.end_time_s and frame_interval_s must be positive".into());
        }
        if !(n.cfl > 0.0 && n.cfl <= 1.0) {
            return Err(format!("numerics.cfl must be in (0, 1], got {}", n.cfl));
        }
        if n.particles_per_cell_axis == 0 || n.particles_per_cell_axis > 4 {
            return Err("numerics.particles_per_cell_axis must be 1 to 4".into());
        }
        if n.dx_m.is_some_and(|d| d.is_nan() || d <= 0.0) {
            return Err("numerics.dx_m must be positive".into());
        }
        if let Some(c) = &self.column
            && !(c.aspect > 0.0 && c.width_m > 0.0 && c.depth_cells >= 2 && c.floor_friction >= 0.0)
        {
            return Err("column: aspect and width_m must be positive, depth_cells >= 2, floor_friction >= 0".into());
        }
        if let Some(s) = &self.slope
            && !(s.length_m > 0.0
                && s.height_m > 0.0
                && s.depth_m > 0.0
                && s.fill_height_m > 0.0
                && s.fill_height_m < s.height_m
                && s.tilt_rate_deg_per_s > 0.0
                && s.max_tilt_deg > 0.0
                && s.max_tilt_deg < 90.0)
        {
            return Err("slope: sizes positive, fill_height_m below height_m, tilt rate > 0, max_tilt_deg in (0, 90)".into());
        }
        if let Some(d) = &self.drum
            && !(d.radius_m > 0.0
                && d.depth_m > 0.0
                && d.fill_fraction > 0.0
                && d.fill_fraction < 1.0)
        {
            return Err("drum: radius_m, depth_m positive, fill_fraction in (0, 1)".into());
        }
        Ok(())
    }

    /// Build the grid, particles and colliders (module doc); refused, before anything is
    /// allocated, if the machine cannot hold them (`mpm::size`), with the keys that size them.
    pub fn setup(&self) -> Result<Setup, String> {
        let n = &self.numerics;
        let params = |dx_m: f64, cells: [usize; 3]| Params {
            origin_m: DVec3::ZERO,
            dx_m,
            cells,
            gravity_ms2: DVec3::new(0.0, -n.gravity_ms2, 0.0),
            cfl: n.cfl,
            wall_friction: 0.0,
            damping_per_s: 0.0,
        };
        let pad = 3.0;
        if let Some(c) = &self.column {
            let w0 = c.width_m;
            let h0 = c.aspect * w0;
            let dx = n.dx_m.unwrap_or(w0 / 10.0);
            let spacing = dx / n.particles_per_cell_axis as f64;
            let (x0, y0, z0) = (pad * dx, pad * dx, pad * dx);
            let depth = c.depth_cells as f64 * dx;
            let length = w0 * (1.5 + 2.5 * c.aspect.max(0.5).powf(0.9));
            let cells = fits(
                [
                    ((length + 2.0 * pad * dx) / dx).ceil(),
                    ((1.15 * h0 + 2.0 * pad * dx) / dx).ceil(),
                    (c.depth_cells + 2 * pad as usize) as f64,
                ],
                w0 * h0 * depth / spacing.powi(3),
                "column.aspect, column.width_m, column.depth_cells or numerics.dx_m",
            )?;
            let lo = DVec3::new(x0, y0, z0);
            let positions = lattice(lo, lo + DVec3::new(w0, h0, depth), spacing, |_| true);
            let floor = Collider {
                shape: Shape::Plane {
                    point_m: [0.0, y0, 0.0],
                    normal: [0.0, 1.0, 0.0],
                },
                motion: Motion::Static,
                friction: c.floor_friction,
            };
            return Ok(Setup {
                params: params(dx, cells),
                positions,
                particle_volume_m3: spacing.powi(3),
                colliders: vec![floor],
                measure: Measure::Column {
                    x0_m: x0,
                    y0_m: y0,
                    l0_m: w0,
                },
            });
        }
        if let Some(s) = &self.slope {
            let dx = n.dx_m.unwrap_or(s.height_m / 6.0);
            let spacing = dx / n.particles_per_cell_axis as f64;
            // The box sits with its lower front edge (x = x_pivot) on the pivot axis; room
            // for it to turn up to max_tilt.
            let reach = (s.length_m.powi(2) + s.height_m.powi(2)).sqrt();
            let margin = pad * dx + 0.5 * dx;
            let x_pivot = margin + reach;
            let y_pivot = margin;
            let cells = fits(
                [
                    ((x_pivot + s.length_m + margin + dx) / dx).ceil(),
                    ((y_pivot + reach + margin) / dx).ceil(),
                    ((s.depth_m + 2.0 * margin) / dx).ceil(),
                ],
                s.length_m * s.fill_height_m * s.depth_m / spacing.powi(3),
                "the [slope] sizes or numerics.dx_m",
            )?;
            // Box from x_pivot − L to x_pivot, tilted by raising its left end about the pivot
            // (rotation about +z by −angle lowers the right... so rotate about −z).
            let z0 = margin;
            let center = [
                x_pivot - 0.5 * s.length_m,
                y_pivot + 0.5 * s.height_m,
                z0 + 0.5 * s.depth_m,
            ];
            let container = Collider {
                shape: Shape::Box {
                    center_m: center,
                    half_extents_m: [0.5 * s.length_m, 0.5 * s.height_m, 0.5 * s.depth_m],
                    inside: true,
                },
                motion: Motion::Tilting {
                    center_m: [x_pivot, y_pivot, z0],
                    axis: [0.0, 0.0, -1.0],
                    rate_deg_per_s: s.tilt_rate_deg_per_s,
                    start_s: 0.0,
                    stop_s: s.max_tilt_deg / s.tilt_rate_deg_per_s,
                },
                friction: s.wall_friction,
            };
            let lo = DVec3::new(x_pivot - s.length_m, y_pivot, z0);
            let positions = lattice(
                lo,
                lo + DVec3::new(s.length_m, s.fill_height_m, s.depth_m),
                spacing,
                |_| true,
            );
            return Ok(Setup {
                params: params(dx, cells),
                positions,
                particle_volume_m3: spacing.powi(3),
                colliders: vec![container],
                measure: Measure::Slope { motion_index: 0 },
            });
        }
        let d = self.drum.as_ref().expect("checked: one kind");
        let dx = n.dx_m.unwrap_or(d.radius_m / 10.0);
        let spacing = dx / n.particles_per_cell_axis as f64;
        let margin = pad * dx + dx;
        let c = DVec3::new(
            margin + d.radius_m,
            margin + d.radius_m,
            margin + 0.5 * d.depth_m,
        );
        let cells = fits(
            [
                ((2.0 * (margin + d.radius_m)) / dx).ceil(),
                ((2.0 * (margin + d.radius_m)) / dx).ceil(),
                ((d.depth_m + 2.0 * margin) / dx).ceil(),
            ],
            std::f64::consts::PI * d.radius_m.powi(2) * d.fill_fraction * d.depth_m
                / spacing.powi(3),
            "drum.radius_m, drum.depth_m or numerics.dx_m",
        )?;
        // Fill level h (from the bottom) with the segment area fraction = fill_fraction.
        let r = d.radius_m;
        let seg = |h: f64| {
            let t = 2.0 * ((r - h) / r).clamp(-1.0, 1.0).acos();
            (t - t.sin()) / (2.0 * std::f64::consts::PI)
        };
        let (mut lo_h, mut hi_h) = (0.0, 2.0 * r);
        for _ in 0..60 {
            let m = 0.5 * (lo_h + hi_h);
            if seg(m) < d.fill_fraction {
                lo_h = m;
            } else {
                hi_h = m;
            }
        }
        let level = c.y - r + 0.5 * (lo_h + hi_h);
        let inset = 0.5 * spacing;
        let lo = DVec3::new(c.x - r, c.y - r, c.z - 0.5 * d.depth_m);
        let hi = DVec3::new(c.x + r, c.y + r, c.z + 0.5 * d.depth_m);
        let positions = lattice(lo, hi, spacing, |x| {
            let q = x - c;
            (q.x * q.x + q.y * q.y).sqrt() < r - inset && x.y < level
        });
        let drum = Collider {
            shape: Shape::Cylinder {
                center_m: c.to_array(),
                axis: [0.0, 0.0, 1.0],
                radius_m: r,
                half_length_m: 0.5 * d.depth_m,
                inside: true,
            },
            motion: Motion::Rotating {
                center_m: c.to_array(),
                axis: [0.0, 0.0, 1.0],
                rate_deg_per_s: d.rate_deg_per_min / 60.0,
            },
            friction: d.wall_friction,
        };
        Ok(Setup {
            params: params(dx, cells),
            positions,
            particle_volume_m3: spacing.powi(3),
            colliders: vec![drum],
            measure: Measure::Drum {
                measure_after_s: d.measure_after_s,
            },
        })
    }
}

/// The grid's cells as counts, once [`crate::mpm::size::check_memory`] has found the grid
/// and about `particles` particles within the machine's memory.
fn fits(cells: [f64; 3], particles: f64, sized_by: &str) -> Result<[usize; 3], String> {
    crate::mpm::size::check_memory(cells, particles, sized_by)?;
    Ok(cells.map(|c| c as usize))
}
