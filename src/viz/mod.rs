//! Rerun logging: the one place that knows entity paths (docs/DESIGN.md, "See it").
//!
//! | entity path | archetype | what | when |
//! |---|---|---|---|
//! | `rve/grains/<kind>` | Mesh3D (static) + InstancePoses3D | each grain kind's mesh, one instance per grain | mesh once, poses per frame |
//! | `rve/cell` | LineStrips3D | the 12 edges of the periodic cell | per frame |
//! | `rve/contacts` | LineStrips3D | centre-to-centre segments, radius ∝ contact force | per frame |
//! | `rve/stress` | Ellipsoids3D | at the cell centre: principal axes, half-sizes ∝ compression-positive principal stress | per frame |
//! | `rve/scalars/<name>` | Scalars | p_pa, q_pa, q_over_p, solid_fraction, coordination, `energy/*` (J: work, kinetic, elastic, dissipated in all and by friction, damping, local damping); the viewer adds strain (the path's loading strain), friction and `estimate/peak_phi_deg`, `estimate/critical_phi_deg` (its running peak and critical-state estimate) | per frame |
//! | `rve/path/pq` | LineStrips2D | the stress path in the meridian plane, (p, q) in kPa | per sample |
//! | `rve/path/principal` | LineStrips3D | the stress path in compression-positive principal stress space (s1, s2, s3), kPa | per sample |
//! | `rve/yield_points/pq`, `rve/yield_points/principal` | Points2D, Points3D | yield points (labelled peak, critical, dissipation), kPa | once found |
//! | `mpm/particles` | Points3D | MPM particles, coloured by pressure (blue 0 → red at the scene's largest) | per frame |
//! | `mpm/colliders` | LineStrips3D | wireframes of the colliders at the frame's time | per frame |
//! | `mpm/scalars/<name>` | Scalars | kinetic_j, dissipated_j, dt_s, max_speed_ms | per frame |
//! | `fit/yield_points` | Points3D | the fitted yield points in principal stress space (s1, s2, s3), kPa | static |
//! | `fit/surfaces/<model>` | Mesh3D | each fitted surface (MC pyramid, DP cone, F) in the same space, kPa, up to the largest point's pressure | static |
//!
//! Timelines: `step` (sequence) and `sim_time` (seconds of simulated time).
//! Positions are SI metres (sent as f32, plenty for display).

use std::path::Path;

use glam::{DMat3, DQuat, DVec3};
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{
    Ellipsoids3D, InstancePoses3D, LineStrips2D, LineStrips3D, Mesh3D, Points2D, Points3D, Scalars,
};
use re_sdk_types::components::RotationQuat;
use re_sdk_types::datatypes::Quaternion;

use crate::dem::{Measurement, World};
use crate::math::sym_eigen;

/// Entity paths (see the module table).
pub mod paths {
    pub const GRAINS: &str = "rve/grains";
    pub const CELL: &str = "rve/cell";
    pub const CONTACTS: &str = "rve/contacts";
    pub const STRESS: &str = "rve/stress";
    pub const SCALARS: &str = "rve/scalars";
    pub const PATH_PQ: &str = "rve/path/pq";
    pub const PATH_PRINCIPAL: &str = "rve/path/principal";
    pub const YIELD_PQ: &str = "rve/yield_points/pq";
    pub const YIELD_PRINCIPAL: &str = "rve/yield_points/principal";
    pub const MPM_PARTICLES: &str = "mpm/particles";
    pub const MPM_COLLIDERS: &str = "mpm/colliders";
    pub const MPM_SCALARS: &str = "mpm/scalars";
    pub const FIT_POINTS: &str = "fit/yield_points";
    pub const FIT_SURFACES: &str = "fit/surfaces";
}

/// A yield point to show: its label, compression-positive principal stresses s1 >= s2 >= s3,
/// p and q (Pa).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledPoint {
    pub label: String,
    pub principal_pa: [f64; 3],
    pub p_pa: f64,
    pub q_pa: f64,
}

/// Application id of every recording.
pub const APP_ID: &str = "sandhom";

/// A Rerun recording (to a file or a spawned viewer).
pub struct Recorder {
    rec: RecordingStream,
    meshes_logged: bool,
    path_pq: Vec<[f32; 2]>,
    path_principal: Vec<[f32; 3]>,
}

