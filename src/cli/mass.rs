//! `sandhom mass`: mass properties of one grain (supplement C).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use sandhom::grain::{self, Grain, RodShape};

use super::InputError;

#[derive(Args)]
pub struct MassArgs {
    /// sphere, hexapod, dolos, dodecafang, or the path of a closed triangle mesh (.obj, metres)
    shape: String,
    /// Sphere radius, m.
    #[arg(long, allow_hyphen_values = true)]
    radius: Option<f64>,
    /// Overall length, m: tip to tip for a rod grain; for a mesh, the largest extent of its
    /// bounding box after rescaling (default: the mesh as it is).
    #[arg(long, allow_hyphen_values = true)]
    size: Option<f64>,
    /// Rod radius / arm length of a rod grain.
    #[arg(long, allow_hyphen_values = true)]
    aspect: Option<f64>,
    /// Density, kg/m3.
    #[arg(long, allow_hyphen_values = true, default_value_t = grain::DEFAULT_DENSITY_KGM3)]
    density: f64,
    /// Grid cells along a rod grain's bounding box for its mass mesh (error ~ cells^-2).
    #[arg(long, default_value_t = grain::DEFAULT_MASS_CELLS)]
    cells: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// Build the grain named on the command line.
pub fn grain_from_args(a: &MassArgs) -> Result<Grain> {
    let only = |flag: &str, given: bool, applies: &str| -> Result<()> {
        if given {
            Err(InputError(format!(
                "--{flag} applies to {applies} only, not to {}",
                a.shape
            ))
            .into())
        } else {
            Ok(())
        }
    };
    match a.shape.as_str() {
        "sphere" => {
            only(
                "size",
                a.size.is_some(),
                "rod grains and meshes (a sphere takes --radius)",
            )?;
            only("aspect", a.aspect.is_some(), "rod grains")?;
            let r = a.radius.unwrap_or(grain::DEFAULT_RADIUS_M);
            Ok(Grain::sphere(r, a.density)?)
        }
        name => {
            only("radius", a.radius.is_some(), "spheres")?;
            if let Some(kind) = rod_kind(name) {
                let size = a.size.unwrap_or(grain::DEFAULT_SIZE_M);
                let aspect = a.aspect.unwrap_or(grain::DEFAULT_ASPECT);
                return Ok(Grain::rods(kind, size, aspect, a.density, a.cells)?);
            }
            only("aspect", a.aspect.is_some(), "rod grains")?;
            let path = PathBuf::from(name);
            if path
                .extension()
                .is_none_or(|e| !e.eq_ignore_ascii_case("obj"))
            {
                return Err(InputError(format!(
                    "unknown shape {name:?}: use sphere, hexapod, dolos, dodecafang, or a .obj file"
                ))
                .into());
            }
            Ok(Grain::from_obj(&path, a.density, a.size)?)
        }
    }
}

fn rod_kind(name: &str) -> Option<RodShape> {
    [RodShape::Hexapod, RodShape::Dolos, RodShape::Dodecafang]
        .into_iter()
        .find(|k| k.name() == name)
}

pub fn run(a: MassArgs) -> Result<()> {
    let g = grain_from_args(&a)?;
    let report = g.mass.report();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&g.name(), &report));
    }
    Ok(())
}

/// A human-readable account of one grain's mass properties.
pub fn table(name: &str, r: &grain::MassReport) -> String {
    let v3 = |v: [f64; 3]| format!("[{:+.6e}, {:+.6e}, {:+.6e}]", v[0], v[1], v[2]);
    let mut s = format!("{name}\n");
    s += &format!("  volume             {:.6e} m3\n", r.volume_m3);
    s += &format!(
        "  mass               {:.6e} kg (density {} kg/m3)\n",
        r.mass_kg, r.density_kgm3
    );
    s += &format!("  equivalent radius  {:.6e} m\n", r.equivalent_radius_m);
    s += &format!("  centroid           {} m\n", v3(r.centroid_m));
    s += &format!(
        "  principal moments  {} kg m2\n",
        v3(r.principal_moments_kgm2)
    );
    s += &format!(
        "  second moment      {:.6e} kg m2 (∫ρ|x-x*|² dV)\n",
        r.second_moment_kgm2
    );
    s += "  inertia about the centroid, kg m2:\n";
    for row in r.inertia_kgm2 {
        s += &format!("    {}\n", v3(row));
    }
    s
}
