//! The periodic deforming cell (docs/DESIGN.md, "The DEM"; supplement A.3).
//!
//! The cell is the parallelepiped spanned by the columns of the lattice matrix `H` (metres).
//! A point `x` has reduced coordinates `s = H⁻¹ x`; the cell holds `s ∈ [0, 1)³`, and the
//! image of `x` across the lattice vector `n ∈ Z³` sits at `x + H n`.
//!
//! Deformation is imposed by a velocity gradient `L` (1/s): `dH/dt = L H`, integrated as
//! `H ← (I + L dt) H` (exact for simple shear, first order otherwise: the strain is whatever
//! this `H` says, so the stress power `|Ω| σ : L` is consistent with it). Grain velocities are
//! split into the affine part `L x` and the fluctuation `v'`; see `world` for the SLLOD
//! equations of motion this implies.
//!
//! Large shear: when a cell vector leans over another by more than half of it
//! (`|a_k · a_j| > |a_j|² / 2`), it is replaced by `a_k − round(a_k · a_j / |a_j|²) a_j` (the
//! Lees–Edwards flip, done as a Lagrange reduction of the basis). The lattice, and so the
//! periodic medium, is unchanged: `H' = H M` with `M` unimodular, and image indices map as
//! `n' = M⁻¹ n`. Engineering shear of any size is reached this way.

use glam::{DMat3, DVec3, I64Vec3};

use crate::math::sym;

/// An integer unimodular matrix (columns), the change of lattice basis `H' = H M`.
pub type Basis = [I64Vec3; 3];

/// The periodic deforming cell.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicCell {
    h: DMat3,
    h_inv: DMat3,
    /// Imposed velocity gradient L, 1/s.
    pub velocity_gradient: DMat3,
    /// Cumulated strain ∫ sym(L) dt (equal to the Hencky strain for coaxial loading).
    pub strain: DMat3,
}

impl PeriodicCell {
    /// A cell with lattice matrix `h` (columns are the cell vectors, m) at rest.
    pub fn new(h: DMat3) -> Self {
        Self {
            h,
            h_inv: h.inverse(),
            velocity_gradient: DMat3::ZERO,
            strain: DMat3::ZERO,
        }
    }

    /// A cube of side `side_m`.
    pub fn cube(side_m: f64) -> Self {
        Self::new(DMat3::IDENTITY * side_m)
    }

    /// The lattice matrix H, m.
    pub fn h(&self) -> DMat3 {
        self.h
    }

    /// Replace the lattice matrix (the strain is not touched).
    pub fn set_h(&mut self, h: DMat3) {
        self.h = h;
        self.h_inv = h.inverse();
    }

    /// Volume |Ω| = det H, m3.
    pub fn volume_m3(&self) -> f64 {
        self.h.determinant()
    }

    /// Reduced coordinates s = H⁻¹ x.
    pub fn reduced(&self, x: DVec3) -> DVec3 {
        self.h_inv * x
    }

    /// The offset H n of image n, m.
    pub fn shift(&self, n: I64Vec3) -> DVec3 {
        self.h * n.as_dvec3()
    }

    /// Wrap `x` into the cell: returns `(x - H k, k)` with the reduced coordinates of the
    /// result in [0, 1).
    pub fn wrap(&self, x: DVec3) -> (DVec3, I64Vec3) {
        let k = self.reduced(x).floor().as_i64vec3();
        (x - self.shift(k), k)
    }

    /// Distances between opposite faces, m (the cell's heights): a sphere of radius r fits
    /// without touching its own images while 2r is below the smallest.
    pub fn heights_m(&self) -> DVec3 {
        // Face k is spanned by the two other columns; its height is 1 / |row k of H⁻¹|.
        let r = self.h_inv.transpose();
        DVec3::new(
            1.0 / r.x_axis.length(),
            1.0 / r.y_axis.length(),
            1.0 / r.z_axis.length(),
        )
    }

