//! `sandhom dem`: a packing under an imposed velocity gradient, measured as it deforms.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use sandhom::dem::sanity::{MAX_STEPS, MAX_STRAIN_PER_STEP, max_rate};
use sandhom::dem::{Measurement, World};
use sandhom::output::{CsvWriter, claim_run_folder, refuse_inputs, write_json};
use sandhom::rve::records::StateRecord;
use sandhom::scene::dem::DemScene;
use sandhom::viz::Recorder;
use serde_json::json;

/// The flags every simulating command takes.
#[derive(Args)]
pub struct RunArgs {
    /// Scene file (TOML, see scenes/README.md).
    #[arg(long)]
    pub scene: PathBuf,
    /// Override a scene value: key=value with a dotted key (contact.friction=0.3) or an alias
    /// (friction, grains, seed, pressure_pa, shape, contact_law, restitution, strain,
    /// inertial_number, max_strain).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Output folder for series.csv and summary.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Record a Rerun recording to this .rrd file.
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Replace an earlier run in the output folder (its series.csv, summary.json); without it
    /// such a folder is refused.
    #[arg(long)]
    pub overwrite: bool,
}

/// The files a DEM or RVE run writes in its folder (an RVE run's packing.json, unless it is
/// given with --packing).
pub const RUN_FILES: [&str; 2] = ["summary.json", "series.csv"];

impl RunArgs {
    /// Check where the run writes (never over the scene, one run a folder; `extra` are the
    /// run's other inputs) and clear an earlier run with `--overwrite`. Called after the scene
    /// has been read, before anything is written.
    pub fn claim_outputs(&self, files: &[&str], extra: &[(&Path, &'static str)]) -> Result<()> {
        let (series, summary) = (self.out.join("series.csv"), self.out.join("summary.json"));
        let mut outputs = vec![series.as_path(), summary.as_path()];
        outputs.extend(self.rrd.as_deref());
        let mut inputs = vec![(self.scene.as_path(), "the scene")];
        inputs.extend_from_slice(extra);
        refuse_inputs(&outputs, &inputs)?;
        claim_run_folder(&self.out, files, self.overwrite)?;
        Ok(())
    }

    /// Write the summary.json of a run that failed before it had a result: the scene, its
    /// sets and the error (a folder is never left with an earlier run's summary or none).
    pub fn record_failure(&self, error: &anyhow::Error) {
        let summary = json!({
            "scene": self.scene,
            "sets": self.sets,
            "error": format!("{error:#}"),
        });
        if self.out.is_dir() {
            // The error being reported matters more than one about writing it down.
            let _ = write_json(&self.out.join("summary.json"), &summary);
        }
    }

    /// Create the output folder, `series.csv` with its header, and the recording if asked.
    /// (Called after the scene has been read, so a bad scene leaves nothing behind.)
    pub fn open_outputs(&self) -> Result<(CsvWriter, Option<Recorder>)> {
        self.claim_outputs(&RUN_FILES, &[])?;
        std::fs::create_dir_all(&self.out)
            .with_context(|| format!("creating {}", self.out.display()))?;
        let series_path = self.out.join("series.csv");
        let series = CsvWriter::create(&series_path, &Measurement::CSV_HEADER)
            .with_context(|| format!("writing {}", series_path.display()))?;
        let recorder = match &self.rrd {
            Some(path) => Some(
                Recorder::to_file(path).with_context(|| format!("recording {}", path.display()))?,
            ),
            None => None,
        };
        Ok((series, recorder))
    }
}

#[derive(Args)]
pub struct DemArgs {
    #[command(flatten)]
    run: RunArgs,
}

/// A progress bar on a terminal, nothing otherwise.
pub fn progress(len: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:12} [{bar:40}] {percent:>3}% {elapsed_precise} eta {eta}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// Run `f` from a worker of a rayon pool of `threads` workers ([`thread_count`]), so that
/// the parallel loops it starts begin inside the pool. Started from the main thread (a
/// global pool), each loop hands its work over and puts the caller to sleep until done, a
/// dozen times an MPM step.
pub fn in_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> Result<T> + Send) -> Result<T> {
    let n = thread_count(threads)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| anyhow::anyhow!("starting {n} worker threads: {e}"))?
        .install(f)
}

/// `--threads` as a rayon pool size: at least 1 if given, else 0 (rayon's default, one a
/// core).
pub fn thread_count(threads: Option<usize>) -> Result<usize> {
    match threads {
        Some(0) => Err(super::InputError("--threads must be at least 1".into()).into()),
        n => Ok(n.unwrap_or(0)),
    }
}

pub fn run(a: DemArgs) -> Result<()> {
    in_pool(a.run.threads, || run_in_pool(a))
}

