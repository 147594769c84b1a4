//! Closed triangle meshes: the boundary representation of a grain.
//!
//! Owns [`TriMesh`] and its validation. A mesh that a mass computation or a convex
//! decomposition may use must be *closed* (every edge has exactly two triangles), *manifold*
//! (also around every vertex: the triangles at a vertex form one fan), *consistently oriented*
//! (each edge is walked once in each direction), free of *degenerate* triangles, and oriented
//! *outward*, which [`TriMesh::validate`] detects by the sign of the enclosed volume
//! (supplement C, eq. 23: the signed tetrahedra sum to the volume only for outward normals).

use std::collections::HashMap;

use glam::DVec3;

/// A fault that makes a mesh unusable as a grain. Indices are 0-based.
/// The range of a mesh's extent ([`TriMesh::size`]) in its own units: its cube (a volume) and
/// a millionth of its square (the degenerate-triangle threshold) stay well inside f64.
pub const EXTENT_RANGE: (f64, f64) = (1e-30, 1e30);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no triangles")]
    Empty,
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange {
        triangle: usize,
        index: u32,
        vertices: usize,
    },
    #[error("vertex {vertex} has a non-finite coordinate {position:?}")]
    NonFinite { vertex: usize, position: [f64; 3] },
    #[error(
        "the mesh's extent is {extent:e} in its own units, outside [{:e}, {:e}]: its areas and \
         volume would not be representable; rescale the mesh (the grain's size is set by --size or grain.size_m)",
        EXTENT_RANGE.0,
        EXTENT_RANGE.1
    )]
    OutOfRange { extent: f64 },
    #[error(
        "triangle {triangle} is degenerate (area {area:e} m2, below {threshold:e} m2): \
         {count} degenerate triangle(s) in all; remove them or re-export the mesh"
    )]
    DegenerateTriangle {
        triangle: usize,
        area: f64,
        threshold: f64,
        count: usize,
    },
    #[error(
        "the mesh is not closed: edge ({a}, {b}) belongs to only one triangle \
         ({count} open edge(s) in all); the grain must be a watertight solid"
    )]
    NotClosed { a: u32, b: u32, count: usize },
    #[error(
        "the mesh is not manifold: edge ({a}, {b}) is shared by {triangles} triangles \
         (an edge of a solid has exactly two)"
    )]
    NonManifoldEdge { a: u32, b: u32, triangles: usize },
    #[error(
        "the mesh is not manifold at vertex {vertex}: its triangles form more than one fan \
         (surfaces touching at a point)"
    )]
    NonManifoldVertex { vertex: u32 },
    #[error(
        "inconsistent orientation: edge ({a}, {b}) is walked in the same direction by two \
         triangles, so their normals disagree; make the winding of all faces agree"
    )]
    InconsistentOrientation { a: u32, b: u32 },
    #[error(
        "the faces point inward: the enclosed volume comes out negative ({volume:e} m3); \
         flip the winding of every face (counter-clockwise seen from outside)"
    )]
    InwardOrientation { volume: f64 },
    #[error("the enclosed volume is {volume:e} m3; a grain needs a positive volume")]
    ZeroVolume { volume: f64 },
}

