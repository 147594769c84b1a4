//! `sandhom sweep`: a grid of RVE tests (shapes × frictions × pressures × Lode angles, plus an
//! isotropic compression–unloading per shape, friction and pressure), run in parallel, one
//! test per job, resumable.
//!
//! Layout of the output folder:
//! - `packings/<shape>_p<pressure>_<hash>.json`: one packing per shape and pressure (the hash
//!   is of every setting that shapes the packing), prepared first, shared by its tests;
//! - `points/<id>/series.csv`, `points/<id>/summary.json`: one folder per test; a test whose
//!   `summary.json` exists is done and skipped on a rerun (it is written last, atomically, so
//!   a killed run loses only the tests it was running);
//! - `yield_points.csv`, `elastic.csv`: every finished test's yield points and elastic moduli
//!   in grid order, rewritten as tests finish;
//! - `sweep.json`: the grid and, at the end, what ran, what was skipped and what failed.
//!
//! Every test starts from its packing file, so a resumed sweep gives the same results as an
//! uninterrupted one.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use rayon::prelude::*;
use sandhom::output::write_json;
use sandhom::rve::prepare::packing_key;
use sandhom::rve::records::{self, ELASTIC_COLUMNS, TestSummary, YIELD_COLUMNS};
use sandhom::scene::dem::{packing_provenance, prepare_packing};
use sandhom::scene::rve::RveScene;
use sandhom::viz::{LabelledPoint, Recorder};
use serde_json::{Value, json};

use super::InputError;
use super::dem::progress;
use super::rve::run_test;

#[derive(Args)]
pub struct SweepArgs {
    /// RVE scene with a [sweep] table (see scenes/README.md).
    #[arg(long)]
    pub(crate) scene: PathBuf,
    /// Override a scene value (as for `sandhom rve`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub(crate) sets: Vec<String>,
    /// Output folder.
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Tests run at once (default: the number of cores).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Record the yield points as they are found to this .rrd file.
    #[arg(long)]
    pub(crate) rrd: Option<PathBuf>,
}

/// One test of the grid.
struct Point {
    id: String,
    scene: RveScene,
    packing: PathBuf,
}

fn tag(v: f64) -> String {
    format!("{v}").replace('-', "m").replace('.', "_")
}

/// The grid's tests in order.
fn grid(scene: &RveScene, out: &Path) -> Result<Vec<Point>> {
    let sw = scene.sweep.as_ref().ok_or_else(|| {
        InputError(
            "the scene has no [sweep] table: `sandhom sweep` needs one (see scenes/README.md)"
                .into(),
        )
    })?;
    let or = |v: &Vec<f64>, d: f64| if v.is_empty() { vec![d] } else { v.clone() };
    let shapes = if sw.shapes.is_empty() {
        vec![scene.grain.shape.clone()]
    } else {
        sw.shapes.clone()
    };
    let frictions = or(&sw.frictions, scene.contact.friction);
    let pressures = or(&sw.pressures_pa, scene.packing.pressure_pa);
    let mut points = Vec::new();
    for shape in &shapes {
        for &mu in &frictions {
            for &p in &pressures {
                let mut base = scene.clone();
                base.sweep = None;
                base.grain.shape = shape.clone();
                base.contact.friction = mu;
                base.packing.pressure_pa = p;
                let prov =
                    packing_provenance(&base.grain, &base.packing, &base.contact, &base.integrator);
                let name = shape.replace(['/', '\\', '.'], "_");
                let packing = out.join("packings").join(format!(
                    "{name}_p{}_{}.json",
                    tag(p),
                    packing_key(&prov)
                ));
                let mut tests = Vec::new();
                if sw.bulk {
                    let mut s = base.clone();
                    s.test.protocol = "isotropic".into();
                    s.test.probe_strains.clear();
                    tests.push((s, "isotropic".to_string()));
                }
                if sw.lode_deg.is_empty() {
                    let s = base.clone();
                    let id = s.test.protocol.clone();
                    tests.push((s, id));
                } else {
                    for &lode in &sw.lode_deg {
                        let mut s = base.clone();
                        s.test.protocol = "true_triaxial".into();
                        s.test.lode_deg = lode;
                        tests.push((s, format!("true_triaxial_lode{}", tag(lode))));
                    }
                }
                for (s, what) in tests {
                    points.push(Point {
                        id: format!("{name}_mu{}_p{}_{what}", tag(mu), tag(p)),
                        scene: s,
                        packing: packing.clone(),
                    });
                }
            }
        }
    }
    Ok(points)
}

fn done(out: &Path, p: &Point) -> Option<TestSummary> {
    TestSummary::load(&out.join("points").join(&p.id).join("summary.json"))
}

/// Rewrite yield_points.csv and elastic.csv from every finished test, in grid order.
fn aggregate(out: &Path, points: &[Point]) -> Result<(usize, usize)> {
    let finished: Vec<TestSummary> = points.iter().filter_map(|p| done(out, p)).collect();
    let ny = records::write(
        &out.join("yield_points.csv"),
        &YIELD_COLUMNS,
        finished.iter().flat_map(TestSummary::yield_rows),
    )?;
    let ne = records::write(
        &out.join("elastic.csv"),
        &ELASTIC_COLUMNS,
        finished.iter().flat_map(TestSummary::elastic_rows),
    )?;
    Ok((ny, ne))
}

