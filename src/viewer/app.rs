//! The viewer window: controls on the left, the plots on the right, the RVE in the middle.
//! [`ViewerApp::show`] draws one frame into any `egui::Ui`, so the same code runs in the
//! eframe window and in headless egui_kittest tests.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use egui::{Color32, RichText};
use egui_plot::{HLine, Legend, Line, Plot, PlotPoints, VLine};

use super::view3d::{self, Camera, Colouring, ViewOptions};
use super::worker::{Command, Frame, LAWS, Phase, Point, SHAPES, Settings, Worker, WorkerOptions};
use crate::rve::protocol::PROTOCOLS;
use crate::scene::rve::RveScene;

/// Frame timing of the window (for the status line and the exit report).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameClock {
    pub frames: u64,
    /// Mean seconds between frames (exponential, about 30 frames).
    pub interval_s: f64,
    /// Mean seconds spent building the 3D view's shapes.
    pub view_s: f64,
    /// Sum of the view times, for the exit report.
    pub view_total_s: f64,
    /// Whole-frame CPU time as eframe reports it (UI, tessellation, painting), summed, and
    /// the frames it covers.
    pub cpu_total_s: f64,
    pub cpu_frames: u64,
    last: Option<Instant>,
    first: Option<Instant>,
}

impl FrameClock {
    fn tick(&mut self, view_s: f64) {
        let now = Instant::now();
        if let Some(last) = self.last {
            let dt = (now - last).as_secs_f64();
            self.interval_s = if self.frames < 2 {
                dt
            } else {
                self.interval_s + (dt - self.interval_s) / 30.0
            };
        }
        self.view_s += (view_s - self.view_s) / 30.0;
        self.view_total_s += view_s;
        self.first.get_or_insert(now);
        self.last = Some(now);
        self.frames += 1;
    }

    /// Add eframe's CPU time of the previous frame.
    pub fn add_cpu(&mut self, seconds: f64) {
        self.cpu_total_s += seconds;
        self.cpu_frames += 1;
    }

    /// Frames per second over the whole session.
    pub fn mean_fps(&self) -> f64 {
        match (self.first, self.last) {
            (Some(a), Some(b)) if self.frames > 1 => {
                (self.frames - 1) as f64 / (b - a).as_secs_f64().max(1e-9)
            }
            _ => 0.0,
        }
    }
}

/// The window's state.
pub struct ViewerApp {
    worker: Worker,
    frame: Arc<Frame>,
    series: Vec<Point>,
    generation: u64,
    /// The controls that apply on reset.
    staged: Settings,
    /// The scene's own grain (offered beside the built-in ones when it is a mesh).
    scene_shape: String,
    /// Live controls (sent as they move).
    friction: f64,
    pressure_kpa: f64,
    inertial_number: f64,
    record_path: String,
    camera: Camera,
    view: ViewOptions,
    sprite: Option<egui::TextureHandle>,
    pub clock: FrameClock,
}

impl ViewerApp {
    /// Start the simulation thread on `scene`; `ctx` is woken by every published frame.
    pub fn new(
        scene: RveScene,
        options: WorkerOptions,
        ctx: &egui::Context,
    ) -> std::io::Result<Self> {
        let staged = Settings::from_scene(&scene);
        let ctx = ctx.clone();
        let worker = Worker::spawn(scene, options, Box::new(move || ctx.request_repaint()))?;
        Ok(Self {
            worker,
            frame: Arc::new(Frame::default()),
            series: Vec::new(),
            generation: 0,
            friction: staged.friction,
            pressure_kpa: staged.pressure_pa / 1e3,
            inertial_number: staged.inertial_number,
            scene_shape: staged.shape.clone(),
            staged,
            record_path: "out/view/session.rrd".into(),
            camera: Camera::default(),
            view: ViewOptions::default(),
            sprite: None,
            clock: FrameClock::default(),
        })
    }

    /// The last frame the window drew from.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// The plot points so far.
    pub fn series(&self) -> &[Point] {
        &self.series
    }

