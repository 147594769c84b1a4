//! Grid update: momentum to velocity, gravity, optional damping, colliders (with friction), and the domain's
//! own walls — at each face of the grid the nodes up to and including the fourth (index 3,
//! the wall plane x = 3 dx where scenes put material boundaries) lose their velocity into
//! the face (with the domain wall friction), so material rests on the floor, slides along the
//! sides and cannot creep into the boundary layer. Only the nodes P2G wrote are visited.

use glam::DVec3;

use super::collider::friction_response;
use super::{Node, Solver};

/// The update of the nodes the last P2G wrote (`p2g::Scratch::for_each_written_row`; the
/// others hold no mass and stay zero).
pub fn update(s: &mut Solver) {
    let p = s.params;
    let nodes = p.nodes();
    let dt = s.dt;
    let t_next = s.time_s + dt;
    let colliders: Vec<_> = s.colliders.iter().map(|c| c.at(t_next)).collect();
    let grid = &mut s.grid.nodes;
    let (gravity_dt, damping) = (p.gravity_ms2 * dt, (1.0 - p.damping_per_s * dt).max(0.0));
    let wall = |at: usize, axis: usize| wall_normal(at, nodes[axis]);
    // Row by row, the walls along y and z found once a row.
    s.scratch
        .for_each_written_row(grid, nodes, |[i0, j, k], row| {
            let (wall_y, wall_z) = (wall(j, 1), wall(k, 2));
            for (i, node) in (i0..).zip(row) {
                let m = node.mass();
                if m <= 0.0 {
                    *node = Node::default();
                    continue;
                }
                let mut v = (node.momentum() / m + gravity_dt) * damping;
                let x = p.origin_m + DVec3::new(i as f64, j as f64, k as f64) * p.dx_m;
                for c in &colliders {
                    v = c.collide(x, 0.25 * p.dx_m, v);
                }
                // The walls' responses in axis order, x first.
                for (axis, n) in [(0, wall(i, 0)), (1, wall_y), (2, wall_z)] {
                    if n != 0.0 {
                        let mut n_wall = DVec3::ZERO;
                        n_wall[axis] = n;
                        v = friction_response(v, DVec3::ZERO, n_wall, p.wall_friction);
                    }
                }
                *node = Node::new(v, m);
            }
        });
}

/// The inward normal of the domain's wall along an axis of `nodes` nodes at node index `at`
/// (module doc): +1 for the first four nodes (up to the wall plane at index 3), −1 for the
/// last four, 0 between.
#[inline(always)]
pub fn wall_normal(at: usize, nodes: usize) -> f64 {
    if at <= 3 {
        1.0
    } else if at + 3 >= nodes - 1 {
        -1.0
    } else {
        0.0
    }
}
