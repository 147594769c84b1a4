//! The viewer's simulation thread: it owns the [`World`], prepares the packing (compaction
//! stepped between frames, or a saved packing reused), runs the loading path one step at a
//! time ([`Loading`]), applies the controls between steps, records to Rerun on request, and
//! publishes what the window draws. Nothing here knows egui: the window only sends
//! [`Command`]s and reads the latest [`Frame`] and the new plot [`Point`]s, so the UI never
//! waits on the physics (one short lock per frame).
//!
//! Which controls act when:
//! - friction, confining pressure, inertial number: live, from the next step on (the
//!   friction re-caps every stored tangential spring, [`World::set_friction`]; the pressure
//!   and the inertial number retarget the servo and the strain rate, [`Loading`]);
//! - grain shape, number of grains, contact law, seed, loading path: on reset, which rebuilds
//!   the packing, or loads the one saved earlier with the same settings from the packing
//!   cache ([`PackingPlan::cache_file`]: the one packing key of `rve::packing`, the
//!   provenance checked again on load). The packing plan, the compactor, the loading path and
//!   the yield points are the lab's own (`rve`), the same code `sandhom rve` runs.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use glam::{DMat3, DQuat, DVec3};

use crate::dem::{GrainKind, Measurement, World};
use crate::rve::packing::PackingPlan;
use crate::rve::prepare::Compactor;
use crate::rve::protocol::{Loading, PROTOCOLS, Progress, Sample};
use crate::rve::yield_point::{friction_angle_deg, yield_points};
use crate::scene::rve::RveScene;
use crate::viz::{Recorder, TouchingPair, touching_pairs};

/// Built-in grain shapes the viewer offers.
pub const SHAPES: [&str; 4] = ["sphere", "hexapod", "dolos", "dodecafang"];
/// Contact laws (scene names).
pub const LAWS: [&str; 2] = ["linear", "hertz"];

/// The controls of the window.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// One of [`SHAPES`] or the scene's mesh path.
    pub shape: String,
    pub grains: usize,
    /// One of [`LAWS`].
    pub law: String,
    pub friction: f64,
    /// Confining pressure, Pa.
    pub pressure_pa: f64,
    pub inertial_number: f64,
    /// One of [`PROTOCOLS`].
    pub protocol: String,
    pub seed: u64,
}

impl Settings {
    /// The settings a scene describes.
    pub fn from_scene(scene: &RveScene) -> Self {
        Self {
            shape: scene.grain.shape.clone(),
            grains: scene.packing.grains,
            law: scene.contact.law.clone(),
            friction: scene.contact.friction,
            pressure_pa: scene.packing.pressure_pa,
            inertial_number: scene.test.inertial_number,
            protocol: scene.test.protocol.clone(),
            seed: scene.packing.seed,
        }
    }

    /// `scene` with these settings. A rod grain is inserted at solid fraction 0.08 unless
    /// the scene's own grain is one (its arms would not fit at a sphere's 0.3).
    pub fn apply(&self, scene: &RveScene) -> Result<RveScene, String> {
        if !PROTOCOLS.contains(&self.protocol.as_str()) {
            return Err(format!("unknown loading path {:?}", self.protocol));
        }
        if self.grains < 2 {
            return Err("at least 2 grains".into());
        }
        if !(self.pressure_pa > 0.0 && self.inertial_number > 0.0 && self.friction >= 0.0) {
            return Err("pressure and inertial number must be positive, friction >= 0".into());
        }
        let mut s = scene.clone();
        let was_sphere = s.grain.shape == "sphere";
        let is_sphere = self.shape == "sphere";
        if was_sphere != is_sphere {
            s.packing.initial_solid_fraction = if is_sphere {
                0.3
            } else {
                crate::scene::ROD_INSERTION_FRACTION
            };
        }
        s.grain.shape = self.shape.clone();
        s.packing.grains = self.grains;
        s.packing.seed = self.seed;
        s.packing.pressure_pa = self.pressure_pa;
        s.contact.law = self.law.clone();
        s.contact.friction = self.friction;
        s.test.inertial_number = self.inertial_number;
        s.test.protocol = self.protocol.clone();
        Ok(s)
    }
}

