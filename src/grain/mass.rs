//! Mass properties of uniform-density solids (supplement C).
//!
//! The solid is a closed, outward triangle mesh. Each triangle `T_i` and a reference point
//! `o` span a signed tetrahedron `V_i`; the signed tetrahedra sum to the solid (eq. 23), so
//! every volume integral is a sum of closed-form tetrahedron integrals. For a tetrahedron with
//! one corner at the origin and the others at `a, b, c` (signed volume `v = a·(b×c)/6`):
//!
//! - volume `v`, first moment `v (a + b + c) / 4`;
//! - second moment tensor `∫ x xᵀ dV = v/20 (a aᵀ + b bᵀ + c cᵀ + s sᵀ)`, with `s = a + b + c`.
//!
//! Its trace is `v/10 Σ_{j<=k} x_j·x_k`, which is eq. 35's scalar: the tensor form here is the
//! extension of supplement C to the full second-moment tensor `M = ∫ρ (x-x*)(x-x*)ᵀ dV` that
//! the issue asks for, and [`scalar_second_moment_eq35`] and [`scalar_second_moment_eq34`]
//! evaluate the paper's scalar formulas directly, as independent checks.
//!
//! The inertia tensor about the centroid is `J = tr(M) I - M`. Sums are taken about the mean of
//! the vertices and shifted to the centroid, which keeps round-off at the level of the mesh
//! size, not of its distance from the origin.

use glam::{DMat3, DVec3};
use serde::Serialize;

use super::mesh::TriMesh;
use crate::math::{outer, rows, sym_eigen};

/// Mass properties of a uniform solid, SI units, tensors about the centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    /// Volume, m3.
    pub volume_m3: f64,
    /// Density, kg/m3.
    pub density_kgm3: f64,
    /// Centre of mass x*, m.
    pub centroid_m: DVec3,
    /// Second-moment tensor M = ∫ρ (x-x*)(x-x*)ᵀ dV, kg m2.
    pub second_moment_tensor_kgm2: DMat3,
}

impl MassProperties {
    /// Mass, kg.
    pub fn mass_kg(&self) -> f64 {
        self.volume_m3 * self.density_kgm3
    }

    /// Inertia tensor about the centroid, J = tr(M) I - M, kg m2.
    pub fn inertia_kgm2(&self) -> DMat3 {
        let m = self.second_moment_tensor_kgm2;
        DMat3::IDENTITY * self.second_moment_kgm2() - m
    }

    /// The scalar second moment ∫ρ |x-x*|² dV = tr(M), kg m2 (eq. 23-35).
    pub fn second_moment_kgm2(&self) -> f64 {
        let m = self.second_moment_tensor_kgm2;
        m.x_axis.x + m.y_axis.y + m.z_axis.z
    }

    /// Principal moments of inertia (ascending, kg m2) and principal axes (columns, a proper
    /// rotation from the body's principal frame to the mesh frame).
    pub fn principal(&self) -> ([f64; 3], DMat3) {
        sym_eigen(self.inertia_kgm2())
    }

    /// Radius of the sphere of equal volume, m.
    pub fn equivalent_radius_m(&self) -> f64 {
        (3.0 * self.volume_m3 / (4.0 * std::f64::consts::PI)).cbrt()
    }

    /// The same body at another density.
    pub fn with_density(self, density_kgm3: f64) -> Self {
        let k = density_kgm3 / self.density_kgm3;
        Self {
            density_kgm3,
            second_moment_tensor_kgm2: self.second_moment_tensor_kgm2 * k,
            ..self
        }
    }

    /// Exact properties of a solid sphere of radius `r` centred at the origin.
    pub fn sphere(radius_m: f64, density_kgm3: f64) -> Self {
        let v = 4.0 / 3.0 * std::f64::consts::PI * radius_m.powi(3);
        // ∫ x² dV over a ball = V r² / 5 for each axis.
        let m = DMat3::IDENTITY * (density_kgm3 * v * radius_m * radius_m / 5.0);
        Self {
            volume_m3: v,
            density_kgm3,
            centroid_m: DVec3::ZERO,
            second_moment_tensor_kgm2: m,
        }
    }

