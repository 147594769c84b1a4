//! `sandhom rve`: one test of the RVE lab (`rve::lab`) — make (or load) the packing, run the
//! loading path, find the peak, critical and dissipation yield points and the elastic moduli —
//! with progress bars and an optional Rerun recording.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use sandhom::dem::World;
use sandhom::rve::Sample;
use sandhom::rve::lab::{Observer, run_test};
use sandhom::rve::protocol::Ending;
use sandhom::rve::yield_point::YieldPoint;
use sandhom::scene::rve::RveScene;
use sandhom::viz::{LabelledPoint, Recorder};

use super::dem::{RUN_FILES, RunArgs, in_pool, progress};

#[derive(Args)]
pub struct RveArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Packing file: loaded if it exists (and was made with the scene's settings), else the
    /// packing is prepared and saved there. Default: OUT/packing.json, always prepared.
    #[arg(long)]
    packing: Option<PathBuf>,
}

/// The terminal's and the recording's view of a test: a spinner while compacting, a bar while
/// loading, the stress path and the grains in the .rrd.
struct Watch<'a> {
    compaction: indicatif::ProgressBar,
    loading: Option<indicatif::ProgressBar>,
    recorder: Option<&'a mut Recorder>,
    rerun_interval_steps: u64,
}

impl Observer for Watch<'_> {
    fn compacting(&mut self, _world: &World) {
        self.compaction.tick();
    }

    fn loading(&mut self, world: &World, s: &Sample, progress: f64) -> Result<()> {
        let bar = self.loading.get_or_insert_with(|| {
            self.compaction.finish_and_clear();
            super::dem::progress(1000, "loading")
        });
        bar.set_position((1000.0 * progress) as u64);
        if let Some(r) = self.recorder.as_deref_mut() {
            r.log_stress_path(&s.m)?;
            if s.m.step.is_multiple_of(self.rerun_interval_steps) {
                r.log_rve(world, &s.m)?;
            }
        }
        Ok(())
    }

    fn yield_points(&mut self, points: &[YieldPoint]) -> Result<()> {
        let Some(r) = self.recorder.as_deref_mut() else {
            return Ok(());
        };
        let labelled: Vec<_> = points
            .iter()
            .map(|p| LabelledPoint {
                label: p.kind.to_string(),
                principal_pa: [p.s1_pa, p.s2_pa, p.s3_pa],
                p_pa: p.p_pa,
                q_pa: p.q_pa,
            })
            .collect();
        r.log_yield_points(&labelled)
    }
}

pub fn run(a: RveArgs) -> Result<()> {
    in_pool(a.run.threads, || run_in_pool(a))
}

fn run_in_pool(a: RveArgs) -> Result<()> {
    let packing = a.packing;
    let a = a.run;
    let scene = RveScene::load(&a.scene, &a.sets)?;
    // The test (its packing plan checked) before the output folder is touched.
    let setup = scene.setup(&a.scene, &a.sets)?;
    match &packing {
        // A packing given is read if it is there: an input, not one of the run's files.
        Some(p) => a.claim_outputs(&RUN_FILES, &[(p.as_path(), "the packing")])?,
        None => {
            let mut files = RUN_FILES.to_vec();
            files.push("packing.json");
            a.claim_outputs(&files, &[])?
        }
    }
    // Without --packing the packing is made anew each run (claim_outputs cleared it).
    let packing_file = packing.unwrap_or_else(|| a.out.join("packing.json"));
    let mut recorder = match &a.rrd {
        Some(path) => {
            Some(Recorder::to_file(path).with_context(|| format!("recording {}", path.display()))?)
        }
        None => None,
    };

    let mut watch = Watch {
        compaction: progress(0, "compaction"),
        loading: None,
        recorder: recorder.as_mut(),
        rerun_interval_steps: scene.test.rerun_interval_steps,
    };
    let ran = run_test(&setup, &packing_file, &a.out, &mut watch);
    watch.compaction.finish_and_clear();
    if let Some(bar) = &watch.loading {
        bar.finish_and_clear();
    }
    let s = match ran {
        Ok(s) => s,
        Err(e) => {
            a.record_failure(&e);
            return Err(e);
        }
    };
    if let Some(r) = &recorder {
        r.finish()?;
    }
    let angle = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let ended = match s.ended_by {
        Ending::MaxStrain => format!("ended at strain {:.3}", s.end_strain),
        Ending::Steady => format!("steady at strain {:.3}", s.end_strain),
        Ending::Cap => format!(
            "not steady by its cap, strain {:.3} (raise test.max_strain, or shear without end: \
             simple_shear_constant_p)",
            s.end_strain
        ),
    };
    eprintln!(
        "rve: {} {} grains, mu {}: peak {:.2} ± {:.2} deg, critical {:.2} ± {:.2} deg, critical \
         solid fraction {:.4} ± {:.4}; {ended}; {:.0} s; wrote {}",
        s.protocol,
        s.grains,
        s.friction,
        angle(s.peak_friction_angle_deg),
        angle(s.peak_friction_angle_standard_error_deg),
        angle(s.critical_friction_angle_deg),
        angle(s.critical_friction_angle_standard_error_deg),
        angle(s.critical_solid_fraction),
        angle(s.critical_solid_fraction_standard_error),
        s.wall_s,
        a.out.display()
    );
    Ok(())
}