fn v3(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn quat(q: DQuat) -> RotationQuat {
    RotationQuat(Quaternion::from_xyzw([
        q.x as f32, q.y as f32, q.z as f32, q.w as f32,
    ]))
}

impl Recorder {
    /// Record to an `.rrd` file.
    pub fn to_file(path: &Path) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let rec = RecordingStreamBuilder::new(APP_ID).save(path)?;
        Ok(Self {
            rec,
            meshes_logged: false,
            path_pq: Vec::new(),
            path_principal: Vec::new(),
        })
    }

    /// Spawn the Rerun viewer ([`rerun_executable`]) and stream to it.
    pub fn spawn() -> anyhow::Result<Self> {
        let exe = rerun_executable().ok_or_else(|| {
            anyhow::anyhow!(
                "no Rerun viewer found: put `rerun` on PATH, set SANDHOM_RERUN to its path, \
                 or run scripts/setup.sh (it installs one under ~/.cache/sandhom/rerun-venv)"
            )
        })?;
        let opts = re_sdk::SpawnOptions {
            executable_path: Some(exe.to_string_lossy().into_owned()),
            ..Default::default()
        };
        let rec = RecordingStreamBuilder::new(APP_ID).spawn_opts(&opts)?;
        Ok(Self {
            rec,
            meshes_logged: false,
            path_pq: Vec::new(),
            path_principal: Vec::new(),
        })
    }

    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Log one frame of an RVE: grains, cell, contacts, stress ellipsoid, scalars.
    pub fn log_rve(&mut self, world: &World, m: &Measurement) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", m.step as i64);
        rec.set_duration_secs("sim_time", m.time_s);
        if !self.meshes_logged {
            for kind in &world.kinds {
                let mesh = &kind.mesh;
                rec.log_static(
                    format!("{}/{}", paths::GRAINS, kind.name),
                    &Mesh3D::new(mesh.vertices.iter().map(|v| v3(*v)))
                        .with_triangle_indices(mesh.triangles.iter().map(|t| (t[0], t[1], t[2]))),
                )?;
            }
            self.meshes_logged = true;
        }
        for (k, kind) in world.kinds.iter().enumerate() {
            let mine = world.bodies.iter().filter(|b| b.kind as usize == k);
            rec.log(
                format!("{}/{}", paths::GRAINS, kind.name),
                &InstancePoses3D::new()
                    .with_translations(mine.clone().map(|b| v3(b.position_m)))
                    .with_quaternions(mine.map(|b| quat(b.orientation))),
            )?;
        }
        rec.log(paths::CELL, &LineStrips3D::new(cell_edges(world.cell.h())))?;
        let (segments, radii) = contact_segments(world);
        rec.log(
            paths::CONTACTS,
            &LineStrips3D::new(segments).with_radii(radii),
        )?;
        let (half, rot) = stress_ellipsoid(m.stress_pa, world.cell.heights_m().min_element() / 4.0);
        let centre = world.cell.h() * DVec3::splat(0.5);
        rec.log(
            paths::STRESS,
            &Ellipsoids3D::from_centers_and_half_sizes([v3(centre)], [v3(half)])
                .with_quaternions([quat(rot)]),
        )?;
        let i = &m.invariants;
        let scalars = [
            ("p_pa", i.p_pa),
            ("q_pa", i.q_pa),
            ("q_over_p", if i.p_pa > 0.0 { i.q_pa / i.p_pa } else { 0.0 }),
            ("solid_fraction", m.solid_fraction),
            ("coordination", m.coordination),
            ("energy/work_j", m.ledger.work_j),
            ("energy/kinetic_j", m.kinetic_j),
            ("energy/elastic_j", m.elastic_j),
            ("energy/dissipated_j", m.ledger.dissipated_j()),
            (
                "energy/dissipated_friction_j",
                m.ledger.dissipated_friction_j,
            ),
            ("energy/dissipated_damping_j", m.ledger.dissipated_damping_j),
            ("energy/dissipated_local_j", m.ledger.dissipated_local_j),
        ];
        for (name, v) in scalars {
            rec.log(format!("{}/{name}", paths::SCALARS), &Scalars::new([v]))?;
        }
        Ok(())
    }

    /// One more value of the scalar `rve/scalars/<name>` at the current time.
    pub fn log_scalar(&self, name: &str, value: f64) -> anyhow::Result<()> {
        self.rec
            .log(format!("{}/{name}", paths::SCALARS), &Scalars::new([value]))?;
        Ok(())
    }

    /// Extend the stress path (meridian plane and principal space) by the state `m`.
    pub fn log_stress_path(&mut self, m: &Measurement) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", m.step as i64);
        rec.set_duration_secs("sim_time", m.time_s);
        let i = &m.invariants;
        let kpa = |v: f64| (v / 1e3) as f32;
        self.path_pq.push([kpa(i.p_pa), kpa(i.q_pa)]);
        let s = i.principal_pa;
        self.path_principal.push([kpa(s[0]), kpa(s[1]), kpa(s[2])]);
        rec.log(paths::PATH_PQ, &LineStrips2D::new([self.path_pq.clone()]))?;
        rec.log(
            paths::PATH_PRINCIPAL,
            &LineStrips3D::new([self.path_principal.clone()]),
        )?;
        Ok(())
    }

    /// Log yield points with their labels.
    pub fn log_yield_points(&mut self, points: &[LabelledPoint]) -> anyhow::Result<()> {
        let kpa = |v: f64| (v / 1e3) as f32;
        self.rec.log(
            paths::YIELD_PQ,
            &Points2D::new(points.iter().map(|y| [kpa(y.p_pa), kpa(y.q_pa)]))
                .with_labels(points.iter().map(|y| y.label.clone())),
        )?;
        self.rec.log(
            paths::YIELD_PRINCIPAL,
            &Points3D::new(points.iter().map(|y| y.principal_pa.map(kpa)))
                .with_labels(points.iter().map(|y| y.label.clone())),
        )?;
        Ok(())
    }

    /// Log yield points (compression-positive principal stresses) and the fitted surfaces as
    /// meshes, kPa.
    pub fn log_fit(
        &self,
        points: &[crate::material::Principal],
        surfaces: &[crate::material::Surface],
    ) -> anyhow::Result<()> {
        let kpa = |v: f64| (v / 1e3) as f32;
        self.rec.log_static(
            paths::FIT_POINTS,
            &Points3D::new(points.iter().map(|p| [kpa(p.s1), kpa(p.s2), kpa(p.s3)])),
        )?;
        let pmax = points.iter().map(|p| p.p()).fold(0.0, f64::max) * 1.2;
        for s in surfaces {
            let (vertices, triangles) = surface_mesh(s, pmax, 24, 72);
            if triangles.is_empty() {
                continue;
            }
            self.rec.log_static(
                format!("{}/{}", paths::FIT_SURFACES, s.name()),
                &Mesh3D::new(vertices.iter().map(|v| v.map(kpa))).with_triangle_indices(triangles),
            )?;
        }
        Ok(())
    }

    /// Log one MPM frame: particles coloured by pressure, collider wireframes, scalars.
    pub fn log_mpm(&self, s: &crate::mpm::Solver, extent_m: f64) -> anyhow::Result<()> {
        let rec = &self.rec;
        rec.set_time_sequence("step", s.step as i64);
        rec.set_duration_secs("sim_time", s.time_s);
        let parts = s.particles();
        let pressures: Vec<f64> = (0..parts.len()).map(|i| parts.pressure(i)).collect();
        let pmax = pressures.iter().copied().fold(1e-9, f64::max);
        let colors = pressures.iter().map(|p| {
            let t = (p / pmax).clamp(0.0, 1.0) as f32;
            re_sdk_types::components::Color::from_rgb(
                (255.0 * t) as u8,
                60,
                (255.0 * (1.0 - t)) as u8,
            )
        });
        rec.log(
            paths::MPM_PARTICLES,
            &Points3D::new(parts.x.iter().map(|x| v3(*x)))
                .with_colors(colors)
                .with_radii([(0.35 * s.params.dx_m) as f32]),
        )?;
        let mut strips: Vec<Vec<[f32; 3]>> = Vec::new();
        for c in &s.colliders {
            let (q, centre, d) = c.motion.transform(s.time_s);
            for strip in c.shape.wireframe(extent_m) {
                strips.push(
                    strip
                        .iter()
                        .map(|x| v3(q * (*x - centre) + centre + d))
                        .collect(),
                );
            }
        }
        rec.log(paths::MPM_COLLIDERS, &LineStrips3D::new(strips))?;
        let vmax = parts.v.iter().map(|v| v.length()).fold(0.0, f64::max);
        for (name, v) in [
            ("kinetic_j", s.kinetic_energy()),
            ("dissipated_j", s.dissipated_j),
            ("dt_s", s.dt),
            ("max_speed_ms", vmax),
        ] {
            rec.log(format!("{}/{name}", paths::MPM_SCALARS), &Scalars::new([v]))?;
        }
        Ok(())
    }

    /// Flush everything to the sink.
    pub fn finish(&self) -> anyhow::Result<()> {
        self.rec.flush_blocking()?;
        Ok(())
    }
}