    /// Closed form over the signed tetrahedra of a closed outward mesh (module doc). The mesh
    /// is not validated here; see [`TriMesh::validate`].
    pub fn from_mesh(mesh: &TriMesh, density_kgm3: f64) -> Self {
        let n = mesh.vertices.len().max(1) as f64;
        let o = mesh.vertices.iter().copied().sum::<DVec3>() / n;
        let mut vol = 0.0;
        let mut first = DVec3::ZERO;
        let mut second = DMat3::ZERO;
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.corners(t).map(|x| x - o);
            let v = a.dot(b.cross(c)) / 6.0;
            let s = a + b + c;
            vol += v;
            first += s * (v / 4.0);
            second += (outer(a, a) + outer(b, b) + outer(c, c) + outer(s, s)) * (v / 20.0);
        }
        let d = first / vol;
        let about_centroid = second - outer(d, d) * vol;
        Self {
            volume_m3: vol,
            density_kgm3,
            centroid_m: o + d,
            second_moment_tensor_kgm2: about_centroid * density_kgm3,
        }
    }

    /// Richardson extrapolation of two meshings of one smooth solid whose errors fall as h²:
    /// `fine` at cell size h, `coarse` at 2h. The raw integrals (volume, first moment, second
    /// moment about the origin) are combined as (4 fine - coarse) / 3, cancelling the h² term.
    pub fn richardson(fine: &Self, coarse: &Self) -> Self {
        let raw = |p: &Self| {
            let first = p.centroid_m * p.volume_m3;
            let second = p.second_moment_tensor_kgm2 / p.density_kgm3
                + outer(p.centroid_m, p.centroid_m) * p.volume_m3;
            (p.volume_m3, first, second)
        };
        let (vf, pf, sf) = raw(fine);
        let (vc, pc, sc) = raw(coarse);
        let v = (4.0 * vf - vc) / 3.0;
        let c = (pf * 4.0 - pc) / 3.0 / v;
        let second = (sf * 4.0 - sc) / 3.0;
        Self {
            volume_m3: v,
            density_kgm3: fine.density_kgm3,
            centroid_m: c,
            second_moment_tensor_kgm2: (second - outer(c, c) * v) * fine.density_kgm3,
        }
    }

    /// The body after the rigid motion `x -> R x + t`: M' = R M Rᵀ.
    pub fn transformed(&self, rotation: DMat3, translation: DVec3) -> Self {
        Self {
            centroid_m: rotation * self.centroid_m + translation,
            second_moment_tensor_kgm2: rotation
                * self.second_moment_tensor_kgm2
                * rotation.transpose(),
            ..*self
        }
    }

    /// The record written by `sandhom mass --json` and `out/demo/grains.json`.
    pub fn report(&self) -> MassReport {
        let (moments, axes) = self.principal();
        MassReport {
            volume_m3: self.volume_m3,
            mass_kg: self.mass_kg(),
            density_kgm3: self.density_kgm3,
            centroid_m: self.centroid_m.to_array(),
            inertia_kgm2: rows(self.inertia_kgm2()),
            principal_moments_kgm2: moments,
            principal_axes: rows(axes.transpose()),
            second_moment_kgm2: self.second_moment_kgm2(),
            equivalent_radius_m: self.equivalent_radius_m(),
        }
    }
}

/// Mass properties as plain numbers (the JSON of `sandhom mass --json`).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct MassReport {
    pub volume_m3: f64,
    pub mass_kg: f64,
    pub density_kgm3: f64,
    pub centroid_m: [f64; 3],
    /// Inertia tensor about the centroid, row-major.
    pub inertia_kgm2: [[f64; 3]; 3],
    /// Ascending.
    pub principal_moments_kgm2: [f64; 3],
    /// Row k is the unit principal axis of `principal_moments_kgm2[k]`.
    pub principal_axes: [[f64; 3]; 3],
    /// ∫ρ |x - x*|² dV (supplement C, eq. 35).
    pub second_moment_kgm2: f64,
    pub equivalent_radius_m: f64,
}