/// An indexed triangle mesh, vertices in metres, faces counter-clockwise seen from outside.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    pub vertices: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    pub fn new(vertices: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            vertices,
            triangles,
        }
    }

    /// The three corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        self.triangles[t].map(|i| self.vertices[i as usize])
    }

    /// Axis-aligned bounding box (min, max), metres.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        self.vertices.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        )
    }

    /// Largest extent of the bounding box, metres (the "size" of a grain).
    pub fn size(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).max_element()
    }

    /// Signed enclosed volume, m3 (positive when the faces point outward).
    pub fn signed_volume(&self) -> f64 {
        let o = self.vertices.first().copied().unwrap_or_default();
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (a - o).dot((b - o).cross(c - o)) / 6.0
            })
            .sum()
    }

    /// Total surface area, m2.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| triangle_area(self.corners(t)))
            .sum()
    }

    /// Apply `f` to every vertex (scaling, rotation, translation).
    pub fn map_vertices(&self, f: impl Fn(DVec3) -> DVec3) -> Self {
        Self::new(
            self.vertices.iter().map(|&v| f(v)).collect(),
            self.triangles.clone(),
        )
    }

    /// Merge vertices with bit-identical coordinates (OBJ exporters often duplicate them
    /// along seams). Returns how many vertices were merged away.
    pub fn weld_identical(&mut self) -> usize {
        let mut first: HashMap<[u64; 3], u32> = HashMap::new();
        let mut remap = Vec::with_capacity(self.vertices.len());
        let mut kept = Vec::with_capacity(self.vertices.len());
        for v in &self.vertices {
            let key = v.to_array().map(f64::to_bits);
            let idx = *first.entry(key).or_insert_with(|| {
                kept.push(*v);
                (kept.len() - 1) as u32
            });
            remap.push(idx);
        }
        let merged = self.vertices.len() - kept.len();
        for tri in &mut self.triangles {
            for i in tri.iter_mut() {
                if let Some(&r) = remap.get(*i as usize) {
                    *i = r;
                }
            }
        }
        self.vertices = kept;
        merged
    }

    /// Check everything a grain mesh must satisfy (module doc), cheapest faults first.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        let n = self.vertices.len();
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::IndexOutOfRange {
                    triangle: t,
                    index,
                    vertices: n,
                });
            }
        }
        if let Some((vertex, v)) = self
            .vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(MeshError::NonFinite {
                vertex,
                position: v.to_array(),
            });
        }
        let extent = self.size();
        if !(extent >= EXTENT_RANGE.0 && extent <= EXTENT_RANGE.1) {
            return Err(MeshError::OutOfRange { extent });
        }
        self.check_degenerate()?;
        self.check_edges()?;
        self.check_vertex_fans()?;
        let volume = self.signed_volume();
        let scale = self.size().powi(3);
        if volume.abs() <= 1e-12 * scale {
            return Err(MeshError::ZeroVolume { volume });
        }
        if volume < 0.0 {
            return Err(MeshError::InwardOrientation { volume });
        }
        Ok(())
    }

    /// A triangle is degenerate when its area is below 1e-12 of the squared mesh size
    /// (repeated vertex, collinear corners): its normal is undefined.
    fn check_degenerate(&self) -> Result<(), MeshError> {
        let threshold = 1e-12 * self.size().powi(2);
        let mut first = None;
        let mut count = 0;
        for t in 0..self.triangles.len() {
            let tri = self.triangles[t];
            let area = triangle_area(self.corners(t));
            let repeated = tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2];
            if repeated || area <= threshold {
                count += 1;
                first.get_or_insert((t, area));
            }
        }
        match first {
            Some((triangle, area)) => Err(MeshError::DegenerateTriangle {
                triangle,
                area,
                threshold,
                count,
            }),
            None => Ok(()),
        }
    }

    /// Closed, edge-manifold and consistently oriented, from the directed-edge counts.
    fn check_edges(&self) -> Result<(), MeshError> {
        // Undirected edge -> (walked a->b with a<b, walked b->a).
        let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::new();
        for tri in &self.triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let e = edges.entry((a.min(b), a.max(b))).or_default();
                if a < b {
                    e.0 += 1;
                } else {
                    e.1 += 1;
                }
            }
        }
        let mut sorted: Vec<_> = edges.into_iter().collect();
        sorted.sort_unstable();
        if let Some(&((a, b), (f, r))) = sorted.iter().find(|(_, (f, r))| f + r > 2) {
            return Err(MeshError::NonManifoldEdge {
                a,
                b,
                triangles: (f + r) as usize,
            });
        }
        let open: Vec<_> = sorted.iter().filter(|(_, (f, r))| f + r == 1).collect();
        if let Some(&&((a, b), _)) = open.first() {
            return Err(MeshError::NotClosed {
                a,
                b,
                count: open.len(),
            });
        }
        if let Some(&((a, b), _)) = sorted.iter().find(|(_, (f, r))| *f != 1 || *r != 1) {
            return Err(MeshError::InconsistentOrientation { a, b });
        }
        Ok(())
    }

    /// Around each vertex the incident triangles must form one closed fan. Assumes the edges
    /// already passed [`Self::check_edges`], so each directed edge has one triangle.
    fn check_vertex_fans(&self) -> Result<(), MeshError> {
        // For a triangle (v, a, b) at vertex v, the fan steps from edge v->a to edge v->b.
        let mut next: HashMap<(u32, u32), u32> = HashMap::new();
        let mut incident = vec![0usize; self.vertices.len()];
        for tri in &self.triangles {
            for k in 0..3 {
                let v = tri[k];
                next.insert((v, tri[(k + 1) % 3]), tri[(k + 2) % 3]);
                incident[v as usize] += 1;
            }
        }
        let mut seen = vec![false; self.vertices.len()];
        for tri in &self.triangles {
            for k in 0..3 {
                let v = tri[k];
                if std::mem::replace(&mut seen[v as usize], true) {
                    continue;
                }
                let start = tri[(k + 1) % 3];
                let mut a = start;
                let mut steps = 0;
                loop {
                    a = next[&(v, a)];
                    steps += 1;
                    if a == start || steps > incident[v as usize] {
                        break;
                    }
                }
                if steps != incident[v as usize] {
                    return Err(MeshError::NonManifoldVertex { vertex: v });
                }
            }
        }
        Ok(())
    }
}