/// The Rerun viewer to spawn: `$SANDHOM_RERUN`, else `rerun` on PATH, else the one
/// scripts/setup.sh installs (`$SANDHOM_RERUN_VENV`, default ~/.cache/sandhom/rerun-venv).
pub fn rerun_executable() -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    if let Some(p) = std::env::var_os("SANDHOM_RERUN") {
        return Some(PathBuf::from(p));
    }
    let on_path = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join("rerun"))
            .find(|p| p.is_file())
    });
    on_path.or_else(|| {
        let venv = std::env::var_os("SANDHOM_RERUN_VENV")
            .map(PathBuf::from)
            .or_else(|| {
                std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/sandhom/rerun-venv"))
            })?;
        Some(venv.join("bin/rerun")).filter(|p| p.is_file())
    })
}

/// The 12 edges of the cell spanned by the columns of `h`, from the origin.
pub fn cell_edges(h: DMat3) -> Vec<Vec<[f32; 3]>> {
    let corner =
        |i: u32| h * DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64);
    let mut edges = Vec::new();
    for i in 0..8u32 {
        for bit in [1u32, 2, 4] {
            if i & bit == 0 {
                edges.push(vec![v3(corner(i)), v3(corner(i | bit))]);
            }
        }
    }
    edges
}

/// A touching pair as drawn: grains i and j, their centres (j's image through the pair's
/// lattice vector) and the sum of the pair's contact-point force magnitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchingPair {
    pub i: usize,
    pub j: usize,
    pub xi_m: DVec3,
    pub xj_m: DVec3,
    pub force_n: f64,
}

