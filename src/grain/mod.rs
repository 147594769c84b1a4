//! Grain shapes and their exact mass properties (docs/DESIGN.md stage 1; supplement C).
//!
//! A [`Grain`] is a shape with a uniform density: a sphere, one of the paper's rod grains
//! (hexapod, dolos, dodecafang: unions of capsules, see [`capsule`]), or any closed triangle
//! mesh read from OBJ. Each knows its mass properties in its own frame ([`mass`]), a triangle
//! mesh to draw it with, and the geometry contact will use: the sphere itself, the capsules
//! themselves, or for a mesh grain its convex pieces ([`decompose`]).
//!
//! Sizes: a sphere has a radius; a rod grain a size (overall length of one rod, tip to tip)
//! and an aspect (rod radius / arm length); an OBJ mesh is in metres, and a requested size
//! rescales it uniformly (about its origin) so that the largest extent of its bounding box is that size.

pub mod capsule;
pub mod decompose;
pub mod mass;
pub mod mesh;
pub mod obj;
pub mod polygonize;

use std::path::{Path, PathBuf};

use glam::DVec3;

pub use capsule::{Capsule, CapsuleUnion, RodShape};
pub use mass::{MassProperties, MassReport};
pub use mesh::{MeshError, TriMesh};
pub use obj::ObjError;

/// Default grain density, kg/m3 (quartz).
pub const DEFAULT_DENSITY_KGM3: f64 = 2650.0;
/// Default sphere radius, m (the scenes' 1 mm sand grain).
pub const DEFAULT_RADIUS_M: f64 = 1e-3;
/// Default overall length of a rod grain, m.
pub const DEFAULT_SIZE_M: f64 = 4e-3;
/// Default rod radius / arm length of a rod grain.
pub const DEFAULT_ASPECT: f64 = 0.2;
/// Default grid cells along a rod grain's bounding box for its mass-property mesh. The
/// meshing error falls as the square of the cell size (about 5e-4 relative at 160 cells);
/// extrapolating from this and half as many cells leaves about 1e-5 (see tests/grains.rs).
pub const DEFAULT_MASS_CELLS: usize = 160;
/// Grid cells for a rod grain's render mesh.
pub const RENDER_CELLS: usize = 48;

/// A grain definition rejected before any computation.
#[derive(Debug, thiserror::Error)]
pub enum GrainError {
    #[error("{name} must be {requirement}, got {value}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
    #[error(transparent)]
    Obj(#[from] ObjError),
    #[error("{0}")]
    Mesh(#[from] MeshError),
}

/// The geometry of a grain.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Sphere {
        radius_m: f64,
    },
    Rods {
        kind: RodShape,
        size_m: f64,
        aspect: f64,
        capsules: CapsuleUnion,
    },
    Mesh {
        mesh: TriMesh,
        source: Option<PathBuf>,
    },
}

/// A shape with uniform density and its mass properties.
#[derive(Debug, Clone, PartialEq)]
pub struct Grain {
    pub shape: Shape,
    pub mass: MassProperties,
}

/// Sizes a grain may have (a sphere's radius, a rod grain's or a mesh's overall size), m: from
/// a fine silt to a breakwater's armour unit and beyond.
pub const SIZE_RANGE_M: (f64, f64) = (1e-7, 1e3);
/// Densities a grain may have, kg/m3.
pub const DENSITY_RANGE_KGM3: (f64, f64) = (1.0, 1e5);
/// Grid cells along a rod grain's bounding box for its mass mesh: fewer leave the mass off by
/// more than a percent, more take minutes.
pub const CELLS_RANGE: (usize, usize) = (16, 1024);

/// `value` if it lies in `range` (both ends included), else the error naming it.
fn within(
    name: &'static str,
    value: f64,
    range: (f64, f64),
    requirement: &'static str,
) -> Result<f64, GrainError> {
    if value >= range.0 && value <= range.1 {
        Ok(value)
    } else {
        Err(GrainError::InvalidParameter {
            name,
            value,
            requirement,
        })
    }
}

fn size(name: &'static str, value: f64) -> Result<f64, GrainError> {
    within(name, value, SIZE_RANGE_M, "in [1e-7, 1e3] m")
}

fn density(value: f64) -> Result<f64, GrainError> {
    within(
        "density (kg/m3)",
        value,
        DENSITY_RANGE_KGM3,
        "in [1, 1e5] kg/m3",
    )
}

fn positive(name: &'static str, value: f64) -> Result<f64, GrainError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(GrainError::InvalidParameter {
            name,
            value,
            requirement: "a positive finite number",
        })
    }
}

impl Grain {
    /// A solid sphere (exact mass properties).
    pub fn sphere(radius_m: f64, density_kgm3: f64) -> Result<Self, GrainError> {
        let r = size("radius (m)", radius_m)?;
        let rho = density(density_kgm3)?;
        Ok(Self {
            shape: Shape::Sphere { radius_m: r },
            mass: MassProperties::sphere(r, rho),
        })
    }