/// What the window asks of the simulation.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Run,
    Pause,
    /// Advance one sample interval (the scene's `test.sample_steps`).
    Step,
    /// Rebuild with these settings.
    Reset(Settings),
    SetFriction(f64),
    SetPressure(f64),
    SetInertialNumber(f64),
    /// Start recording to this `.rrd` file (replacing a recording under way).
    Record(PathBuf),
    StopRecording,
    /// Spawn the Rerun viewer and stream to it.
    OpenRerun,
    Quit,
}

/// Where the simulation is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Compacting the packing (steps so far).
    Preparing {
        steps: u64,
    },
    /// Ready to load (paused).
    Ready,
    Running,
    /// The loading path reached its end.
    Done,
    Failed(String),
}

/// One grain as drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainState {
    pub kind: u32,
    pub position_m: DVec3,
    pub orientation: DQuat,
    /// Fluctuating speed |v'|, m/s.
    pub speed_ms: f64,
    /// Touching neighbours.
    pub contacts: u16,
}

/// The current estimate of peak and critical state from the samples so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub peak_phi_deg: f64,
    pub critical_phi_deg: f64,
    pub critical_q_over_p: f64,
    pub critical_solid_fraction: f64,
    /// Whether the critical window shows no trend beyond its spread.
    pub steady: bool,
    /// Loading strain where the critical window starts.
    pub window_start_strain: f64,
}

/// A recording under way.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingStatus {
    pub path: PathBuf,
    pub bytes: u64,
}

/// Everything the window draws of one moment.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Bumped by every reset (the plots start over).
    pub generation: u64,
    pub phase: Phase,
    /// Run is on (the loading goes on by itself once the packing is ready).
    pub running: bool,
    pub kinds: Arc<Vec<GrainKind>>,
    pub grains: Vec<GrainState>,
    /// The touching pairs, centre to centre.
    pub contacts: Vec<TouchingPair>,
    pub cell_h: DMat3,
    pub measurement: Option<Measurement>,
    /// The path's loading strain.
    pub strain: f64,
    /// The friction the contacts have now.
    pub friction: f64,
    pub pressure_pa: f64,
    pub inertial_number: f64,
    /// The settings of the last reset.
    pub settings: Option<Settings>,
    pub sample_steps: u64,
    pub estimate: Option<Estimate>,
    pub recording: Option<RecordingStatus>,
    pub streaming: bool,
    /// Where the packing came from.
    pub packing: String,
    /// The last error or notice.
    pub message: Option<String>,
    /// Simulation steps per second of wall time, recent.
    pub steps_per_s: f64,
}

impl Default for Frame {
    fn default() -> Self {
        Self {
            generation: 0,
            phase: Phase::Ready,
            running: false,
            kinds: Arc::new(Vec::new()),
            grains: Vec::new(),
            contacts: Vec::new(),
            cell_h: DMat3::IDENTITY,
            measurement: None,
            strain: 0.0,
            friction: 0.0,
            pressure_pa: 0.0,
            inertial_number: 0.0,
            settings: None,
            sample_steps: 1,
            estimate: None,
            recording: None,
            streaming: false,
            packing: String::new(),
            message: None,
            steps_per_s: 0.0,
        }
    }
}

/// One sample for the plots.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub step: u64,
    pub time_s: f64,
    /// The path's loading strain.
    pub strain: f64,
    pub p_pa: f64,
    pub q_pa: f64,
    pub q_over_p: f64,
    pub solid_fraction: f64,
    pub coordination: f64,
    /// The contact friction at this sample.
    pub friction: f64,
    pub work_j: f64,
    pub kinetic_j: f64,
    pub elastic_j: f64,
    pub dissipated_friction_j: f64,
    pub dissipated_damping_j: f64,
    pub dissipated_local_j: f64,
}

