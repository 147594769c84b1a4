//! `sandhom rve`: one test of the RVE lab — make the packing, run the loading path, find the
//! peak, critical and dissipation yield points.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use sandhom::dem::World;
use sandhom::output::write_json;
use sandhom::rve::yield_point::{friction_angle_deg, yield_points};
use sandhom::rve::{Triaxial, protocol::strain_rate_for};
use sandhom::scene::dem::prepare_packing;
use sandhom::scene::rve::RveScene;
use serde_json::json;

use super::dem::{RunArgs, init_threads, measurement_json, progress};

#[derive(Args)]
pub struct RveArgs {
    #[command(flatten)]
    run: RunArgs,
}

pub fn run(a: RveArgs) -> Result<()> {
    let a = a.run;
    init_threads(a.threads)?;
    let scene = RveScene::load(&a.scene, &a.sets)?;
    let base = a.scene.parent().unwrap_or(Path::new("."));
    let (mut series, mut recorder) = a.open_outputs()?;
    let started = Instant::now();
    let t = &scene.test;

    let bar = progress(0, "compaction");
    let mut count = 0u64;
    let mut io_error = None;
    let world = prepare_packing(
        &scene.grain,
        &scene.packing,
        &scene.contact,
        &scene.integrator,
        base,
        |w: &World| {
            count += 1;
            bar.tick();
            if count.is_multiple_of(t.sample_steps)
                && let Err(e) = series.row(&w.measure().csv_row("compaction"))
            {
                io_error.get_or_insert(e);
            }
        },
    );
    bar.finish_and_clear();
    if let Some(e) = io_error {
        return Err(anyhow::Error::from(e).context("writing series.csv"));
    }
    let mut world = world?;
    let compaction_steps = world.step;
    let prepared = world.measure();

    let test = Triaxial {
        pressure_pa: scene.packing.pressure_pa,
        inertial_number: t.inertial_number,
        max_strain: t.max_strain,
        extension: t.protocol == "triaxial_extension",
        sample_steps: t.sample_steps,
    };
    let rate = strain_rate_for(&world, t.inertial_number, scene.packing.pressure_pa);
    let bar = progress(1000, "loading");
    let e0 = world.cell.strain.z_axis.z;
    let mut failure: Option<anyhow::Error> = None;
    let samples = test.run(&mut world, |w, m| {
        bar.set_position((1000.0 * (m.strain.z_axis.z - e0).abs() / t.max_strain) as u64);
        if let Err(e) = series.row(&m.csv_row("loading")) {
            failure.get_or_insert(e.into());
        }
        if let Some(r) = recorder
            .as_mut()
            .filter(|_| m.step.is_multiple_of(t.rerun_interval_steps))
            && let Err(e) = r.log_rve(w, m)
        {
            failure.get_or_insert(e);
        }
    });
    bar.finish_and_clear();
    if let Some(e) = failure {
        return Err(e.context("writing the test's outputs"));
    }
    let samples = samples?;
    let (points, window) = yield_points(&samples, t.dissipation_threshold);
    let angle = |kind: &str| {
        points
            .iter()
            .find(|p| p.kind == kind)
            .map(|p| friction_angle_deg(p.s1_pa, p.s3_pa))
    };
    let critical = points.iter().find(|p| p.kind == "critical");
    let last = samples.last().expect("samples");
    let summary = json!({
        "scene": a.scene,
        "sets": a.sets,
        "protocol": t.protocol,
        "seed": scene.packing.seed,
        "grains": world.bodies.len(),
        "shape": world.kinds[0].name,
        "friction": world.model.friction,
        "contact_law": scene.contact.law,
        "pressure_pa": scene.packing.pressure_pa,
        "inertial_number": t.inertial_number,
        "axial_strain_rate_per_s": rate,
        "dt_s": world.dt,
        "compaction_steps": compaction_steps,
        "test_steps": world.step - compaction_steps,
        "peak_friction_angle_deg": angle("peak"),
        "critical_friction_angle_deg": angle("critical"),
        "critical_solid_fraction": critical.map(|p| p.solid_fraction),
        "critical_coordination": critical.map(|p| p.coordination),
        "critical_window": window,
        "initial_solid_fraction": prepared.solid_fraction,
        "yield_points": points,
        "prepared": measurement_json(&prepared),
        "final": measurement_json(last),
        "ledger_imbalance_relative_to_work": last.imbalance_j / last.ledger.work_j.abs().max(1e-300),
        "wall_s": started.elapsed().as_secs_f64(),
        "threads": rayon::current_num_threads(),
        "units": "SI; yield points as compression-positive principal stresses s1 >= s2 >= s3 (Pa); series.csv stress tension positive",
    });
    let path = a.out.join("summary.json");
    write_json(&path, &summary).with_context(|| format!("writing {}", path.display()))?;
    if let Some(r) = &recorder {
        r.finish()?;
    }
    eprintln!(
        "rve: {} {} grains, mu {}: peak {:.2} deg, critical {:.2} deg, critical solid fraction {:.4}; wrote {}",
        t.protocol,
        world.bodies.len(),
        world.model.friction,
        angle("peak").unwrap_or(f64::NAN),
        angle("critical").unwrap_or(f64::NAN),
        critical.map_or(f64::NAN, |p| p.solid_fraction),
        a.out.display()
    );
    Ok(())
}
