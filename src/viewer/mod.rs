//! The live viewer (`sandhom view`, feature "viewer"; docs/DESIGN.md, layout): an eframe/egui
//! window that runs one RVE test live — the grains shearing in a 3D view, the stress ratio,
//! solid fraction, stress path and energy ledger plotted as they come, friction, pressure and
//! inertial number on sliders that act from the next step on — and records the session to
//! Rerun (an `.rrd` file, or a spawned Rerun viewer) under the entity paths of
//! [`crate::viz`], on the timelines `step` and `sim_time`.
//!
//! - [`worker`]: the simulation thread (owns the world, never waits for the window);
//! - [`app`]: the window (controls, plots; one `show(ui)` for eframe and for tests);
//! - [`view3d`]: the RVE drawn with egui's painter.

pub mod app;
pub mod view3d;
pub mod worker;

pub use app::ViewerApp;
pub use worker::{Command, Frame, Phase, Point, Settings, Worker, WorkerOptions};

use crate::scene::rve::RveScene;

/// Open the window on `scene` and block until it closes. Returns the frame clock of the
/// session (frames, mean frame rate, 3D view time).
/// `exit_after` closes the window after that long (scripted screenshots, frame-rate runs).
pub fn run(
    scene: RveScene,
    options: WorkerOptions,
    exit_after: Option<std::time::Duration>,
) -> anyhow::Result<app::FrameClock> {
    let clock = std::sync::Arc::new(std::sync::Mutex::new(app::FrameClock::default()));
    let out = clock.clone();
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("sandhom — live RVE")
            .with_inner_size([1500.0, 920.0]),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    eframe::run_native(
        "sandhom",
        native,
        Box::new(move |cc| {
            let app = ViewerApp::new(scene, options, &cc.egui_ctx)?;
            let deadline = exit_after.map(|d| std::time::Instant::now() + d);
            Ok(Box::new(Reporting {
                app,
                clock: out,
                deadline,
            }))
        }),
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "cannot open the viewer window: {e} (a desktop session is needed: DISPLAY or \
             WAYLAND_DISPLAY; headless, run it under Xvfb: xvfb-run sandhom view)"
        )
    })?;
    let c = *clock.lock().expect("clock");
    Ok(c)
}

/// The app, handing its frame clock out when the window closes.
struct Reporting {
    app: ViewerApp,
    clock: std::sync::Arc<std::sync::Mutex<app::FrameClock>>,
    deadline: Option<std::time::Instant>,
}

impl eframe::App for Reporting {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        if let Some(cpu) = frame.info().cpu_usage {
            self.app.clock.add_cpu(cpu as f64);
        }
        eframe::App::ui(&mut self.app, ui, frame);
    }

    // The deadline is checked here: eframe calls `logic` even while the window is hidden
    // (covered by another one), when it runs no `ui` pass.
    fn logic(&mut self, ctx: &egui::Context, _frame: &mut eframe::Frame) {
        if let Some(d) = self.deadline {
            let now = std::time::Instant::now();
            if now >= d {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            } else {
                ctx.request_repaint_after(d - now);
            }
        }
    }

    fn on_exit(&mut self, gl: Option<&eframe::glow::Context>) {
        *self.clock.lock().expect("clock") = self.app.clock;
        eframe::App::on_exit(&mut self.app, gl);
    }
}
