//! Grain shapes and their mass properties (issue: foundation). Exact references where they
//! exist; convergence under refinement where the mass comes from a mesh.

use glam::DVec3;
use sandhom::grain::{
    Capsule, CapsuleUnion, Grain, MassProperties, RodShape, capsule_mass, capsule_mesh,
    mesh::TriMesh,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Exact mass properties of one capsule along z (core length l, radius r): a cylinder plus
/// two hemispheres, each with its centroid 3r/8 from its flat face.
fn capsule_exact(l: f64, r: f64, rho: f64) -> (f64, f64, f64) {
    let pi = std::f64::consts::PI;
    let (vc, vs) = (pi * r * r * l, 4.0 / 3.0 * pi * r.powi(3));
    let axial = rho * (vc * r * r / 2.0 + vs * 0.4 * r * r);
    let d = l / 2.0 + 3.0 * r / 8.0;
    let transverse =
        rho * (vc * (r * r / 4.0 + l * l / 12.0) + vs * (83.0 / 320.0 * r * r + d * d));
    (vc + vs, axial, transverse)
}

#[test]
fn capsule_mesh_converges_to_the_exact_capsule() {
    let (l, r) = (3e-3, 0.5e-3);
    let union = CapsuleUnion {
        capsules: vec![Capsule {
            a_m: DVec3::new(0.0, 0.0, -l / 2.0),
            b_m: DVec3::new(0.0, 0.0, l / 2.0),
            radius_m: r,
        }],
    };
    let (v, axial, transverse) = capsule_exact(l, r, 1000.0);
    let mut last = f64::INFINITY;
    for cells in [20, 40, 80, 160] {
        let mesh = capsule_mesh(&union, cells);
        mesh.validate().unwrap();
        let p = MassProperties::from_mesh(&mesh, 1000.0);
        let j = p.inertia_kgm2();
        let err = rel(p.volume_m3, v)
            .max(rel(j.z_axis.z, axial))
            .max(rel(j.x_axis.x, transverse))
            .max(rel(j.y_axis.y, transverse));
        println!("capsule, {cells} cells: max relative error {err:.3e}");
        assert!(err < last / 2.5, "{cells} cells: {err:e} after {last:e}");
        last = err;
    }
    assert!(last < 1e-3, "{last:e}");
    // What Grain::rods uses: 160 and 80 cells, extrapolated.
    let p = capsule_mass(&union, 1000.0, 160);
    let j = p.inertia_kgm2();
    let err = rel(p.volume_m3, v)
        .max(rel(j.z_axis.z, axial))
        .max(rel(j.x_axis.x, transverse));
    println!("capsule, 160 + 80 cells extrapolated: max relative error {err:.3e}");
    assert!(err < 5e-5, "{err:e}");
}

#[test]
fn rod_grain_mass_converges_under_refinement() {
    for kind in [RodShape::Hexapod, RodShape::Dolos, RodShape::Dodecafang] {
        let capsules = CapsuleUnion::rod_grain(kind, 4e-3, 0.2);
        let at = |cells| MassProperties::from_mesh(&capsule_mesh(&capsules, cells), 2650.0);
        let (coarse, mid, fine) = (at(40), at(80), at(160));
        let d1 = rel(coarse.volume_m3, fine.volume_m3);
        let d2 = rel(mid.volume_m3, fine.volume_m3);
        println!("{kind:?}: volume change 40->160 {d1:.2e}, 80->160 {d2:.2e}");
        assert!(d2 < d1 / 2.5, "{kind:?}: {d1:e} then {d2:e}");
        let s1 = rel(coarse.second_moment_kgm2(), fine.second_moment_kgm2());
        let s2 = rel(mid.second_moment_kgm2(), fine.second_moment_kgm2());
        assert!(s2 < s1 / 2.5, "{kind:?}: {s1:e} then {s2:e}");
        // The extrapolated default lies beyond the finest mesh by less than that mesh's own
        // error estimate, and on the outside (inscribed meshes under-estimate).
        let best = Grain::rods(kind, 4e-3, 0.2, 2650.0, 160).unwrap().mass;
        assert!(best.volume_m3 > fine.volume_m3, "{kind:?}");
        assert!(rel(best.volume_m3, fine.volume_m3) < d2, "{kind:?}");
        assert!(
            rel(best.second_moment_kgm2(), fine.second_moment_kgm2()) < s2,
            "{kind:?}"
        );
        // The union is smaller than the sum of its capsules, and larger than any one.
        let sum: f64 = capsules.capsules.iter().map(Capsule::volume_m3).sum();
        assert!(best.volume_m3 < sum && best.volume_m3 > capsules.capsules[0].volume_m3());
    }
}

fn anisotropy(g: &Grain) -> f64 {
    let (w, _) = g.mass.principal();
    (w[2] - w[0]) / w[2]
}

#[test]
fn hexapod_and_dodecafang_are_isotropic_dolos_is_not() {
    for kind in [RodShape::Hexapod, RodShape::Dodecafang] {
        // Cubic and icosahedral symmetry make the inertia isotropic; what remains is the
        // mesh's O(h²) error, which must shrink with the cell size.
        let a80 = anisotropy(&Grain::rods(kind, 4e-3, 0.2, 2650.0, 80).unwrap());
        let a160 = anisotropy(&Grain::rods(kind, 4e-3, 0.2, 2650.0, 160).unwrap());
        println!("{kind:?}: anisotropy {a80:.2e} at 80 cells, {a160:.2e} at 160");
        assert!(a160 < 5e-5, "{kind:?}: {a160:e}");
        let c = Grain::rods(kind, 4e-3, 0.2, 2650.0, 160)
            .unwrap()
            .mass
            .centroid_m;
        assert!(c.length() < 1e-5 * 4e-3, "{kind:?} centroid {c}");
    }
    let dolos = Grain::rods(RodShape::Dolos, 4e-3, 0.2, 2650.0, 160).unwrap();
    assert!(anisotropy(&dolos) > 0.5, "{}", anisotropy(&dolos));
    // The shank (z) is the axis of least inertia; x and y are equal by the dolos's
    // 180-degree symmetry about (1, 1, 0).
    let j = dolos.mass.inertia_kgm2();
    assert!(j.z_axis.z < 0.5 * j.x_axis.x);
    assert!(rel(j.x_axis.x, j.y_axis.y) < 1e-4);
}

#[test]
fn sphere_grain_is_exact() {
    let g = Grain::sphere(1e-3, 2650.0).unwrap();
    let r = g.mass.report();
    let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * 1e-9;
    assert!(rel(r.mass_kg, m) < 1e-15);
    for k in 0..3 {
        assert!(rel(r.principal_moments_kgm2[k], 0.4 * m * 1e-6) < 1e-14);
    }
    assert!(rel(r.second_moment_kgm2, 0.6 * m * 1e-6) < 1e-14);
    assert!(rel(r.equivalent_radius_m, 1e-3) < 1e-15);
}

#[test]
fn mesh_grain_rescales_to_the_requested_size() {
    let mesh = sandhom::grain::mesh::box_mesh(DVec3::ZERO, DVec3::new(2.0, 1.0, 1.0));
    let g = Grain::from_mesh(mesh, 1000.0, Some(1e-3), None).unwrap();
    assert!(rel(g.mass.volume_m3, 0.5e-3 * 0.5e-3 * 1e-3) < 1e-12);
    assert!((g.mass.centroid_m - DVec3::new(0.5e-3, 0.25e-3, 0.25e-3)).length() < 1e-15);
}

#[test]
fn convex_decomposition_of_a_hexapod_covers_it() {
    let Grain { shape, mass } = Grain::rods(RodShape::Hexapod, 1.0, 0.25, 1.0, 32).unwrap();
    let sandhom::grain::Shape::Rods { capsules, .. } = shape else {
        unreachable!()
    };
    let mesh: TriMesh = capsule_mesh(&capsules, 32);
    let pieces = sandhom::grain::decompose::convex_decomposition(&mesh, &Default::default());
    assert!(
        pieces.len() >= 3,
        "a hexapod needs at least 3 convex pieces: {}",
        pieces.len()
    );
    let total: f64 = pieces.iter().map(TriMesh::signed_volume).sum();
    for p in &pieces {
        assert!(p.signed_volume() > 0.0);
    }
    // Pieces may overlap and round off the creases: their volumes add up to about the solid.
    let ratio = total / mass.volume_m3;
    println!("{} pieces, volume ratio {ratio:.3}", pieces.len());
    assert!((0.9..1.3).contains(&ratio), "{ratio}");
}