    /// A rod grain; mass properties from its watertight meshes at `cells` and `cells / 2` grid
    /// cells along the bounding box, Richardson-extrapolated (see [`DEFAULT_MASS_CELLS`]).
    pub fn rods(
        kind: RodShape,
        size_m: f64,
        aspect: f64,
        density_kgm3: f64,
        cells: usize,
    ) -> Result<Self, GrainError> {
        let size = size("size (m)", size_m)?;
        let aspect = positive("aspect (rod radius / arm length)", aspect)?;
        let rho = density(density_kgm3)?;
        within(
            "cells",
            cells as f64,
            (CELLS_RANGE.0 as f64, CELLS_RANGE.1 as f64),
            "16 to 1024",
        )?;
        if aspect > 1.0 {
            return Err(GrainError::InvalidParameter {
                name: "aspect (rod radius / arm length)",
                value: aspect,
                requirement: "at most 1 (thicker rods are no longer arms)",
            });
        }
        let capsules = CapsuleUnion::rod_grain(kind, size, aspect);
        Ok(Self {
            mass: capsule_mass(&capsules, rho, cells),
            shape: Shape::Rods {
                kind,
                size_m: size,
                aspect,
                capsules,
            },
        })
    }

    /// A closed mesh (validated); `size_m` rescales it about the origin of its frame so that
    /// its largest bounding-box extent is `size_m`.
    pub fn from_mesh(
        mesh: TriMesh,
        density_kgm3: f64,
        size_m: Option<f64>,
        source: Option<PathBuf>,
    ) -> Result<Self, GrainError> {
        let rho = positive("density (kg/m3)", density_kgm3)?;
        mesh.validate()?;
        let mesh = match size_m {
            Some(s) => {
                let s = positive("size (m)", s)?;
                let k = s / mesh.size();
                mesh.map_vertices(|v| v * k)
            }
            None => mesh,
        };
        Ok(Self {
            mass: MassProperties::from_mesh(&mesh, rho),
            shape: Shape::Mesh { mesh, source },
        })
    }

    /// A closed mesh read from an OBJ file.
    pub fn from_obj(
        path: &Path,
        density_kgm3: f64,
        size_m: Option<f64>,
    ) -> Result<Self, GrainError> {
        density(density_kgm3)?;
        if let Some(s) = size_m {
            size("size (m)", s)?;
        }
        let mesh = obj::read_obj(path)?;
        Self::from_mesh(mesh, density_kgm3, size_m, Some(path.to_owned()))
    }

    /// A short name: sphere, hexapod, dolos, dodecafang, or the mesh file's stem.
    pub fn name(&self) -> String {
        match &self.shape {
            Shape::Sphere { .. } => "sphere".into(),
            Shape::Rods { kind, .. } => kind.name().into(),
            Shape::Mesh { source, .. } => source
                .as_deref()
                .and_then(Path::file_stem)
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "mesh".into()),
        }
    }

    /// A triangle mesh to draw the grain with, in the grain's frame.
    pub fn render_mesh(&self) -> TriMesh {
        match &self.shape {
            Shape::Sphere { radius_m } => mesh::icosphere(*radius_m, 3),
            Shape::Rods { capsules, .. } => capsule_mesh(capsules, RENDER_CELLS),
            Shape::Mesh { mesh, .. } => mesh.clone(),
        }
    }
}

/// Mass properties of a capsule union from its meshes at `cells` and `cells / 2` grid cells,
/// Richardson-extrapolated ([`MassProperties::richardson`]).
pub fn capsule_mass(capsules: &CapsuleUnion, density_kgm3: f64, cells: usize) -> MassProperties {
    let cells = cells.max(16);
    let fine = MassProperties::from_mesh(&capsule_mesh(capsules, cells), density_kgm3);
    let coarse = MassProperties::from_mesh(&capsule_mesh(capsules, cells / 2), density_kgm3);
    MassProperties::richardson(&fine, &coarse)
}

/// The watertight mesh of a capsule union with `cells` grid cells along its bounding box.
pub fn capsule_mesh(capsules: &CapsuleUnion, cells: usize) -> TriMesh {
    let (lo, hi) = capsules.bounds();
    polygonize::polygonize(|p: DVec3| capsules.distance(p), lo, hi, cells)
}

/// The OBJ text of a built-in rod grain as shipped in `assets/` (size 1 m, aspect
/// [`DEFAULT_ASPECT`], [`RENDER_CELLS`] cells): the generator behind those files, so they are
/// never edited by hand. `cargo run --release --example make_grain_assets` rewrites them.
pub fn rod_asset_obj(kind: RodShape) -> String {
    let capsules = CapsuleUnion::rod_grain(kind, 1.0, DEFAULT_ASPECT);
    let mesh = capsule_mesh(&capsules, RENDER_CELLS);
    let header = [
        format!(
            "{}: sandhom rod grain, size 1 m (tip to tip), aspect {} (rod radius / arm length)",
            kind.name(),
            DEFAULT_ASPECT
        ),
        format!(
            "generated by `cargo run --release --example make_grain_assets` ({} grid cells, marching tetrahedra); do not edit",
            RENDER_CELLS
        ),
        format!(
            "{} vertices, {} triangles, closed and outward",
            mesh.vertices.len(),
            mesh.triangles.len()
        ),
    ];
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    obj::obj_text(&mesh, &header)
}
