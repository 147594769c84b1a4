//! `sandhom demo`: the pipeline on built-in defaults.
//!
//! 1. The four built-in grains at the sizes the scenes use: mass properties printed and
//!    written to `out/demo/grains.json`, render meshes as OBJ beside it.
//! 2. A small sphere sweep (`scenes/demo_sweep.toml`, built in: 300 spheres, nine
//!    true-triaxial tests and three isotropic ones at 2, 6 and 20 kPa, the pressures of the
//!    column the README runs the card in; about 75 s on 2 cores) into
//!    `out/demo/sweep/`, fitted into the material card `out/demo/sand_demo.toml` with its
//!    plots (`out/demo/sand_demo_*.png`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use sandhom::grain::{self, Grain, RodShape, Shape};
use sandhom::output::{write_atomic, write_json};
use serde_json::json;

#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Stop after the grains (skip the sweep and the fit).
    #[arg(long)]
    grains_only: bool,
}

/// The demo's sweep scene.
const DEMO_SWEEP: &str = include_str!("../../scenes/demo_sweep.toml");

pub fn run(a: DemoArgs) -> Result<()> {
    let rho = grain::DEFAULT_DENSITY_KGM3;
    let mut grains = vec![Grain::sphere(grain::DEFAULT_RADIUS_M, rho)?];
    for kind in [RodShape::Hexapod, RodShape::Dolos, RodShape::Dodecafang] {
        grains.push(Grain::rods(
            kind,
            grain::DEFAULT_SIZE_M,
            grain::DEFAULT_ASPECT,
            rho,
            grain::DEFAULT_MASS_CELLS,
        )?);
    }
    let mut records = Vec::new();
    for g in &grains {
        let report = g.mass.report();
        print!("{}", super::mass::table(&g.name(), &report));
        let parameters = match &g.shape {
            Shape::Sphere { radius_m } => json!({ "radius_m": radius_m }),
            Shape::Rods {
                size_m,
                aspect,
                capsules,
                ..
            } => json!({
                "size_m": size_m,
                "aspect": aspect,
                "rod_radius_m": capsules.capsules[0].radius_m,
                "capsules": capsules.capsules,
                "mass_mesh_cells": grain::DEFAULT_MASS_CELLS,
            }),
            Shape::Mesh { .. } => json!({}),
        };
        let obj = a.out.join(format!("{}.obj", g.name()));
        let text =
            grain::obj::obj_text(&g.render_mesh(), &[&format!("sandhom demo: {}", g.name())]);
        write_atomic(&obj, text.as_bytes())
            .with_context(|| format!("writing {}", obj.display()))?;
        records.push(json!({
            "name": g.name(),
            "parameters": parameters,
            "mass": report,
            "render_mesh": obj.file_name().map(|f| f.to_string_lossy().into_owned()),
        }));
    }
    let path = a.out.join("grains.json");
    let doc = json!({
        "sandhom_version": env!("CARGO_PKG_VERSION"),
        "units": "SI: m, kg, kg/m3, kg m2; tensors about the centroid, row-major",
        "grains": records,
    });
    write_json(&path, &doc).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    if a.grains_only {
        return Ok(());
    }
    let scene = a.out.join("demo_sweep.toml");
    write_atomic(&scene, DEMO_SWEEP.as_bytes())
        .with_context(|| format!("writing {}", scene.display()))?;
    let sweep_dir = a.out.join("sweep");
    println!("sweep: {} -> {}", scene.display(), sweep_dir.display());
    super::sweep::run(super::sweep::SweepArgs {
        scene,
        sets: vec![],
        out: sweep_dir.clone(),
        jobs: None,
        rrd: None,
    })?;
    super::fit::run(super::fit::FitArgs {
        dir: sweep_dir,
        kind: "critical".into(),
        out: a.out.join("sand_demo.toml"),
        model: None,
        grain_density: None,
        resamples: 400,
        rrd: Some(a.out.join("fit.rrd")),
    })?;
    Ok(())
}
