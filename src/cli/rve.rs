//! `sandhom rve`: one test of the RVE lab — make (or load) the packing, run the loading path,
//! find the peak, critical and dissipation yield points and the elastic moduli.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use sandhom::dem::{Measurement, World};
use sandhom::output::{CsvWriter, write_json};
use sandhom::rve::protocol::bulk_curve;
use sandhom::rve::yield_point::{YieldPoint, friction_angle_deg, yield_points};
use sandhom::scene::dem::prepare_packing;
use sandhom::scene::rve::RveScene;
use sandhom::viz::{LabelledPoint, Recorder};
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::dem::{RunArgs, in_pool, measurement_json, progress};

#[derive(Args)]
pub struct RveArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Packing file: loaded if it exists (and was made with the scene's settings), else the
    /// packing is prepared and saved there. Default: OUT/packing.json, always prepared.
    #[arg(long)]
    packing: Option<PathBuf>,
}

/// One row of elastic.csv: a modulus at a strain (rve::protocol module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ElasticRow {
    /// bulk | shear_secant | shear_tangent
    pub kind: String,
    /// bulk: volumetric Hencky strain from the stress-free state; shear: deviatoric strain norm.
    pub strain: f64,
    /// bulk: p; shear: ‖s − s₀‖ (secant) or the probe's Δσ_xy (tangent), Pa.
    pub stress_pa: f64,
    pub modulus_pa: f64,
    pub p_pa: f64,
}