impl Point {
    fn new(s: &Sample, friction: f64) -> Self {
        let m = &s.m;
        let i = &m.invariants;
        Self {
            step: m.step,
            time_s: m.time_s,
            strain: s.strain,
            p_pa: i.p_pa,
            q_pa: i.q_pa,
            q_over_p: if i.p_pa > 0.0 { i.q_pa / i.p_pa } else { 0.0 },
            solid_fraction: m.solid_fraction,
            coordination: m.coordination,
            friction,
            work_j: m.ledger.work_j,
            kinetic_j: m.kinetic_j,
            elastic_j: m.elastic_j,
            dissipated_friction_j: m.ledger.dissipated_friction_j,
            dissipated_damping_j: m.ledger.dissipated_damping_j,
            dissipated_local_j: m.ledger.dissipated_local_j,
        }
    }
}

/// What the worker shares with the window.
struct Shared {
    frame: Arc<Frame>,
    /// Plot points of the current generation.
    series: Vec<Point>,
}

/// How the worker runs.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// Mesh paths in the scene are relative to this.
    pub base: PathBuf,
    /// Saved packings (one file per setting that shapes a packing).
    pub packing_cache: PathBuf,
    /// Least wall time between published frames.
    pub publish_every: Duration,
    /// Start recording to this `.rrd` at once.
    pub record_at_start: Option<PathBuf>,
    /// Press Run at once (the loading starts when the packing is ready).
    pub run_at_start: bool,
    /// Press "Open in Rerun" at once.
    pub rerun_at_start: bool,
    /// Workers of the simulation's rayon pool (0: one a core).
    pub threads: usize,
}

/// The handle the window holds: commands in, frames out. Dropping it stops the thread.
pub struct Worker {
    tx: Sender<Command>,
    shared: Arc<Mutex<Shared>>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Start the thread on `scene` (it resets to `Settings::from_scene` at once); `repaint`
    /// is called after every published frame (the window's wake-up).
    pub fn spawn(
        scene: RveScene,
        options: WorkerOptions,
        repaint: Box<dyn Fn() + Send>,
    ) -> std::io::Result<Self> {
        let (tx, rx) = channel();
        let shared = Arc::new(Mutex::new(Shared {
            frame: Arc::new(Frame::default()),
            series: Vec::new(),
        }));
        let settings = Settings::from_scene(&scene);
        let mut sim = Sim {
            scene,
            options,
            shared: shared.clone(),
            repaint,
            rx,
            state: State::Empty,
            generation: 0,
            running: false,
            pending_steps: 0,
            settings: settings.clone(),
            plan: None,
            packing: String::new(),
            recorders: Recorders::default(),
            kinds: None,
            message: None,
            samples: Vec::new(),
            estimate: None,
            rate: (Instant::now(), 0, 0.0),
            last_publish: Instant::now() - Duration::from_secs(1),
            last_estimate: Instant::now(),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(sim.options.threads)
            .build()
            .map_err(std::io::Error::other)?;
        let handle = std::thread::Builder::new()
            .name("sandhom-sim".into())
            .spawn(move || {
                let body = move || {
                    sim.reset(settings);
                    if let Some(path) = sim.options.record_at_start.clone() {
                        sim.start_recording(path);
                    }
                    sim.running = sim.options.run_at_start;
                    if sim.options.rerun_at_start {
                        sim.apply(Command::OpenRerun);
                    }
                    sim.run();
                };
                // From a worker of the pool, so that the steps' parallel loops start inside
                // it instead of handing their work over and sleeping (`cli::dem::in_pool`).
                pool.install(body)
            })?;
        Ok(Self {
            tx,
            shared,
            handle: Some(handle),
        })
    }

    pub fn send(&self, command: Command) {
        // A closed channel means the thread ended (it says why in the last frame).
        let _ = self.tx.send(command);
    }

    /// The latest frame; appends to `series` the points it has not seen (cleared when the
    /// generation changes; `seen_generation` tracks it).
    pub fn poll(&self, series: &mut Vec<Point>, seen_generation: &mut u64) -> Arc<Frame> {
        let shared = self.shared.lock().expect("viewer state");
        if shared.frame.generation != *seen_generation {
            series.clear();
            *seen_generation = shared.frame.generation;
        }
        if series.len() < shared.series.len() {
            series.extend_from_slice(&shared.series[series.len()..]);
        }
        shared.frame.clone()
    }

    /// Stop the thread and wait for it (a recording under way is flushed and closed).
    pub fn shutdown(&mut self) {
        let _ = self.tx.send(Command::Quit);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }

    /// Whether the thread still runs.
    pub fn is_alive(&self) -> bool {
        self.handle.as_ref().is_some_and(|h| !h.is_finished())
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.shutdown();
    }
}

enum State {
    Empty,
    Compacting {
        world: Box<World>,
        compactor: Compactor,
    },
    Loading {
        world: Box<World>,
        loading: Loading,
        steps: u64,
        done: bool,
    },
}

impl State {
    fn world(&self) -> Option<&World> {
        match self {
            State::Empty => None,
            State::Compacting { world, .. } | State::Loading { world, .. } => Some(world),
        }
    }
}

/// The session's Rerun sinks: a recording to a file and a spawned viewer, each optional.
#[derive(Default)]
struct Recorders {
    file: Option<(PathBuf, Recorder)>,
    viewer: Option<Recorder>,
}

impl Recorders {
    /// Log to every sink; the last error, if any.
    fn log(&mut self, mut log: impl FnMut(&mut Recorder) -> anyhow::Result<()>) -> Option<String> {
        let sinks = self.file.iter_mut().map(|(_, r)| r);
        let mut failed = None;
        for rec in sinks.chain(self.viewer.iter_mut()) {
            if let Err(e) = log(rec) {
                failed = Some(format!("Rerun: {e:#}"));
            }
        }
        failed
    }

