//! Watertight triangle meshes of implicit solids (marching tetrahedra).
//!
//! Owns the conversion of a signed distance function into a closed, manifold, outward
//! [`TriMesh`]: the mesh from which capsule unions get their mass properties (supplement C)
//! and their render mesh. The bounding box is covered by a uniform grid of cubes, each cut
//! into the six tetrahedra of the Kuhn (Freudenthal) triangulation, which meet face to face
//! across cubes; the surface is the zero set of the distance sampled at the grid nodes. Because
//! every tetrahedron is cut by at most one planar piece and neighbours share their cut points,
//! the result is closed and manifold by construction. Each cut point is then moved onto the
//! true surface by bisection of the distance along its edge, so every vertex lies on the solid
//! (to 1e-9 of the cell size, unless it lies within 1e-2 h of a grid node) and the error is that of an inscribed polyhedron, O(h²).

use std::collections::HashMap;

use glam::DVec3;

use super::mesh::TriMesh;

/// Mesh the solid `{p : distance(p) < 0}` inside the box `lo..hi` with `cells` cubes along the
/// box's longest side. The box must enclose the solid with some margin (the grid adds one
/// cell of padding on every side).
pub fn polygonize(distance: impl Fn(DVec3) -> f64, lo: DVec3, hi: DVec3, cells: usize) -> TriMesh {
    let h = (hi - lo).max_element() / cells.max(2) as f64;
    // An irrational offset keeps grid nodes off symmetric surfaces (a node exactly on the
    // surface would collapse the triangles around it).
    let origin = lo
        - DVec3::new(
            1.0 + 1.0 / 7f64.sqrt(),
            1.0 + 1.0 / 11f64.sqrt(),
            1.0 + 1.0 / 13f64.sqrt(),
        ) * h;
    let n = ((hi - lo) / h).ceil().as_uvec3() + glam::UVec3::splat(4);
    let (nx, ny, nz) = (n.x as usize, n.y as usize, n.z as usize);
    let node = |i: usize, j: usize, k: usize| (i + nx * (j + ny * k)) as u32;
    let pos = |id: u32| {
        let id = id as usize;
        origin
            + DVec3::new(
                (id % nx) as f64,
                ((id / nx) % ny) as f64,
                (id / (nx * ny)) as f64,
            ) * h
    };
    let values: Vec<f64> = (0..nx * ny * nz)
        .map(|id| distance(pos(id as u32)))
        .collect();
    let inside = |id: u32| values[id as usize] < 0.0;

    let mut vertices = Vec::new();
    let mut on_edge: HashMap<(u32, u32), u32> = HashMap::new();
    let mut cut = |a: u32, b: u32, vertices: &mut Vec<DVec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *on_edge.entry(key).or_insert_with(|| {
            vertices.push(root_on_edge(&distance, pos(key.0), pos(key.1)));
            (vertices.len() - 1) as u32
        })
    };
    let mut triangles = Vec::new();
    // Kuhn triangulation: a path from corner 000 to 111 stepping along the axes in each order.
    const ORDERS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corner = |c: [usize; 3]| node(i + c[0], j + c[1], k + c[2]);
                let all = [0, 1].map(|b| inside(corner([b, b, b])));
                let mixed = (0..8).any(|c| inside(corner([c & 1, (c >> 1) & 1, c >> 2])) != all[0]);
                if !mixed {
                    continue;
                }
                for order in ORDERS {
                    let mut c = [0usize; 3];
                    let mut tet = [corner(c); 4];
                    for (step, &axis) in order.iter().enumerate() {
                        c[axis] = 1;
                        tet[step + 1] = corner(c);
                    }
                    let (ins, outs): (Vec<u32>, Vec<u32>) = tet.iter().partition(|&&v| inside(v));
                    let away = |t: [u32; 3], vertices: &Vec<DVec3>| {
                        // Orient the triangle to point from the inside nodes to the outside ones.
                        let c_in = ins.iter().map(|&v| pos(v)).sum::<DVec3>() / ins.len() as f64;
                        let c_out = outs.iter().map(|&v| pos(v)).sum::<DVec3>() / outs.len() as f64;
                        let [a, b, c] = t.map(|v| vertices[v as usize]);
                        if (b - a).cross(c - a).dot(c_out - c_in) < 0.0 {
                            [t[0], t[2], t[1]]
                        } else {
                            t
                        }
                    };
                    match (ins.len(), outs.len()) {
                        (1, 3) | (3, 1) => {
                            let (lone, others) = if ins.len() == 1 {
                                (ins[0], &outs)
                            } else {
                                (outs[0], &ins)
                            };
                            let t = [0, 1, 2].map(|m| cut(lone, others[m], &mut vertices));
                            triangles.push(away(t, &vertices));
                        }
                        (2, 2) => {
                            let [p, q] = [ins[0], ins[1]];
                            let [r, s] = [outs[0], outs[1]];
                            let (pr, ps, qs, qr) = (
                                cut(p, r, &mut vertices),
                                cut(p, s, &mut vertices),
                                cut(q, s, &mut vertices),
                                cut(q, r, &mut vertices),
                            );
                            triangles.push(away([pr, ps, qs], &vertices));
                            triangles.push(away([pr, qs, qr], &vertices));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    let mut mesh = TriMesh::new(vertices, triangles);
    orient_outward(&mut mesh);
    mesh
}

/// The zero of `distance` on the segment a-b (the ends have opposite signs), by bisection,
/// kept 1e-2 of the edge away from either end so no triangle collapses onto a grid node (the
/// vertex then sits at most 1e-2 h off the surface, far below the O(h²) faceting error).
fn root_on_edge(distance: &impl Fn(DVec3) -> f64, a: DVec3, b: DVec3) -> DVec3 {
    let a_inside = distance(a) < 0.0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..34 {
        let mid = 0.5 * (lo + hi);
        if (distance(a.lerp(b, mid)) < 0.0) == a_inside {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    a.lerp(b, (0.5 * (lo + hi)).clamp(1e-2, 1.0 - 1e-2))
}

/// Make the winding agree across every edge (flood fill from one triangle per connected
/// piece), then flip any piece whose volume is negative. The per-triangle orientation chosen
/// while meshing is right almost everywhere; this removes the rare sliver it gets wrong.
fn orient_outward(mesh: &mut TriMesh) {
    let tris = &mut mesh.triangles;
    let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(t);
        }
    }
    let walks =
        |tri: &[u32; 3], a: u32, b: u32| (0..3).any(|k| tri[k] == a && tri[(k + 1) % 3] == b);
    let mut piece = vec![usize::MAX; tris.len()];
    let mut pieces = 0;
    for seed in 0..tris.len() {
        if piece[seed] != usize::MAX {
            continue;
        }
        piece[seed] = pieces;
        let mut stack = vec![seed];
        while let Some(t) = stack.pop() {
            let tri = tris[t];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                for &u in &by_edge[&(a.min(b), a.max(b))] {
                    if piece[u] == usize::MAX {
                        if walks(&tris[u], a, b) {
                            tris[u].swap(1, 2);
                        }
                        piece[u] = pieces;
                        stack.push(u);
                    }
                }
            }
        }
        pieces += 1;
    }
    let mut volume = vec![0.0; pieces];
    for (t, tri) in tris.iter().enumerate() {
        let [a, b, c] = tri.map(|v| mesh.vertices[v as usize]);
        volume[piece[t]] += a.dot(b.cross(c));
    }
    for (t, tri) in tris.iter_mut().enumerate() {
        if volume[piece[t]] < 0.0 {
            tri.swap(1, 2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grain::mass::MassProperties;

    #[test]
    fn sphere_mesh_is_closed_and_converges() {
        let r = 1.0;
        let exact = MassProperties::sphere(r, 1.0);
        let mut last = f64::INFINITY;
        for cells in [16, 32, 64] {
            let m = polygonize(|p| p.length() - r, DVec3::splat(-r), DVec3::splat(r), cells);
            m.validate().unwrap();
            let p = MassProperties::from_mesh(&m, 1.0);
            let err = (p.volume_m3 - exact.volume_m3).abs() / exact.volume_m3;
            assert!(p.volume_m3 < exact.volume_m3, "inscribed");
            assert!(err < last / 3.0, "{cells}: {err:e} after {last:e}");
            last = err;
        }
        assert!(last < 2e-3, "{last:e}");
    }
}
