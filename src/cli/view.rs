//! `sandhom view`: the live viewer window (`sandhom::viewer`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::Args;
use sandhom::scene::rve::RveScene;
use sandhom::viewer::WorkerOptions;

use super::dem::thread_count;

#[derive(Args)]
pub struct ViewArgs {
    /// RVE scene to start from (TOML, as `sandhom rve`); default: the built-in
    /// scenes/view_spheres.toml (1000 spheres, triaxial compression).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Override a scene value (as `sandhom rve --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Folder of saved packings, reused by Reset when the settings allow.
    #[arg(long, default_value = "out/view/packings")]
    packings: PathBuf,
    /// Start recording to this .rrd file at once (the window's Record button does the same).
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Press Run at once: the loading starts as soon as the packing is ready.
    #[arg(long)]
    run: bool,
    /// Press "Open in Rerun" at once: spawn the Rerun viewer and stream the session to it.
    #[arg(long)]
    rerun: bool,
    /// Close the window after this many seconds (scripted screenshots, frame-rate runs).
    #[arg(long, value_name = "SECONDS")]
    exit_after: Option<f64>,
    /// Worker threads of the simulation (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// The built-in scene.
const VIEW_SCENE: &str = include_str!("../../scenes/view_spheres.toml");

pub fn run(a: ViewArgs) -> Result<()> {
    let threads = thread_count(a.threads)?;
    let (scene, base) = match &a.scene {
        Some(path) => (
            RveScene::load(path, &a.sets)?,
            path.parent().map(PathBuf::from).unwrap_or_default(),
        ),
        None => (
            RveScene::parse(
                std::path::Path::new("scenes/view_spheres.toml (built in)"),
                VIEW_SCENE,
                &a.sets,
            )?,
            PathBuf::from("."),
        ),
    };
    let options = WorkerOptions {
        base,
        packing_cache: a.packings,
        publish_every: Duration::from_millis(30),
        record_at_start: a.rrd,
        run_at_start: a.run,
        rerun_at_start: a.rerun,
        threads,
    };
    let exit_after = match a.exit_after {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => {
            return Err(
                super::InputError(format!("--exit-after must be positive, got {s}")).into(),
            );
        }
        None => None,
    };
    let clock = sandhom::viewer::run(scene, options, exit_after)?;
    eprintln!(
        "sandhom view: {} frames, {:.1} frames/s on average; per frame: {:.2} ms building the 3D \
         view's shapes, {:.1} ms of CPU in all (UI, tessellation, painting)",
        clock.frames,
        clock.mean_fps(),
        1e3 * clock.view_total_s / clock.frames.max(1) as f64,
        1e3 * clock.cpu_total_s / clock.cpu_frames.max(1) as f64
    );
    Ok(())
}