    fn flush(&mut self) {
        let _ = self.log(|rec| Ok(rec.stream().flush_blocking()?));
    }

    fn close(&mut self) {
        for rec in self
            .file
            .take()
            .map(|(_, r)| r)
            .into_iter()
            .chain(self.viewer.take())
        {
            let _ = rec.finish();
        }
    }
}

struct Sim {
    scene: RveScene,
    options: WorkerOptions,
    shared: Arc<Mutex<Shared>>,
    repaint: Box<dyn Fn() + Send>,
    rx: Receiver<Command>,
    state: State,
    generation: u64,
    running: bool,
    pending_steps: u64,
    settings: Settings,
    plan: Option<PackingPlan>,
    packing: String,
    recorders: Recorders,
    /// The grain kinds of this generation, shared by every frame.
    kinds: Option<Arc<Vec<GrainKind>>>,
    message: Option<String>,
    samples: Vec<Sample>,
    estimate: Option<Estimate>,
    /// (since, steps then, steps per second).
    rate: (Instant, u64, f64),
    last_publish: Instant,
    last_estimate: Instant,
}

impl Sim {
    fn run(&mut self) {
        loop {
            let busy = self.busy();
            let command = if busy {
                self.rx.try_recv().ok()
            } else {
                match self.rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(c) => Some(c),
                    Err(RecvTimeoutError::Timeout) => None,
                    Err(RecvTimeoutError::Disconnected) => Some(Command::Quit),
                }
            };
            if let Some(c) = command {
                if c == Command::Quit {
                    self.recorders.close();
                    return;
                }
                self.apply(c);
                continue;
            }
            if busy {
                self.advance(Duration::from_millis(25));
            }
            let due = self.last_publish.elapsed() >= self.options.publish_every;
            if due || !busy {
                self.publish();
            }
        }
    }

    /// Whether there are steps to take now.
    fn busy(&self) -> bool {
        match &self.state {
            State::Empty => false,
            State::Compacting { .. } => true,
            State::Loading { done, .. } => !done && (self.running || self.pending_steps > 0),
        }
    }