    /// Deform over `dt` under the current velocity gradient.
    pub fn advance(&mut self, dt: f64) {
        let l = self.velocity_gradient;
        self.set_h((DMat3::IDENTITY + l * dt) * self.h);
        self.strain += sym(l) * dt;
    }

    /// Lagrange-reduce the basis if any cell vector leans over another by more than half of
    /// it (module doc). Returns the basis change `M` (`H' = H M`) when the basis changed.
    pub fn reduce(&mut self) -> Option<Basis> {
        let mut m: Basis = [I64Vec3::X, I64Vec3::Y, I64Vec3::Z];
        let mut h = [self.h.x_axis, self.h.y_axis, self.h.z_axis];
        let mut changed = false;
        for _ in 0..16 {
            let mut any = false;
            for k in 0..3 {
                for j in 0..3 {
                    if j == k {
                        continue;
                    }
                    let t = h[k].dot(h[j]) / h[j].length_squared();
                    if t.abs() > 0.5 + 1e-9 {
                        let r = t.round();
                        h[k] -= h[j] * r;
                        m[k] -= m[j] * (r as i64);
                        any = true;
                    }
                }
            }
            if !any {
                break;
            }
            changed = true;
        }
        if changed {
            self.set_h(DMat3::from_cols(h[0], h[1], h[2]));
            Some(m)
        } else {
            None
        }
    }
}

/// `M⁻¹ n` for a unimodular basis change (exact in integers, via the adjugate).
pub fn basis_inverse_apply(m: &Basis, n: I64Vec3) -> I64Vec3 {
    let [a, b, c] = *m;
    // Rows of the adjugate are the cross products of the columns; det = ±1.
    let det = a.dot(b.cross(c));
    let r0 = b.cross(c);
    let r1 = c.cross(a);
    let r2 = a.cross(b);
    I64Vec3::new(r0.dot(n), r1.dot(n), r2.dot(n)) * det
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_puts_points_in_the_cell() {
        let c = PeriodicCell::new(DMat3::from_cols(
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(0.0, 0.2, 3.0),
        ));
        let x = DVec3::new(-3.3, 7.1, -0.4);
        let (w, k) = c.wrap(x);
        let s = c.reduced(w);
        assert!(s.min_element() >= 0.0 && s.max_element() < 1.0);
        assert!((w + c.shift(k) - x).length() < 1e-12);
    }

    #[test]
    fn simple_shear_flips_and_keeps_the_lattice() {
        let mut c = PeriodicCell::cube(1.0);
        c.velocity_gradient = DMat3::from_cols(DVec3::ZERO, DVec3::X, DVec3::ZERO); // dvx/dy
        for _ in 0..700 {
            c.advance(1e-3);
        }
        let before = c.h();
        let m = c.reduce().expect("shear 0.7 must flip");
        let after = c.h();
        assert!((after.y_axis - DVec3::new(0.7 - 1.0, 1.0, 0.0)).length() < 1e-9);
        // H' = H M.
        let hm = DMat3::from_cols(
            before * m[0].as_dvec3(),
            before * m[1].as_dvec3(),
            before * m[2].as_dvec3(),
        );
        assert!(crate::math::frobenius(hm - after) < 1e-12);
        // An image maps to the same point: H n = H' M⁻¹ n.
        let n = I64Vec3::new(1, -2, 3);
        let n2 = basis_inverse_apply(&m, n);
        assert!((before * n.as_dvec3() - after * n2.as_dvec3()).length() < 1e-12);
        assert!((c.strain.y_axis.x - 0.35).abs() < 1e-9);
        assert!((c.volume_m3() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn heights_of_a_sheared_cell() {
        let c = PeriodicCell::new(DMat3::from_cols(
            DVec3::X,
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::Z,
        ));
        let h = c.heights_m();
        assert!((h.y - 1.0).abs() < 1e-12);
        assert!((h.x - 1.0 / (1.25f64).sqrt()).abs() < 1e-12);
    }
}
