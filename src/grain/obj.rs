//! Wavefront OBJ in and out (reading through `tobj`).
//!
//! Owns the file boundary of grain meshes: every fault is reported with the file's path.
//! Coordinates are metres. All objects in a file form one grain; faces are triangulated and
//! bit-identical positions are welded (exporters split vertices along UV seams), then the
//! mesh is validated (see `mesh`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::mesh::{MeshError, TriMesh};

/// Why an OBJ file cannot be used as a grain.
#[derive(Debug, thiserror::Error)]
pub enum ObjError {
    #[error("{path}: cannot read the file: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: not a valid OBJ file ({fault})")]
    Parse {
        path: PathBuf,
        fault: tobj::LoadError,
    },
    #[error("{path}: {fault}")]
    Mesh { path: PathBuf, fault: MeshError },
}

/// Read and validate a closed triangle mesh from an OBJ file.
pub fn read_obj(path: &Path) -> Result<TriMesh, ObjError> {
    let bytes = std::fs::read(path).map_err(|cause| ObjError::Io {
        path: path.to_owned(),
        cause,
    })?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) = tobj::load_obj_buf(&mut bytes.as_slice(), &options, |_| {
        Err(tobj::LoadError::GenericFailure)
    })
    .map_err(|fault| ObjError::Parse {
        path: path.to_owned(),
        fault,
    })?;
    let mut mesh = TriMesh::default();
    for model in &models {
        let m = &model.mesh;
        let base = mesh.vertices.len() as u32;
        mesh.vertices.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| DVec3::new(p[0], p[1], p[2])),
        );
        mesh.triangles.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }
    mesh.weld_identical();
    mesh.validate().map_err(|fault| ObjError::Mesh {
        path: path.to_owned(),
        fault,
    })?;
    Ok(mesh)
}

/// The mesh as OBJ text, coordinates in metres with 9 significant digits. `header` lines are
/// written as comments.
pub fn obj_text(mesh: &TriMesh, header: &[&str]) -> String {
    let mut s = String::new();
    for line in header {
        let _ = writeln!(s, "# {line}");
    }
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {:.9e} {:.9e} {:.9e}", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}