    fn apply(&mut self, c: Command) {
        match c {
            Command::Run => self.running = true,
            Command::Pause => {
                self.running = false;
                self.pending_steps = 0;
                self.recorders.flush();
            }
            Command::Step => {
                self.running = false;
                self.pending_steps += self.scene.test.sample_steps;
            }
            Command::Reset(s) => self.reset(s),
            Command::SetFriction(mu) => {
                self.settings.friction = mu;
                if let Some(plan) = &mut self.plan {
                    plan.set_friction(mu);
                }
                if let State::Loading { world, .. } = &mut self.state {
                    world.set_friction(mu);
                }
            }
            Command::SetPressure(p) if p > 0.0 => {
                self.settings.pressure_pa = p;
                if let State::Loading { world, loading, .. } = &mut self.state {
                    loading.set_pressure(world, p);
                }
            }
            Command::SetInertialNumber(i) if i > 0.0 => {
                self.settings.inertial_number = i;
                if let State::Loading { world, loading, .. } = &mut self.state {
                    loading.set_inertial_number(world, i);
                }
            }
            Command::SetPressure(_) | Command::SetInertialNumber(_) => {
                self.message = Some("pressure and inertial number must be positive".into());
            }
            Command::Record(path) => self.start_recording(path),
            Command::StopRecording => {
                if let Some((path, rec)) = self.recorders.file.take() {
                    let _ = rec.finish();
                    self.message = Some(format!("recorded {}", path.display()));
                }
            }
            Command::OpenRerun => match Recorder::spawn() {
                Ok(mut rec) => {
                    self.log_all(&mut rec);
                    self.recorders.viewer = Some(rec);
                }
                Err(e) => self.message = Some(format!("cannot open Rerun: {e:#}")),
            },
            Command::Quit => {}
        }
        self.publish();
    }

    fn reset(&mut self, settings: Settings) {
        self.generation += 1;
        self.samples.clear();
        self.estimate = None;
        self.pending_steps = 0;
        self.running = false;
        self.state = State::Empty;
        self.kinds = None;
        self.plan = None;
        self.message = None;
        self.shared.lock().expect("viewer state").series.clear();
        match self.try_reset(&settings) {
            Ok(()) => {}
            Err(e) => {
                self.message = Some(format!("{e:#}"));
            }
        }
        self.settings = settings;
        self.publish();
    }

    fn try_reset(&mut self, settings: &Settings) -> anyhow::Result<()> {
        let scene = settings.apply(&self.scene).map_err(anyhow::Error::msg)?;
        let plan = scene.packing_plan(&self.options.base)?;
        let file = plan.cache_file(&self.options.packing_cache);
        self.scene = scene;
        if file.exists() {
            match plan.load(&file) {
                Ok(prepared) => {
                    self.packing = format!("loaded {}", file.display());
                    self.plan = Some(plan);
                    self.start_loading(Box::new(prepared.world));
                    return Ok(());
                }
                Err(e) => self.message = Some(format!("not reusing {}: {e:#}", file.display())),
            }
        }
        let (world, compaction) = plan.start()?;
        let compactor = Compactor::new(compaction, &world);
        self.packing = format!(
            "compacting {} grains to {:.0} kPa",
            world.bodies.len(),
            self.scene.packing.pressure_pa / 1e3
        );
        self.plan = Some(plan);
        self.state = State::Compacting {
            world: Box::new(world),
            compactor,
        };
        Ok(())
    }

    fn start_loading(&mut self, world: Box<World>) {
        let test = self.scene.test.test(self.scene.packing.pressure_pa);
        let mut loading = Loading::new(&test, &world);
        if self.settings.pressure_pa != loading.pressure_pa {
            loading.set_pressure(&world, self.settings.pressure_pa);
        }
        let first = loading.sample(&world);
        self.state = State::Loading {
            world,
            loading,
            steps: 0,
            done: false,
        };
        self.push_sample(first);
    }