/// Area of a triangle, m2.
pub fn triangle_area([a, b, c]: [DVec3; 3]) -> f64 {
    0.5 * (b - a).cross(c - a).length()
}

/// A closed, outward box mesh with corners `lo` and `hi` (12 triangles).
pub fn box_mesh(lo: DVec3, hi: DVec3) -> TriMesh {
    let v = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1], // z = lo
        [4, 5, 7, 6], // z = hi
        [0, 1, 5, 4], // y = lo
        [2, 6, 7, 3], // y = hi
        [0, 4, 6, 2], // x = lo
        [1, 3, 7, 5], // x = hi
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(v, t)
}

/// A geodesic sphere: an icosahedron subdivided `level` times, vertices on radius `r`
/// about the origin.
pub fn icosphere(r: f64, level: u32) -> TriMesh {
    let p = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<DVec3> = [
        [-1.0, p, 0.0],
        [1.0, p, 0.0],
        [-1.0, -p, 0.0],
        [1.0, -p, 0.0],
        [0.0, -1.0, p],
        [0.0, 1.0, p],
        [0.0, -1.0, -p],
        [0.0, 1.0, -p],
        [p, 0.0, -1.0],
        [p, 0.0, 1.0],
        [-p, 0.0, -1.0],
        [-p, 0.0, 1.0],
    ]
    .iter()
    .map(|a| DVec3::from_array(*a).normalize())
    .collect();
    let mut t: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut split = |a: u32, b: u32, v: &mut Vec<DVec3>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                v.push((v[a as usize] + v[b as usize]).normalize());
                (v.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(t.len() * 4);
        for [a, b, c] in t {
            let ab = split(a, b, &mut v);
            let bc = split(b, c, &mut v);
            let ca = split(c, a, &mut v);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        t = next;
    }
    TriMesh::new(v.into_iter().map(|x| x * r).collect(), t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_meshes_are_valid() {
        box_mesh(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0))
            .validate()
            .unwrap();
        icosphere(1.0, 3).validate().unwrap();
        let b = box_mesh(DVec3::ZERO, DVec3::new(1.0, 2.0, 3.0));
        assert!((b.signed_volume() - 6.0).abs() < 1e-14);
        assert!((b.area() - 22.0).abs() < 1e-14);
    }

    #[test]
    fn weld_merges_duplicates() {
        let mut m = box_mesh(DVec3::ZERO, DVec3::ONE);
        // Split vertex 0 into a copy used by the first triangle only.
        m.vertices.push(m.vertices[0]);
        m.triangles[0][0] = 8;
        assert!(matches!(m.validate(), Err(MeshError::NotClosed { .. })));
        assert_eq!(m.weld_identical(), 1);
        m.validate().unwrap();
    }
}