/// Supplement C, eq. 35, verbatim: ρ/60 Σ_i x¹·(x²×x³) Σ_{j<=k} xʲ·xᵏ, with the coordinates
/// taken relative to `center` (eq. 35 assumes x* = 0; pass the centroid).
pub fn scalar_second_moment_eq35(mesh: &TriMesh, density_kgm3: f64, center: DVec3) -> f64 {
    let mut sum = 0.0;
    for t in 0..mesh.triangles.len() {
        let x = mesh.corners(t).map(|p| p - center);
        let pairs: f64 = (0..3)
            .flat_map(|j| (j..3).map(move |k| (j, k)))
            .map(|(j, k)| x[j].dot(x[k]))
            .sum();
        sum += x[0].dot(x[1].cross(x[2])) * pairs;
    }
    density_kgm3 / 60.0 * sum
}

/// Supplement C, eq. 34, verbatim: ρ/10 (Σ_i |V_i| Σ_{j<=k} xʲ·xᵏ − 6 |V| |x*|²), with `V_i`
/// the signed tetrahedron from triangle i to the centroid x* and absolute coordinates x.
pub fn scalar_second_moment_eq34(mesh: &TriMesh, density_kgm3: f64, centroid: DVec3) -> f64 {
    let mut sum = 0.0;
    let mut volume = 0.0;
    for t in 0..mesh.triangles.len() {
        let x = mesh.corners(t);
        let [a, b, c] = x.map(|p| p - centroid);
        let v = a.dot(b.cross(c)) / 6.0;
        volume += v;
        let pairs: f64 = (0..3)
            .flat_map(|j| (j..3).map(move |k| (j, k)))
            .map(|(j, k)| x[j].dot(x[k]))
            .sum();
        sum += v * pairs;
    }
    density_kgm3 / 10.0 * (sum - 6.0 * volume * centroid.length_squared())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grain::mesh::{box_mesh, icosphere};
    use crate::math::frobenius;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }

    fn rel_m(a: DMat3, b: DMat3) -> f64 {
        frobenius(a - b) / frobenius(b)
    }

    #[test]
    fn box_matches_analytic_values() {
        let (lo, hi) = (DVec3::new(-0.3, 1.0, 2.0), DVec3::new(0.9, 1.5, 4.0));
        let rho = 2650.0;
        let p = MassProperties::from_mesh(&box_mesh(lo, hi), rho);
        let e = hi - lo;
        let v = e.x * e.y * e.z;
        assert!(rel(p.volume_m3, v) < 1e-12);
        assert!((p.centroid_m - (lo + hi) / 2.0).length() < 1e-12 * e.length());
        let m = rho * v;
        let exact = DMat3::from_diagonal(DVec3::new(
            m * (e.y * e.y + e.z * e.z) / 12.0,
            m * (e.x * e.x + e.z * e.z) / 12.0,
            m * (e.x * e.x + e.y * e.y) / 12.0,
        ));
        assert!(rel_m(p.inertia_kgm2(), exact) < 1e-12);
    }

    #[test]
    fn tetrahedron_matches_analytic_values() {
        // Corners 0, a e_x, b e_y, c e_z.
        let (a, b, c) = (1.0, 2.0, 3.0);
        let mesh = TriMesh::new(
            vec![DVec3::ZERO, DVec3::X * a, DVec3::Y * b, DVec3::Z * c],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        );
        mesh.validate().unwrap();
        let p = MassProperties::from_mesh(&mesh, 1.0);
        let v = a * b * c / 6.0;
        assert!(rel(p.volume_m3, v) < 1e-12);
        assert!((p.centroid_m - DVec3::new(a, b, c) / 4.0).length() < 1e-15);
        // About the centroid: M_xx = V a²/80, M_xy = -V a b/80 (standard tetrahedron moments:
        // ∫x² = V a²/10, ∫xy = V a b/20 about the right-angle corner, then shift).
        let d = DVec3::new(a, b, c);
        let exact = (DMat3::from_diagonal(d * d) * (v / 10.0)
            + (outer(d, d) - DMat3::from_diagonal(d * d)) * (v / 20.0))
            - outer(d, d) * (v / 16.0);
        assert!(rel_m(p.second_moment_tensor_kgm2, exact) < 1e-12);
    }

    #[test]
    fn rigid_motion_rotates_the_tensor() {
        let mesh = box_mesh(DVec3::ZERO, DVec3::new(1.0, 2.0, 0.5));
        let p = MassProperties::from_mesh(&mesh, 1000.0);
        let r = DMat3::from_quat(glam::DQuat::from_axis_angle(
            DVec3::new(1.0, -2.0, 0.7).normalize(),
            1.1,
        ));
        let t = DVec3::new(10.0, -3.0, 7.0);
        let q = MassProperties::from_mesh(&mesh.map_vertices(|x| r * x + t), 1000.0);
        let expect = p.transformed(r, t);
        assert!(rel(q.volume_m3, p.volume_m3) < 1e-12);
        assert!((q.centroid_m - expect.centroid_m).length() < 1e-12 * t.length());
        assert!(rel_m(q.inertia_kgm2(), r * p.inertia_kgm2() * r.transpose()) < 1e-12);
        let (w1, _) = p.principal();
        let (w2, _) = q.principal();
        for k in 0..3 {
            assert!(rel(w2[k], w1[k]) < 1e-12);
        }
    }

    #[test]
    fn paper_scalar_forms_equal_the_trace() {
        let r = DMat3::from_quat(glam::DQuat::from_euler(glam::EulerRot::XYZ, 0.3, 1.2, -0.4));
        let mesh = box_mesh(DVec3::new(0.1, 0.2, 0.3), DVec3::new(0.5, 1.7, 0.9))
            .map_vertices(|x| r * x + DVec3::new(0.4, -0.2, 1.0));
        let p = MassProperties::from_mesh(&mesh, 2650.0);
        let tr = p.second_moment_kgm2();
        assert!(rel(scalar_second_moment_eq35(&mesh, 2650.0, p.centroid_m), tr) < 1e-12);
        assert!(rel(scalar_second_moment_eq34(&mesh, 2650.0, p.centroid_m), tr) < 1e-12);
        let sphere = icosphere(0.7, 3).map_vertices(|x| x + DVec3::new(2.0, 0.0, -1.0));
        let s = MassProperties::from_mesh(&sphere, 1.0);
        let tr = s.second_moment_kgm2();
        assert!(rel(scalar_second_moment_eq35(&sphere, 1.0, s.centroid_m), tr) < 1e-12);
        assert!(rel(scalar_second_moment_eq34(&sphere, 1.0, s.centroid_m), tr) < 1e-12);
    }

    #[test]
    fn tessellated_sphere_converges_to_the_exact_sphere() {
        let (r, rho) = (1e-3, 2650.0);
        let exact = MassProperties::sphere(r, rho);
        assert!(
            rel(
                exact.mass_kg(),
                rho * 4.0 / 3.0 * std::f64::consts::PI * 1e-9
            ) < 1e-15
        );
        let (w, _) = exact.principal();
        assert!(rel(w[0], 0.4 * exact.mass_kg() * r * r) < 1e-14);
        assert!(rel(exact.second_moment_kgm2(), 0.6 * exact.mass_kg() * r * r) < 1e-14);
        let mut last = f64::INFINITY;
        for level in 1..=6 {
            let p = MassProperties::from_mesh(&icosphere(r, level), rho);
            let err = rel(p.volume_m3, exact.volume_m3)
                .max(rel_m(p.inertia_kgm2(), exact.inertia_kgm2()));
            // Inscribed polyhedra: the error falls by about 4 per subdivision (h²).
            assert!(err < last / 3.5, "level {level}: {err:e} after {last:e}");
            last = err;
        }
        // Level 6 has 40,960 faces with edges of about r/60.
        assert!(last < 3e-4, "finest error {last:e}");
    }
}