/// Run the scene's test in `out` (series.csv, summary.json written last), the packing from
/// `packing_file`; returns the summary. `quiet` hides the progress bars (a sweep shows its own).
pub fn run_test(
    scene: &RveScene,
    scene_path: &Path,
    sets: &[String],
    packing_file: &Path,
    out: &Path,
    mut recorder: Option<&mut Recorder>,
    quiet: bool,
) -> Result<serde_json::Value> {
    let base = scene_path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let series_path = out.join("series.csv");
    let mut series = CsvWriter::create(&series_path, &Measurement::CSV_HEADER)
        .with_context(|| format!("writing {}", series_path.display()))?;
    let started = Instant::now();
    let t = &scene.test;
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        progress(0, "compaction")
    };
    let mut count = 0u64;
    let mut io_error = None;
    let prepared = prepare_packing(
        &scene.grain,
        &scene.packing,
        &scene.contact,
        &scene.integrator,
        base,
        Some(packing_file),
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
    let prepared = prepared?;
    let preparation = prepared.report;
    let mut world = prepared.world;
    let prep_s = started.elapsed().as_secs_f64();
    let compaction_steps = world.step;
    let initial = world.measure();

    let p0 = scene.packing.pressure_pa;
    let test = t.test(p0);
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        progress(1000, "loading")
    };
    let mut failure: Option<anyhow::Error> = None;
    let record = test.run(&mut world, |w, s| {
        bar.set_position((1000.0 * (s.strain / t.max_strain).clamp(0.0, 1.0)) as u64);
        if let Err(e) = series.row(&s.m.csv_row("loading")) {
            failure.get_or_insert(e.into());
        }
        if let Some(r) = recorder.as_deref_mut() {
            if let Err(e) = r.log_stress_path(&s.m) {
                failure.get_or_insert(e);
            }
            if s.m.step.is_multiple_of(t.rerun_interval_steps)
                && let Err(e) = r.log_rve(w, &s.m)
            {
                failure.get_or_insert(e);
            }
        }
    });
    bar.finish_and_clear();
    if let Some(e) = failure {
        return Err(e.context("writing the test's outputs"));
    }
    let record = record?;
    let samples = &record.samples;
    let (points, window): (Vec<YieldPoint>, _) = if test.path.shears() {
        yield_points(samples, t.dissipation_threshold)
    } else {
        (Vec::new(), None)
    };
    if let Some(r) = recorder {
        let labelled: Vec<_> = points
            .iter()
            .map(|p| LabelledPoint {
                label: p.kind.to_string(),
                principal_pa: [p.s1_pa, p.s2_pa, p.s3_pa],
                p_pa: p.p_pa,
                q_pa: p.q_pa,
            })
            .collect();
        r.log_yield_points(&labelled)?;
    }
    let mut elastic: Vec<ElasticRow> = Vec::new();
    let bulk = if test.path.shears() {
        Vec::new()
    } else {
        bulk_curve(samples)
    };
    for b in bulk {
        elastic.push(ElasticRow {
            kind: "bulk".into(),
            strain: b.strain,
            stress_pa: b.p_pa,
            modulus_pa: b.modulus_pa,
            p_pa: b.p_pa,
        });
    }
    for pr in &record.probes {
        if pr.secant_modulus_pa.is_finite() {
            elastic.push(ElasticRow {
                kind: "shear_secant".into(),
                strain: pr.deviatoric_strain,
                stress_pa: pr.deviatoric_stress_pa,
                modulus_pa: pr.secant_modulus_pa,
                p_pa: pr.p_pa,
            });
        }
        elastic.push(ElasticRow {
            kind: "shear_tangent".into(),
            strain: pr.deviatoric_strain,
            stress_pa: 2.0 * pr.amplitude * pr.tangent_modulus_pa,
            modulus_pa: pr.tangent_modulus_pa,
            p_pa: pr.p_pa,
        });
    }
    let angle = |kind: &str| {
        points
            .iter()
            .find(|p| p.kind == kind)
            .map(|p| friction_angle_deg(p.s1_pa, p.s3_pa))
    };
    let critical = points.iter().find(|p| p.kind == "critical");
    let last = &samples.last().expect("samples").m;
    let summary = json!({
        "scene": scene_path,
        "sets": sets,
        "protocol": test.path.name(),
        "lode_target_deg": match test.path { sandhom::rve::LoadPath::TrueTriaxial { lode_deg } => Some(lode_deg), _ => None },
        "seed": scene.packing.seed,
        "grains": world.bodies.len(),
        "shape": scene.grain.shape,
        "friction": world.model.friction(),
        "contact_law": scene.contact.law,
        "pressure_pa": p0,
        "inertial_number": t.inertial_number,
        "strain_rate_per_s": record.strain_rate_per_s,
        "dt_s": world.dt,
        "packing_file": packing_file,
        "packing_loaded": prepared.loaded,
        "preparation": preparation,
        "compaction_steps": compaction_steps,
        "test_steps": world.step - compaction_steps,
        "peak_friction_angle_deg": angle("peak"),
        "critical_friction_angle_deg": angle("critical"),
        "critical_solid_fraction": critical.map(|p| p.solid_fraction),
        "critical_coordination": critical.map(|p| p.coordination),
        "critical_window": window,
        "initial_solid_fraction": initial.solid_fraction,
        "yield_points": points,
        "probes": record.probes,
        "elastic": elastic,
        "prepared": measurement_json(&initial),
        "final": measurement_json(last),
        "ledger_imbalance_relative_to_work": last.imbalance_j / last.ledger.work_j.abs().max(1e-300),
        "preparation_wall_s": prep_s,
        "wall_s": started.elapsed().as_secs_f64(),
        "threads": rayon::current_num_threads(),
        "units": "SI; yield points as compression-positive principal stresses s1 >= s2 >= s3 (Pa); series.csv stress tension positive",
    });
    let path = out.join("summary.json");
    write_json(&path, &summary).with_context(|| format!("writing {}", path.display()))?;
    Ok(summary)
}

pub fn run(a: RveArgs) -> Result<()> {
    in_pool(a.run.threads, || run_in_pool(a))
}

fn run_in_pool(a: RveArgs) -> Result<()> {
    let packing = a.packing;
    let a = a.run;
    let scene = RveScene::load(&a.scene, &a.sets)?;
    let mut recorder = match &a.rrd {
        Some(path) => {
            Some(Recorder::to_file(path).with_context(|| format!("recording {}", path.display()))?)
        }
        None => None,
    };
    let packing_file = match packing {
        Some(p) => p,
        None => {
            let p = a.out.join("packing.json");
            // Without --packing the packing is made anew each run.
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
            }
            p
        }
    };
    let s = run_test(
        &scene,
        &a.scene,
        &a.sets,
        &packing_file,
        &a.out,
        recorder.as_mut(),
        false,
    )?;
    if let Some(r) = &recorder {
        r.finish()?;
    }
    let f = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    eprintln!(
        "rve: {} {} grains, mu {}: peak {:.2} deg, critical {:.2} deg, critical solid fraction {:.4}; {:.0} s; wrote {}",
        s["protocol"].as_str().unwrap_or("?"),
        s["grains"],
        s["friction"],
        f("peak_friction_angle_deg"),
        f("critical_friction_angle_deg"),
        f("critical_solid_fraction"),
        f("wall_s"),
        a.out.display()
    );
    Ok(())
}