    pub fn worker(&self) -> &Worker {
        &self.worker
    }

    /// Set the path the "Record" button records to.
    pub fn set_record_path(&mut self, path: &std::path::Path) {
        self.record_path = path.display().to_string();
    }

    /// Stop the simulation thread (the window is closing).
    pub fn shutdown(&mut self) {
        self.worker.shutdown();
    }

    /// Draw the whole window into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        self.frame = self.worker.poll(&mut self.series, &mut self.generation);
        egui::Panel::left("controls")
            .resizable(false)
            .exact_size(290.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::Panel::right("plots")
            .resizable(true)
            .default_size(470.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.plots(ui));
            });
        let mut view_s = 0.0;
        let sprite = self
            .sprite
            .get_or_insert_with(|| {
                ui.ctx().load_texture(
                    "sphere",
                    view3d::sphere_sprite(64),
                    egui::TextureOptions::LINEAR,
                )
            })
            .id();
        egui::CentralPanel::default().show(ui, |ui| {
            let t0 = Instant::now();
            view3d::show(ui, &self.frame, &mut self.camera, &self.view, sprite);
            view_s = t0.elapsed().as_secs_f64();
        });
        self.clock.tick(view_s);
        if matches!(self.frame.phase, Phase::Preparing { .. } | Phase::Running) {
            ui.ctx().request_repaint();
        }
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        let f = self.frame.clone();
        ui.heading("sandhom");
        ui.label(RichText::new(phase_text(&f)).strong());
        if let Some(m) = &f.message {
            ui.colored_label(Color32::from_rgb(240, 170, 60), m);
        }
        ui.horizontal(|ui| {
            let running = f.running;
            let can_run = !running && !matches!(f.phase, Phase::Done | Phase::Failed(_));
            if ui
                .add_enabled(can_run, egui::Button::new("Run"))
                .on_disabled_hover_text("the path has ended: Reset to run again")
                .clicked()
            {
                self.worker.send(Command::Run);
            }
            if ui
                .add_enabled(running, egui::Button::new("Pause"))
                .clicked()
            {
                self.worker.send(Command::Pause);
            }
            if ui
                .button("Step")
                .on_hover_text(format!("advance {} steps (one sample)", f.sample_steps))
                .clicked()
            {
                self.worker.send(Command::Step);
            }
            if ui
                .button("Reset")
                .on_hover_text("rebuild the packing with these settings")
                .clicked()
            {
                let mut s = self.staged.clone();
                s.friction = self.friction;
                s.pressure_pa = self.pressure_kpa * 1e3;
                s.inertial_number = self.inertial_number;
                self.worker.send(Command::Reset(s));
            }
        });

        ui.separator();
        ui.label(RichText::new("Loading (live)").strong());
        if ui
            .add(egui::Slider::new(&mut self.friction, 0.0..=1.5).text("friction"))
            .changed()
        {
            self.worker.send(Command::SetFriction(self.friction));
        }
        if ui
            .add(
                egui::Slider::new(&mut self.pressure_kpa, 1.0..=10_000.0)
                    .logarithmic(true)
                    .text("pressure (kPa)"),
            )
            .changed()
        {
            self.worker
                .send(Command::SetPressure(self.pressure_kpa * 1e3));
        }
        if ui
            .add(
                egui::Slider::new(&mut self.inertial_number, 1e-5..=1e-2)
                    .logarithmic(true)
                    .custom_formatter(|v, _| format!("{v:.1e}"))
                    .text("inertial number"),
            )
            .changed()
        {
            self.worker
                .send(Command::SetInertialNumber(self.inertial_number));
        }

        ui.separator();
        ui.label(RichText::new("Packing (on reset)").strong());
        let s = &mut self.staged;
        let mut shapes: Vec<&str> = SHAPES.to_vec();
        if !shapes.contains(&self.scene_shape.as_str()) {
            shapes.push(&self.scene_shape);
        }
        combo(ui, "grain shape", &mut s.shape, &shapes);
        ui.add(
            egui::DragValue::new(&mut s.grains)
                .range(10..=20_000)
                .prefix("grains: "),
        );
        combo(ui, "contact law", &mut s.law, &LAWS);
        combo(ui, "loading path", &mut s.protocol, &PROTOCOLS);
        ui.add(egui::DragValue::new(&mut s.seed).prefix("seed: "));
        if let Some(active) = &f.settings {
            let differs = active.shape != s.shape
                || active.grains != s.grains
                || active.law != s.law
                || active.protocol != s.protocol
                || active.seed != s.seed;
            if differs {
                ui.colored_label(Color32::from_rgb(240, 200, 80), "press Reset to apply");
            }
        }
        ui.label(RichText::new(&f.packing).small());

        ui.separator();
        ui.label(RichText::new("Record").strong());
        ui.horizontal(|ui| {
            let label = ui.label(".rrd");
            ui.text_edit_singleline(&mut self.record_path)
                .labelled_by(label.id);
        });
        ui.horizontal(|ui| {
            if f.recording.is_some() {
                if ui.button("Stop recording").clicked() {
                    self.worker.send(Command::StopRecording);
                }
            } else if ui.button("Record").clicked() {
                self.worker
                    .send(Command::Record(PathBuf::from(&self.record_path)));
            }
            if ui
                .add_enabled(!f.streaming, egui::Button::new("Open in Rerun"))
                .on_hover_text("spawn the Rerun viewer and stream to it")
                .clicked()
            {
                self.worker.send(Command::OpenRerun);
            }
        });
        if let Some(r) = &f.recording {
            ui.colored_label(
                Color32::from_rgb(230, 70, 60),
                format!("recording {} ({} kB)", r.path.display(), r.bytes / 1024),
            );
        }
        if f.streaming {
            ui.label("streaming to Rerun");
        }

        ui.separator();
        ui.label(RichText::new("View").strong());
        ui.checkbox(&mut self.view.contacts, "contact forces");
        egui::ComboBox::from_label("colour")
            .selected_text(self.view.colouring.name())
            .show_ui(ui, |ui| {
                for c in Colouring::ALL {
                    ui.selectable_value(&mut self.view.colouring, c, c.name());
                }
            });
        ui.label(
            RichText::new(format!(
                "{:.0} fps, 3D view {:.1} ms; drag to orbit, scroll to zoom",
                1.0 / self.clock.interval_s.max(1e-6),
                self.clock.view_s * 1e3
            ))
            .small(),
        );

        ui.separator();
        state_text(ui, &f, self.series.len());
    }

    fn plots(&mut self, ui: &mut egui::Ui) {
        let pts = &self.series;
        let h = 190.0;
        let estimate = self.frame.estimate;
        ui.label(RichText::new("stress ratio q/p").strong());
        Plot::new("q_over_p")
            .height(h)
            .x_axis_label("loading strain")
            .legend(Legend::default())
            .show(ui, |p| {
                p.line(Line::new("q/p", xy(pts, |q| (q.strain, q.q_over_p))));
                if let Some(e) = estimate {
                    p.hline(HLine::new("critical q/p", e.critical_q_over_p));
                    p.vline(VLine::new("critical window", e.window_start_strain));
                }
            });
        ui.label(RichText::new("solid fraction").strong());
        Plot::new("solid_fraction")
            .height(h)
            .x_axis_label("loading strain")
            .show(ui, |p| {
                p.line(Line::new(
                    "solid fraction",
                    xy(pts, |q| (q.strain, q.solid_fraction)),
                ));
            });
        ui.label(RichText::new("stress path").strong());
        Plot::new("pq")
            .height(h)
            .x_axis_label("p (kPa)")
            .y_axis_label("q (kPa)")
            .show(ui, |p| {
                p.line(Line::new(
                    "(p, q)",
                    xy(pts, |q| (q.p_pa / 1e3, q.q_pa / 1e3)),
                ));
            });
        ui.label(RichText::new("energy ledger (J)").strong());
        Plot::new("energy")
            .height(h)
            .x_axis_label("time (s)")
            .legend(Legend::default())
            .show(ui, |p| {
                p.line(Line::new("work", xy(pts, |q| (q.time_s, q.work_j))));
                // Stored energy as its change from the start, so that work = stored change +
                // the three dissipations can be read off the plot.
                let e0 = pts.first().map_or(0.0, |q| q.kinetic_j + q.elastic_j);
                p.line(Line::new(
                    "stored change (kinetic + elastic)",
                    xy(pts, |q| (q.time_s, q.kinetic_j + q.elastic_j - e0)),
                ));
                p.line(Line::new(
                    "friction",
                    xy(pts, |q| (q.time_s, q.dissipated_friction_j)),
                ));
                p.line(Line::new(
                    "contact damping",
                    xy(pts, |q| (q.time_s, q.dissipated_damping_j)),
                ));
                p.line(Line::new(
                    "local damping",
                    xy(pts, |q| (q.time_s, q.dissipated_local_j)),
                ));
            });
        ui.label(RichText::new("friction").strong());
        Plot::new("friction")
            .height(100.0)
            .x_axis_label("loading strain")
            .show(ui, |p| {
                p.line(Line::new("mu", xy(pts, |q| (q.strain, q.friction))));
            });
    }
}

