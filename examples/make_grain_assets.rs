//! Writes assets/hexapod.obj, assets/dolos.obj and assets/dodecafang.obj from the built-in
//! capsule unions (see `sandhom::grain::rod_asset_obj`). Run from the repository root:
//! `cargo run --release --example make_grain_assets`.

use sandhom::grain::{RodShape, rod_asset_obj};

fn main() -> std::io::Result<()> {
    for kind in [RodShape::Hexapod, RodShape::Dolos, RodShape::Dodecafang] {
        let path = std::path::Path::new("assets").join(format!("{}.obj", kind.name()));
        sandhom::output::write_atomic(&path, rod_asset_obj(kind).as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