    /// Take steps for about `budget` of wall time.
    fn advance(&mut self, budget: Duration) {
        let t0 = Instant::now();
        let sample_steps = self.scene.test.sample_steps;
        let mut taken = 0u64;
        while t0.elapsed() < budget && self.busy() {
            match &mut self.state {
                State::Empty => return,
                State::Compacting { world, compactor } => match compactor.step(world) {
                    Ok(None) => taken += 1,
                    Ok(Some(report)) => {
                        let plan = self.plan.as_ref().expect("a plan while compacting");
                        let file = plan.cache_file(&self.options.packing_cache);
                        let prepared = match plan.finish(world, report, Some(&file)) {
                            Ok(p) => {
                                self.packing = format!(
                                    "compacted in {} steps, saved {}",
                                    compactor.steps,
                                    file.display()
                                );
                                p
                            }
                            Err(e) => {
                                self.message = Some(format!("{e:#}"));
                                match plan.finish(world, report, None) {
                                    Ok(p) => p,
                                    Err(e) => return self.fail(e),
                                }
                            }
                        };
                        self.start_loading(Box::new(prepared.world));
                    }
                    Err(e) => return self.fail(e.into()),
                },
                State::Loading {
                    world,
                    loading,
                    steps,
                    done,
                } => match loading.step(world) {
                    Ok(Progress::Running) => {
                        *steps += 1;
                        taken += 1;
                        self.pending_steps = self.pending_steps.saturating_sub(1);
                        if steps.is_multiple_of(sample_steps) {
                            let s = loading.sample(world);
                            self.push_sample(s);
                        }
                    }
                    Ok(Progress::Done) => {
                        *done = true;
                        self.running = false;
                        self.pending_steps = 0;
                        let s = loading.sample(world);
                        self.push_sample(s);
                        self.recorders.flush();
                    }
                    Err(e) => return self.fail(e.into()),
                },
            }
        }
        let (since, count, rate) = &mut self.rate;
        *count += taken;
        let dt = since.elapsed().as_secs_f64();
        if dt > 0.5 {
            *rate = *count as f64 / dt;
            *since = Instant::now();
            *count = 0;
        }
    }

    fn fail(&mut self, e: anyhow::Error) {
        // Also on the terminal: the window may be hidden.
        eprintln!("sandhom view: the simulation stopped: {e:#}");
        self.message = Some(format!("{e:#}"));
        self.running = false;
        self.pending_steps = 0;
        self.state = State::Empty;
        self.recorders.flush();
    }

    fn push_sample(&mut self, s: Sample) {
        let friction = self
            .state
            .world()
            .map_or(self.settings.friction, |w| w.model.friction());
        let point = Point::new(&s, friction);
        self.shared.lock().expect("viewer state").series.push(point);
        // Recordings get every sample.
        if let Some(world) = self.state.world()
            && let Some(e) = self.recorders.log(|rec| log_sample(rec, world, &s))
        {
            self.message = Some(e);
        }
        self.samples.push(s);
        if self.last_estimate.elapsed() > Duration::from_millis(500) {
            self.update_estimate();
        }
    }

    fn update_estimate(&mut self) {
        self.last_estimate = Instant::now();
        let shears = self.scene.test.path().is_some_and(|p| p.shears());
        if !shears {
            self.estimate = None;
            return;
        }
        let (points, window) = yield_points(
            &self.samples,
            self.scene.test.dissipation_threshold,
            self.scene.test.steady_window,
        );
        let find = |k: &str| points.iter().find(|p| p.kind == k);
        self.estimate = match (find("peak"), find("critical"), window) {
            (Some(peak), Some(crit), Some(w)) => Some(Estimate {
                peak_phi_deg: friction_angle_deg(peak.s1_pa, peak.s3_pa),
                critical_phi_deg: friction_angle_deg(crit.s1_pa, crit.s3_pa),
                critical_q_over_p: crit.q_pa / crit.p_pa,
                critical_solid_fraction: crit.solid_fraction,
                steady: w.steady,
                window_start_strain: self.samples[w.first_sample].strain,
            }),
            _ => None,
        };
        if let Some(e) = self.estimate
            && let Some(err) = self.recorders.log(|rec| {
                rec.log_scalar("estimate/peak_phi_deg", e.peak_phi_deg)?;
                rec.log_scalar("estimate/critical_phi_deg", e.critical_phi_deg)
            })
        {
            self.message = Some(err);
        }
    }