fn xy(points: &[Point], f: impl Fn(&Point) -> (f64, f64)) -> PlotPoints<'static> {
    points
        .iter()
        .map(|p| {
            let (x, y) = f(p);
            [x, y]
        })
        .collect()
}

fn combo(ui: &mut egui::Ui, label: &str, value: &mut String, options: &[&str]) {
    egui::ComboBox::from_label(label)
        .selected_text(value.as_str())
        .show_ui(ui, |ui| {
            for o in options {
                ui.selectable_value(value, (*o).to_string(), *o);
            }
        });
}

fn phase_text(f: &Frame) -> String {
    match &f.phase {
        Phase::Preparing { steps } => format!("preparing the packing: {steps} steps"),
        Phase::Ready if f.measurement.is_none() => "starting".into(),
        Phase::Ready => "ready (paused)".into(),
        Phase::Running => "running".into(),
        Phase::Done => "done: the path reached its end".into(),
        Phase::Failed(_) => "failed".into(),
    }
}

fn state_text(ui: &mut egui::Ui, f: &Frame, samples: usize) {
    let Some(m) = &f.measurement else { return };
    let i = &m.invariants;
    let mut lines = vec![
        format!("step {}   t = {:.4} s", m.step, m.time_s),
        format!("{:.0} steps/s", f.steps_per_s),
        format!("loading strain {:.4}", f.strain),
        format!(
            "p = {:.1} kPa   q = {:.1} kPa   q/p = {:.3}",
            i.p_pa / 1e3,
            i.q_pa / 1e3,
            if i.p_pa > 0.0 { i.q_pa / i.p_pa } else { 0.0 }
        ),
        format!(
            "solid fraction {:.4}   Z = {:.2}",
            m.solid_fraction, m.coordination
        ),
        format!("contacts {}   friction {:.3}", m.contacts, f.friction),
        format!(
            "ledger imbalance {:.2e} J of {:.2e} J work",
            m.imbalance_j, m.ledger.work_j
        ),
    ];
    if let Some(e) = &f.estimate {
        lines.push(format!(
            "peak φ {:.1}°, critical φ {:.1}° (φc {:.4}{})",
            e.peak_phi_deg,
            e.critical_phi_deg,
            e.critical_solid_fraction,
            if e.steady { "" } else { ", not steady yet" }
        ));
    }
    lines.push(format!(
        "{samples} samples, one every {} steps",
        f.sample_steps
    ));
    for l in lines {
        ui.label(RichText::new(l).monospace().small());
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.shutdown();
    }
}
