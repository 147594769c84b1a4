//! `sandhom sweep`: a grid of RVE tests run in parallel, resumable (`rve::sweep` holds the
//! grid, the resume and the aggregation, and documents the output folder); this file parses
//! the arguments and shows the progress.

use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

use anyhow::{Context, Result};
use clap::Args;
use sandhom::output::refuse_inputs;
use sandhom::rve::lab::TestReport;
use sandhom::rve::sweep::{Sweep, SweepObserver};
use sandhom::scene::rve::RveScene;
use sandhom::viz::{LabelledPoint, Recorder};

use super::InputError;
use super::dem::progress;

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

/// The terminal's and the recording's view of a sweep: one bar over packings and tests, the
/// yield points found so far in the .rrd.
struct Watch {
    bar: OnceLock<indicatif::ProgressBar>,
    jobs: usize,
    recorder: Option<Mutex<Recorder>>,
    found: Mutex<Vec<LabelledPoint>>,
}

impl Watch {
    fn bar(&self) -> Option<&indicatif::ProgressBar> {
        self.bar.get()
    }
}

impl SweepObserver for Watch {
    fn planned(&self, tests: usize, skipped: usize, packings: usize) {
        eprintln!(
            "sweep: {tests} tests ({skipped} already done), {packings} packings to prepare, {} jobs",
            self.jobs
        );
        let _ = self
            .bar
            .set(progress((packings + tests - skipped) as u64, "sweep"));
    }

    fn started(&self, id: &str) {
        if let Some(b) = self.bar() {
            b.set_message(id.to_owned());
        }
    }

    fn step_done(&self) {
        if let Some(b) = self.bar() {
            b.inc(1);
        }
    }

    fn finished(&self, id: &str, report: &TestReport) -> Result<()> {
        let Some(rec) = &self.recorder else {
            return Ok(());
        };
        let mut all = self.found.lock().expect("lock");
        all.extend(report.yield_points.iter().map(|q| LabelledPoint {
            label: format!("{id} {}", q.kind),
            principal_pa: [q.s1_pa, q.s2_pa, q.s3_pa],
            p_pa: q.p_pa,
            q_pa: q.q_pa,
        }));
        rec.lock().expect("lock").log_yield_points(&all)
    }
}

pub fn run(a: SweepArgs) -> Result<()> {
    let scene = RveScene::load(&a.scene, &a.sets)?;
    if let Some(rrd) = &a.rrd {
        refuse_inputs(&[rrd.as_path()], &[(a.scene.as_path(), "the scene")])?;
    }
    let jobs = match a.jobs {
        Some(0) => return Err(InputError("--jobs must be at least 1".into()).into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let points = scene
        .sweep_points(&a.scene, &a.sets, &a.out)
        .ok_or_else(|| {
            InputError(
                "the scene has no [sweep] table: `sandhom sweep` needs one (see scenes/README.md)"
                    .into(),
            )
        })?;
    let sweep = Sweep {
        points,
        out: a.out.clone(),
        jobs,
        scene: a.scene.clone(),
        sets: a.sets.clone(),
    };
    let recorder = match &a.rrd {
        Some(path) => Some(Mutex::new(
            Recorder::to_file(path).with_context(|| format!("recording {}", path.display()))?,
        )),
        None => None,
    };
    let watch = Watch {
        bar: OnceLock::new(),
        jobs,
        recorder,
        found: Mutex::new(Vec::new()),
    };
    let outcome = sweep.run(&watch);
    if let Some(b) = watch.bar() {
        b.finish_and_clear();
    }
    let outcome = outcome?;
    if let Some(rec) = watch.recorder {
        rec.into_inner().expect("lock").finish()?;
    }
    let failed = &outcome.failed;
    eprintln!(
        "sweep: {} tests run, {} skipped, {} failed in {:.0} s; {} yield points, {} elastic rows in {}",
        outcome.ran,
        outcome.skipped,
        failed.len(),
        outcome.wall_s,
        outcome.yield_point_rows,
        outcome.elastic_rows,
        a.out.display()
    );
    let spread = a.out.join("seed_spread.csv");
    if spread.exists() {
        eprintln!(
            "sweep: the seed-to-seed spread of each test's yield points in {}",
            spread.display()
        );
    }
    if !failed.is_empty() {
        for f in failed {
            eprintln!("  {}: {}", f.id, f.error);
        }
        anyhow::bail!("{} of the sweep's tests failed", failed.len());
    }
    Ok(())
}