    fn start_recording(&mut self, path: PathBuf) {
        if let Some((_, old)) = self.recorders.file.take() {
            let _ = old.finish();
        }
        match Recorder::to_file(&path) {
            Ok(mut rec) => {
                self.log_all(&mut rec);
                let _ = rec.stream().flush_blocking();
                self.recorders.file = Some((path, rec));
            }
            Err(e) => self.message = Some(format!("cannot record to {}: {e:#}", path.display())),
        }
    }

    /// Bring a new recording up to now: the samples so far and the current grains.
    fn log_all(&mut self, rec: &mut Recorder) {
        let Some(world) = self.state.world() else {
            return;
        };
        let mut result = Ok(());
        for s in &self.samples {
            result = result.and(rec.log_stress_path(&s.m));
        }
        let m = world.measure();
        result = result.and(rec.log_rve(world, &m));
        if let Err(e) = result {
            self.message = Some(format!("Rerun: {e:#}"));
        }
    }

    fn publish(&mut self) {
        self.last_publish = Instant::now();
        if self.samples.len() > 1 && self.estimate.is_none() {
            self.update_estimate();
        }
        let mut frame = Frame {
            generation: self.generation,
            running: self.running,
            friction: self.settings.friction,
            pressure_pa: self.settings.pressure_pa,
            inertial_number: self.settings.inertial_number,
            settings: Some(self.settings.clone()),
            sample_steps: self.scene.test.sample_steps,
            estimate: self.estimate,
            recording: self
                .recorders
                .file
                .as_ref()
                .map(|(path, _)| RecordingStatus {
                    path: path.clone(),
                    bytes: std::fs::metadata(path).map_or(0, |m| m.len()),
                }),
            streaming: self.recorders.viewer.is_some(),
            packing: self.packing.clone(),
            message: self.message.clone(),
            steps_per_s: self.rate.2,
            ..Frame::default()
        };
        frame.phase = match &self.state {
            State::Empty => match &self.message {
                Some(m) => Phase::Failed(m.clone()),
                None => Phase::Ready,
            },
            State::Compacting { compactor, .. } => Phase::Preparing {
                steps: compactor.steps,
            },
            State::Loading { done: true, .. } => Phase::Done,
            State::Loading { .. } if self.running || self.pending_steps > 0 => Phase::Running,
            State::Loading { .. } => Phase::Ready,
        };
        if let State::Loading { loading, world, .. } = &self.state {
            frame.strain = loading.loading_strain(world);
            frame.friction = world.model.friction();
        }
        if let Some(world) = self.state.world() {
            // Kinds do not change within a generation: copied once, then shared.
            frame.kinds = self
                .kinds
                .get_or_insert_with(|| Arc::new(world.kinds.clone()))
                .clone();
            fill_world(&mut frame, world);
        }
        let previous = {
            let mut shared = self.shared.lock().expect("viewer state");
            std::mem::replace(&mut shared.frame, Arc::new(frame))
        };
        drop(previous);
        (self.repaint)();
    }
}

/// The grains, contacts, cell and measurement of `world` into `frame`.
fn fill_world(frame: &mut Frame, world: &World) {
    let mut contacts = vec![0u16; world.bodies.len()];
    frame.contacts.clear();
    for c in touching_pairs(world) {
        contacts[c.i] += 1;
        contacts[c.j] += 1;
        frame.contacts.push(c);
    }
    frame.grains = world
        .bodies
        .iter()
        .zip(&contacts)
        .map(|(b, &c)| GrainState {
            kind: b.kind,
            position_m: b.position_m,
            orientation: b.orientation,
            speed_ms: b.velocity_ms.length(),
            contacts: c,
        })
        .collect();
    frame.cell_h = world.cell.h();
    frame.measurement = Some(world.measure());
}

/// One sample into a recording: the grains, cell, contacts, stress, scalars and the stress
/// path (`crate::viz` paths), plus the loading strain as `rve/scalars/strain`.
fn log_sample(rec: &mut Recorder, world: &World, s: &Sample) -> anyhow::Result<()> {
    rec.log_rve(world, &s.m)?;
    rec.log_stress_path(&s.m)?;
    rec.log_scalar("strain", s.strain)?;
    rec.log_scalar("friction", world.model.friction())
}