pub fn run(a: SweepArgs) -> Result<()> {
    let scene = RveScene::load(&a.scene, &a.sets)?;
    let jobs = match a.jobs {
        Some(0) => return Err(InputError("--jobs must be at least 1".into()).into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let points = grid(&scene, &a.out)?;
    std::fs::create_dir_all(a.out.join("packings"))
        .with_context(|| format!("creating {}", a.out.display()))?;
    let started = Instant::now();
    let grid_json: Vec<Value> = points
        .iter()
        .map(|p| json!({"id": p.id, "protocol": p.scene.test.protocol, "lode_deg": p.scene.test.lode_deg, "packing": p.packing}))
        .collect();
    write_json(
        &a.out.join("sweep.json"),
        &json!({"scene": a.scene, "sets": a.sets, "jobs": jobs, "points": grid_json}),
    )?;
    let todo: Vec<&Point> = points
        .iter()
        .filter(|p| done(&a.out, p).is_none())
        .collect();
    let skipped = points.len() - todo.len();
    let mut packings: Vec<&Point> = Vec::new();
    for p in &todo {
        if !p.packing.exists() && !packings.iter().any(|q| q.packing == p.packing) {
            packings.push(p);
        }
    }
    eprintln!(
        "sweep: {} tests ({skipped} already done), {} packings to prepare, {jobs} jobs",
        points.len(),
        packings.len()
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker pool")?;
    let bar = progress((packings.len() + todo.len()) as u64, "sweep");
    let base = a.scene.parent().unwrap_or(Path::new(".")).to_owned();
    let failures: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());
    pool.install(|| {
        packings.par_iter().with_max_len(1).for_each(|p| {
            let s = &p.scene;
            let r = prepare_packing(
                &s.grain,
                &s.packing,
                &s.contact,
                &s.integrator,
                &base,
                Some(&p.packing),
                |_| {},
            );
            if let Err(e) = r {
                failures
                    .lock()
                    .expect("lock")
                    .push((p.packing.display().to_string(), format!("{e:#}")));
            }
            bar.inc(1);
        });
    });
    let recorder = match &a.rrd {
        Some(path) => Some(Mutex::new(
            Recorder::to_file(path).with_context(|| format!("recording {}", path.display()))?,
        )),
        None => None,
    };
    let found: Mutex<Vec<LabelledPoint>> = Mutex::new(Vec::new());
    let csv_lock = Mutex::new(());
    pool.install(|| {
        todo.par_iter().with_max_len(1).for_each(|p| {
            if !p.packing.exists() {
                bar.inc(1);
                return; // its packing failed, reported above
            }
            bar.set_message(p.id.clone());
            let dir = a.out.join("points").join(&p.id);
            match run_test(&p.scene, &a.scene, &a.sets, &p.packing, &dir, None, true) {
                Ok(summary) => {
                    if let Some(rec) = &recorder {
                        let mut all = found.lock().expect("lock");
                        let logged = serde_json::from_value::<TestSummary>(summary)
                            .map_err(anyhow::Error::from)
                            .and_then(|s| {
                                all.extend(s.yield_points.iter().map(|q| LabelledPoint {
                                    label: format!("{} {}", p.id, q.kind),
                                    principal_pa: [q.s1_pa, q.s2_pa, q.s3_pa],
                                    p_pa: q.p_pa,
                                    q_pa: q.q_pa,
                                }));
                                rec.lock().expect("lock").log_yield_points(&all)
                            });
                        if let Err(e) = logged {
                            failures
                                .lock()
                                .expect("lock")
                                .push((p.id.clone(), format!("{e:#}")));
                        }
                    }
                    let _g = csv_lock.lock().expect("lock");
                    if let Err(e) = aggregate(&a.out, &points) {
                        failures
                            .lock()
                            .expect("lock")
                            .push((p.id.clone(), format!("{e:#}")));
                    }
                }
                Err(e) => failures
                    .lock()
                    .expect("lock")
                    .push((p.id.clone(), format!("{e:#}"))),
            }
            bar.inc(1);
        });
    });
    bar.finish_and_clear();
    if let Some(rec) = &recorder {
        rec.lock().expect("lock").finish()?;
    }
    let (ny, ne) = aggregate(&a.out, &points)?;
    let failures = failures.into_inner().expect("lock");
    write_json(
        &a.out.join("sweep.json"),
        &json!({
            "scene": a.scene, "sets": a.sets, "jobs": jobs, "points": grid_json,
            "ran": todo.len(), "skipped": skipped,
            "failed": failures.iter().map(|(id, e)| json!({"id": id, "error": e})).collect::<Vec<_>>(),
            "yield_point_rows": ny, "elastic_rows": ne,
            "wall_s": started.elapsed().as_secs_f64(),
        }),
    )?;
    eprintln!(
        "sweep: {} tests run, {skipped} skipped, {} failed in {:.0} s; {ny} yield points, {ne} elastic rows in {}",
        todo.len(),
        failures.len(),
        started.elapsed().as_secs_f64(),
        a.out.display()
    );
    if !failures.is_empty() {
        for (id, e) in &failures {
            eprintln!("  {id}: {e}");
        }
        anyhow::bail!("{} of the sweep's tests failed", failures.len());
    }
    Ok(())
}