fn run_in_pool(a: DemArgs) -> Result<()> {
    let a = a.run;
    let scene = DemScene::load(&a.scene, &a.sets)?;
    let base = a.scene.parent().unwrap_or(Path::new("."));
    // The plan (the grain built, the contacts checked against the pressure) before any
    // output: a scene that cannot work leaves nothing behind.
    let plan = scene.packing_plan(base)?;
    let (mut series, mut recorder) = a.open_outputs()?;
    let started = Instant::now();
    let interval = scene.loading.output_interval_steps;
    let rerun_interval = scene.loading.rerun_interval_steps;

    // Compaction, logged like the rest.
    let bar = progress(0, "compaction");
    let mut failure: Option<anyhow::Error> = None;
    let mut count = 0u64;
    let world = plan.prepare(None, |w: &World| {
        count += 1;
        bar.tick();
        if count.is_multiple_of(interval) {
            let m = w.measure();
            if let Err(e) = series.row(&m.csv_row("compaction")) {
                failure.get_or_insert(e.into());
            }
            if let Some(r) = recorder
                .as_mut()
                .filter(|_| count.is_multiple_of(rerun_interval))
                && let Err(e) = r.log_rve(w, &m)
            {
                failure.get_or_insert(e);
            }
        }
    });
    bar.finish_and_clear();
    if let Some(e) = failure {
        return Err(e.context("writing the compaction series"));
    }
    let prepared_packing = match world {
        Ok(w) => w,
        Err(e) => {
            a.record_failure(&e);
            return Err(e);
        }
    };
    let preparation = prepared_packing.report;
    let mut world = prepared_packing.world;
    let compaction_steps = world.step;
    let prepared = world.measure();
    series.row(&prepared.csv_row("loading"))?;

    // Loading.
    let l = scene.loading.velocity_gradient();
    let lmax = max_rate(l);
    if lmax * world.dt > MAX_STRAIN_PER_STEP {
        let e = anyhow::Error::from(super::InputError(format!(
            "loading.velocity_gradient_per_s in {}: its largest rate {lmax:.3e} /s strains the \
             cell by {:.3e} per time step ({:.3e} s), above {MAX_STRAIN_PER_STEP:e}: the grains \
             cannot follow; keep it below {:.3e} /s",
            a.scene.display(),
            lmax * world.dt,
            world.dt,
            MAX_STRAIN_PER_STEP / world.dt
        )));
        a.record_failure(&e);
        return Err(e);
    }
    let steps = (scene.loading.strain / lmax / world.dt).ceil();
    if steps.is_nan() || steps > MAX_STEPS {
        let e = anyhow::Error::from(super::InputError(format!(
            "loading.strain and loading.velocity_gradient_per_s in {}: {:e} of strain at \
             {lmax:.3e} /s takes {steps:.3e} time steps of {:.3e} s, more than the {MAX_STEPS:e} \
             allowed; raise the rate or lower the strain",
            a.scene.display(),
            scene.loading.strain,
            world.dt
        )));
        a.record_failure(&e);
        return Err(e);
    }
    let steps = steps as u64;
    world.set_velocity_gradient(l);
    let bar = progress(steps, "loading");
    let load_started = Instant::now();
    let mut outcome = Ok(());
    for s in 1..=steps {
        if let Err(e) = world.step() {
            outcome = Err(e);
            break;
        }
        if s % interval == 0 || s == steps {
            let m = world.measure();
            series.row(&m.csv_row("loading"))?;
            bar.set_position(s);
            if let Some(r) = recorder
                .as_mut()
                .filter(|_| s % rerun_interval == 0 || s == steps)
            {
                r.log_rve(&world, &m)?;
            }
        }
    }
    bar.finish_and_clear();
    let load_wall = load_started.elapsed().as_secs_f64();
    let last = world.measure();
    let loading_steps = world.step - compaction_steps;
    let summary = json!({
        "scene": a.scene,
        "sets": a.sets,
        "seed": scene.packing.seed,
        "grains": world.bodies.len(),
        "shape": world.kinds[0].name,
        "contact_law": scene.contact.law,
        "friction": world.model.friction(),
        "restitution": world.model.restitution(),
        "damping_ratio": world.model.damping_ratio(),
        "dt_s": world.dt,
        "compaction_steps": compaction_steps,
        "loading_steps": loading_steps,
        "velocity_gradient_per_s": scene.loading.velocity_gradient_per_s,
        "prepared": StateRecord::from(&prepared),
        "preparation": preparation,
        "final": StateRecord::from(&last),
        "ledger": {
            "work_j": last.ledger.work_j,
            "stored_change_j": last.kinetic_j + last.elastic_j - last.ledger.stored_start_j,
            "dissipated_j": last.ledger.dissipated_j(),
            "imbalance_j": last.imbalance_j,
            "imbalance_relative_to_work": last.imbalance_j / last.ledger.work_j.abs().max(1e-300),
        },
        "timers_s": world.timers,
        "wall_s": started.elapsed().as_secs_f64(),
        "loading_grain_steps_per_s": (world.bodies.len() as f64 * loading_steps as f64) / load_wall.max(1e-9),
        "threads": rayon::current_num_threads(),
        "error": outcome.as_ref().err().map(|e| e.to_string()),
        "units": "SI; stress tension positive (p, q and principal values compression positive)",
    });
    let summary_path = a.out.join("summary.json");
    write_json(&summary_path, &summary)
        .with_context(|| format!("writing {}", summary_path.display()))?;
    if let Some(r) = &recorder {
        r.finish()?;
    }
    eprintln!(
        "dem: {} grains, {} + {} steps, p {:.4e} Pa, q/p {:.3}, solid fraction {:.4}, Z {:.2}; wrote {}",
        world.bodies.len(),
        compaction_steps,
        loading_steps,
        last.invariants.p_pa,
        last.invariants.q_pa / last.invariants.p_pa.max(1e-300),
        last.solid_fraction,
        last.coordination,
        a.out.display()
    );
    outcome.map_err(anyhow::Error::from)
}