/// The pairs of `world` that touch now.
pub fn touching_pairs(world: &World) -> impl Iterator<Item = TouchingPair> + '_ {
    world
        .pairs()
        .iter()
        .filter(|p| !p.points.is_empty())
        .map(|p| {
            let (i, j) = (p.key.i as usize, p.key.j as usize);
            TouchingPair {
                i,
                j,
                xi_m: world.bodies[i].position_m,
                xj_m: world.bodies[j].position_m + world.cell.shift(p.key.n.vec()),
                force_n: p.points.iter().map(|q| q.force_n.length()).sum(),
            }
        })
}

/// Centre-to-centre segments of touching pairs and radii scaled by force (thickest = 0.3 of
/// the smallest grain radius).
pub fn contact_segments(world: &World) -> (Vec<Vec<[f32; 3]>>, Vec<f32>) {
    let mut forces = Vec::new();
    let mut segments = Vec::new();
    for c in touching_pairs(world) {
        segments.push(vec![v3(c.xi_m), v3(c.xj_m)]);
        forces.push(c.force_n);
    }
    let fmax = forces.iter().fold(0.0f64, |m, f| m.max(*f)).max(1e-300);
    let r = world
        .kinds
        .iter()
        .map(|k| k.equivalent_radius_m)
        .fold(f64::INFINITY, f64::min);
    let radii = forces.iter().map(|f| (0.3 * r * f / fmax) as f32).collect();
    (segments, radii)
}

/// Half sizes (∝ compression-positive principal stresses, the largest = `scale`) and the
/// rotation of the principal axes.
pub fn stress_ellipsoid(sigma: DMat3, scale: f64) -> (DVec3, DQuat) {
    let (w, axes) = sym_eigen(sigma);
    let s = DVec3::new(-w[0], -w[1], -w[2]).abs();
    let max = s.max_element().max(1e-300);
    (s / max * scale, DQuat::from_mat3(&axes))
}

/// Vertices (Pa) and triangles of a surface mesh.
pub type SurfaceMesh = (Vec<[f64; 3]>, Vec<(u32, u32, u32)>);

/// A yield surface as a triangle mesh in principal stress space (Pa): rings of its deviatoric
/// section at `rings` pressures up to `p_max`, `around` vertices each.
pub fn surface_mesh(
    s: &crate::material::Surface,
    p_max: f64,
    rings: usize,
    around: usize,
) -> SurfaceMesh {
    // Unit vectors of the deviatoric plane: e1 toward s1, e2 toward s2 − s3.
    let e1 = DVec3::new(2.0, -1.0, -1.0) / 6f64.sqrt();
    let e2 = DVec3::new(0.0, 1.0, -1.0) / 2f64.sqrt();
    let mut vertices = Vec::new();
    let mut ring_rows: Vec<Option<u32>> = Vec::new();
    for r in 0..=rings {
        let p = p_max * r as f64 / rings as f64;
        let radii: Option<Vec<f64>> = (0..around)
            .map(|k| {
                let alpha = 360.0 * k as f64 / around as f64;
                let a = alpha.rem_euclid(120.0);
                let lode = if a <= 60.0 { a } else { 120.0 - a } - 30.0;
                s.deviatoric_radius(p, lode)
            })
            .collect();
        match radii {
            Some(radii) => {
                ring_rows.push(Some(vertices.len() as u32));
                for (k, rho) in radii.into_iter().enumerate() {
                    let a = std::f64::consts::TAU * k as f64 / around as f64;
                    let v = DVec3::splat(p) + (e1 * a.cos() + e2 * a.sin()) * rho;
                    vertices.push(v.to_array());
                }
            }
            None => ring_rows.push(None),
        }
    }
    let n = around as u32;
    let mut triangles = Vec::new();
    for w in ring_rows.windows(2) {
        if let [Some(a), Some(b)] = *w {
            for k in 0..n {
                let k1 = (k + 1) % n;
                triangles.push((a + k, a + k1, b + k));
                triangles.push((a + k1, b + k1, b + k));
            }
        }
    }
    (vertices, triangles)
}
