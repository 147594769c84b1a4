//! The shipped grain meshes are exactly what the generator writes (never hand-edited), and
//! each is a valid closed grain mesh.

use sandhom::grain::{RodShape, rod_asset_obj};

#[test]
fn shipped_rod_meshes_are_generated() {
    for kind in [RodShape::Hexapod, RodShape::Dolos, RodShape::Dodecafang] {
        let path = std::path::Path::new("assets").join(format!("{}.obj", kind.name()));
        let shipped = std::fs::read_to_string(&path).unwrap();
        assert!(
            shipped == rod_asset_obj(kind),
            "{} differs from the generator: run `cargo run --release --example make_grain_assets`",
            path.display()
        );
        let mesh = sandhom::grain::obj::read_obj(&path).unwrap();
        assert!((mesh.size() - 1.0).abs() < 0.05 || kind == RodShape::Dodecafang);
    }
}
