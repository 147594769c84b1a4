//! Convex decomposition of mesh grains, for contact (parry's VHACD).
//!
//! Owns the step from an arbitrary closed mesh to a set of convex pieces the DEM can collide
//! (convex–convex contact is what parry's narrow phase does well). The mesh itself is kept for
//! rendering and mass properties; the pieces only serve contact, and their union approximates
//! the solid to the voxel resolution of the decomposition (over-estimating concave regions by
//! at most the `concavity` tolerance).

use glam::DVec3;
use parry3d_f64::transformation::vhacd::{VHACD, VHACDParameters};

use super::mesh::TriMesh;

/// Knobs of the decomposition (parry's VHACD parameters that matter for grains).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecompositionParams {
    /// Voxels along the longest side of the mesh during decomposition.
    pub resolution: u32,
    /// Largest allowed concavity of a piece, relative to the mesh size.
    pub concavity: f64,
    /// Upper bound on the number of pieces.
    pub max_pieces: u32,
}

impl Default for DecompositionParams {
    fn default() -> Self {
        Self {
            resolution: 64,
            concavity: 0.01,
            max_pieces: 32,
        }
    }
}

/// Convex pieces of a closed mesh, each a closed convex triangle mesh (its hull).
pub fn convex_decomposition(mesh: &TriMesh, params: &DecompositionParams) -> Vec<TriMesh> {
    let vhacd_params = VHACDParameters {
        resolution: params.resolution,
        concavity: params.concavity,
        max_convex_hulls: params.max_pieces,
        ..VHACDParameters::default()
    };
    let decomposition = VHACD::decompose(&vhacd_params, &mesh.vertices, &mesh.triangles, true);
    decomposition
        .compute_exact_convex_hulls(&mesh.vertices, &mesh.triangles)
        .into_iter()
        .filter(|(v, t)| v.len() >= 4 && !t.is_empty())
        .map(|(v, t): (Vec<DVec3>, Vec<[u32; 3]>)| TriMesh::new(v, t))
        .collect()
}
