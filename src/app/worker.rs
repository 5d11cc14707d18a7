//! The solver's own thread: it owns the [`Run`], steps it when the plugin's
//! pacing asks, runs queued jobs between two steps, and after every step
//! publishes a [`Frame`] (what drawing and the panel need) and the new probe
//! rows. The frame side ([`RunHandle`]) never waits on a step: it swaps in
//! the latest frame under a lock held for a pointer swap.
//!
//! No Bevy here; the plugin wraps a [`RunHandle`] in its `SimRun` resource.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::case::CaseFile;
use crate::mps::probes::ProbeKind;
use crate::mps::{LiveSettings, Particles, RigidBody, StepStats};
use crate::run::{PpeSummary, ProbeHistory, RetrySummary, Run};
use crate::validation;

/// The run's state after a step, as drawn: a copy, so the frame never
/// touches the solver's arrays.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Counts every publication (steps, rebuilds, failures).
    pub serial: u64,
    /// Which run (0 for the first, +1 per rebuild).
    pub generation: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Steps done.
    pub steps: u64,
    /// Every particle.
    pub particles: Particles,
    /// The wedge, if any.
    pub body: Option<RigidBody>,
    /// Where each pressure probe reads, m, in the order of its `[Pa]`
    /// column (the order the panel's plot colours them in); `None` for a
    /// figure of the whole field.
    pub pressure_probes: Vec<Option<glam::DVec2>>,
    /// Particle spacing, m.
    pub l0: f64,
    /// Number density of the full lattice, n0.
    pub n0: f64,
    /// Still-water level of the case, m (the hydrostatic reference of
    /// the dynamic-pressure colouring).
    pub water_level: f64,
    /// `ρ g`, N/m³.
    pub weight_density: f64,
    /// `ρ`, kg/m³.
    pub density: f64,
    /// The wedge's downward speed at the still-water level, m/s, once it
    /// got there (the pressure scale `½ρV²` of the panel's probe figures).
    pub impact_velocity: Option<f64>,
    /// The last step's statistics.
    pub last: Option<StepStats>,
    /// The live settings in force.
    pub live: LiveSettings,
    /// Fluid particles removed for leaving the tank.
    pub removed_fluid: usize,
    /// Steps redone with a smaller Δt.
    pub retries: RetrySummary,
    /// Pressure-solve statistics.
    pub ppe: PpeSummary,
    /// Folder VTK snapshots go to.
    pub vtk_dir: Option<PathBuf>,
    /// VTK files written.
    pub vtk_files: usize,
    /// Wall time spent stepping.
    pub stepping_time: Duration,
    /// Solver threads.
    pub threads: usize,
    /// The case's end time is reached.
    pub finished: bool,
}

impl Frame {
    /// The state of `run` now.
    pub fn of(run: &Run) -> Frame {
        let sim = run.sim();
        Frame {
            serial: 0,
            generation: 0,
            time: sim.time(),
            steps: sim.steps(),
            particles: sim.particles().clone(),
            body: sim.body().cloned(),
            pressure_probes: pressure_probe_points(run),
            l0: sim.l0(),
            n0: sim.constants().number_density.n0,
            water_level: run.water_level(),
            weight_density: sim.fluid().density * sim.fluid().gravity.length(),
            density: sim.fluid().density,
            impact_velocity: run.impact_velocity(),
            last: run.last_stats().copied(),
            live: sim.live_settings(),
            removed_fluid: sim.removed_fluid(),
            retries: run.retry_summary().clone(),
            ppe: run.ppe_summary().clone(),
            vtk_dir: run.vtk_dir().map(PathBuf::from),
            vtk_files: run.vtk_files(),
            stepping_time: run.stepping_time(),
            threads: sim.threads(),
            finished: run.finished(),
        }
    }

    /// Overwrites `self` with the state of `run`, reusing the particle arrays.
    fn capture(&mut self, run: &Run, serial: u64, generation: u64) {
        let sim = run.sim();
        let (p, q) = (sim.particles(), &mut self.particles);
        q.kind.clone_from(&p.kind);
        q.position.clone_from(&p.position);
        q.velocity.clone_from(&p.velocity);
        q.pressure.clone_from(&p.pressure);
        q.solved_pressure.clone_from(&p.solved_pressure);
        q.number_density.clone_from(&p.number_density);
        q.condition.clone_from(&p.condition);
        self.body.clone_from(&sim.body().cloned());
        self.pressure_probes = pressure_probe_points(run);
        self.serial = serial;
        self.generation = generation;
        self.time = sim.time();
        self.steps = sim.steps();
        self.l0 = sim.l0();
        self.n0 = sim.constants().number_density.n0;
        // A rebuild may bring another case's water.
        self.water_level = run.water_level();
        self.weight_density = sim.fluid().density * sim.fluid().gravity.length();
        self.density = sim.fluid().density;
        self.impact_velocity = run.impact_velocity();
        self.last = run.last_stats().copied();
        self.live = sim.live_settings();
        self.removed_fluid = sim.removed_fluid();
        self.retries.clone_from(run.retry_summary());
        self.ppe.clone_from(run.ppe_summary());
        self.vtk_dir = run.vtk_dir().map(PathBuf::from);
        self.vtk_files = run.vtk_files();
        self.stepping_time = run.stepping_time();
        self.threads = sim.threads();
        self.finished = run.finished();
    }
}

/// Where each of `run`'s pressure probes reads now, in the order of their
/// `[Pa]` columns: a fixed point, a point on the wedge's face (none while
/// there is no wedge), or `None` for a figure of the whole field.
fn pressure_probe_points(run: &Run) -> Vec<Option<glam::DVec2>> {
    let body = run.sim().body();
    run.probes()
        .iter()
        .filter_map(|p| match p.kind {
            ProbeKind::Pressure { position } => Some(Some(position)),
            ProbeKind::BodyPressure { distance } => {
                Some(body.map(|b| b.right_face_point(distance)))
            }
            ProbeKind::HydrostaticDeviation { .. } => Some(None),
            ProbeKind::SurgeFront { .. }
            | ProbeKind::WaterHeight { .. }
            | ProbeKind::BodyMotion
            | ProbeKind::WettedHalfWidth => None,
        })
        .collect()
}

/// What changes only with a rebuild.
#[derive(Debug)]
pub struct RunInfo {
    /// The case the run came from.
    pub case: CaseFile,
    /// Where it came from.
    pub source: String,
    /// Still-water level, m.
    pub water_level: f64,
    /// The probe history at the rebuild (columns and the t = 0 row).
    history: ProbeHistory,
    /// Wagner's pressure at each face probe, `(history column, [t, Pa])`,
    /// for a wedge entering at constant speed; empty otherwise.
    pub wagner: Vec<(usize, Vec<[f64; 2]>)>,
    /// The vertical force of Wagner's theory and of the modified
    /// Logvinovich model, `(name, [t, N/m])` from contact to the chine, for
    /// the same entries; empty otherwise.
    pub force_theory: Vec<(&'static str, Vec<[f64; 2]>)>,
    /// History columns of the case's length probes (surge fronts, water
    /// levels), not the wedge's own state.
    pub length_columns: Vec<usize>,
}

impl RunInfo {
    fn of(run: &Run) -> RunInfo {
        RunInfo {
            case: run.case().clone(),
            source: run.source().to_string(),
            water_level: run.water_level(),
            history: run.history().clone(),
            wagner: wagner_curves(run),
            force_theory: force_theory(run),
            length_columns: length_columns(run),
        }
    }
}

/// The history columns (after `t[s]`, each probe's in order) of `run`'s
/// surge-front and water-height probes.
fn length_columns(run: &Run) -> Vec<usize> {
    let mut column = 1;
    let mut out = Vec::new();
    for p in run.probes() {
        let n = p.columns().len();
        if matches!(
            p.kind,
            ProbeKind::SurgeFront { .. } | ProbeKind::WaterHeight { .. }
        ) {
            out.extend(column..column + n);
        }
        column += n;
    }
    out
}

/// Wagner's `F = (π³/4) cot²β ρ V³ t` and the modified Logvinovich model's
/// force ([`validation::logvinovich_force_theory`]) from contact until the
/// wetted half-width reaches the chine or the case ends, for a wedge
/// entering at constant speed (two points each: both grow linearly).
fn force_theory(run: &Run) -> Vec<(&'static str, Vec<[f64; 2]>)> {
    let Some((deadrise, speed, contact, span)) = theory_span(run) else {
        return Vec::new();
    };
    let scale = run.case().fluid.density * speed.powi(3);
    [
        ("Wagner", validation::wagner_force_theory(deadrise)),
        ("MLM", validation::logvinovich_force_theory(deadrise)),
    ]
    .into_iter()
    .map(|(name, coefficient)| {
        (
            name,
            vec![[contact, 0.0], [contact + span, coefficient * scale * span]],
        )
    })
    .collect()
}

/// A constant-speed entry's `(deadrise rad, speed m/s, contact s, span s)`:
/// how long after contact the theories hold, until the wetted half-width
/// reaches the chine or the case ends. None above 45° of deadrise: Wagner's
/// is a small-deadrise theory, indicative at 45° (its jet, `tan²β/2π` of
/// the wetted half-width, is 0.16 of it there and as wide as it at 68°).
fn theory_span(run: &Run) -> Option<(f64, f64, f64, f64)> {
    let case = run.case();
    let (deadrise, speed, contact) = validation::wedge_entry(case).ok()?;
    if deadrise > validation::MAX_THEORY_DEADRISE_DEG.to_radians() + 1e-12 {
        return None;
    }
    let wedge = case.wedge.as_ref()?;
    let chine = 0.5 * wedge.breadth / validation::wagner_width_slope(speed, deadrise);
    let span = chine.min(case.case.end_time - contact);
    (span > 0.0).then_some((deadrise, speed, contact, span))
}

/// Points of Wagner's composite pressure at each face probe, read as the
/// probe reads the face ([`validation::wagner_probe_reading`]), from
/// contact until the wetted half-width reaches the chine (where the theory
/// ends) or the case ends; for a wedge entering at constant speed only
/// (Wagner's solution assumes it). Computed once per run, off the frame.
fn wagner_curves(run: &Run) -> Vec<(usize, Vec<[f64; 2]>)> {
    const POINTS: usize = 400;
    let Some((deadrise, speed, contact, span)) = theory_span(run) else {
        return Vec::new();
    };
    let case = run.case();
    let wedge = case
        .wedge
        .as_ref()
        .expect("a constant-speed entry has a wedge");
    let sim = run.sim();
    let (l0, radius) = (sim.l0(), sim.constants().number_density.radius);
    let history = run.history();
    wedge
        .probe_distances
        .iter()
        .enumerate()
        .filter_map(|(i, &distance)| {
            let column = history.column(&format!("P{}[", i + 1))?;
            let points = (0..=POINTS)
                .map(|k| {
                    let after = span * k as f64 / POINTS as f64;
                    let p = validation::wagner_probe_reading(
                        deadrise,
                        speed,
                        case.fluid.density,
                        l0,
                        radius,
                        distance,
                        after,
                        validation::WAGNER_ROOT_AT_C,
                    );
                    [contact + after, p]
                })
                .collect();
            Some((column, points))
        })
        .collect()
}

type Job = Box<dyn FnOnce(&mut Run) + Send>;

enum Task {
    /// Runs on the run between two steps.
    Apply(Job),
    /// Replaces the run with a new one of this case.
    Rebuild {
        case: Box<CaseFile>,
        source: String,
        unpause: bool,
    },
}

/// State shared by the two sides, under one mutex held only briefly.
struct Shared {
    // Requests, frame side to worker.
    tasks: VecDeque<Task>,
    /// Step while the run's time is below this, s.
    goal: Option<f64>,
    /// Steps to do regardless of the goal.
    single_steps: u32,
    quit: bool,
    // Publications, worker to frame side.
    generation: u64,
    serial: u64,
    /// The run's simulated time after its last step, s.
    time: f64,
    frame: Box<Frame>,
    fresh: bool,
    info: Arc<RunInfo>,
    rows: Vec<Vec<f64>>,
    /// This run's step failure: it steps no more.
    failed: Option<String>,
    finished: bool,
    /// Tasks that failed (a case that does not build), for the status.
    errors: Vec<String>,
    unpause: bool,
    /// The worker thread has ended (only on a panic, or quit).
    dead: bool,
    /// Niceness for the solver's threads (the window's), re-applied after
    /// a rebuild starts a new thread pool.
    nice: Option<i32>,
    /// `None`: a frame after every step (the window draws the latest).
    /// `Some(d)`: at most one per `d` of wall time while the run steps on,
    /// and always after the last step before it stops, fails or finishes
    /// (the headless runner, which draws only a progress bar).
    publish_interval: Option<Duration>,
}

impl Shared {
    fn step_wanted(&self) -> bool {
        self.failed.is_none()
            && !self.finished
            && (self.single_steps > 0 || self.goal.is_some_and(|g| self.time < g))
    }
}

struct Sync {
    state: Mutex<Shared>,
    /// Wakes the worker (a task or steps asked for).
    work: Condvar,
    /// Wakes a frame-side waiter (something published).
    progress: Condvar,
}

impl Sync {
    fn lock(&self) -> MutexGuard<'_, Shared> {
        // A panic elsewhere while holding the lock leaves plain data behind.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// What [`RunHandle::refresh`] found.
#[derive(Debug, Default)]
pub struct Refresh {
    /// A new run replaced the old one (its frame and history are in).
    pub rebuilt: bool,
    /// The rebuild asked to unpause (a drop).
    pub unpause: bool,
    /// Tasks that failed since the last refresh.
    pub errors: Vec<String>,
}

/// The frame side of the solver thread: the latest frame, the run's
/// information, a mirror of the probe history, and the requests.
pub struct RunHandle {
    sync: Arc<Sync>,
    thread: Option<JoinHandle<()>>,
    frame: Box<Frame>,
    info: Arc<RunInfo>,
    history: ProbeHistory,
    failed: Option<String>,
    /// The generation and publication serial seen at the last refresh.
    generation: u64,
    seen_serial: u64,
}

impl RunHandle {
    /// Starts the solver thread on `run`.
    pub fn new(run: Run) -> RunHandle {
        let frame = Box::new(Frame::of(&run));
        let info = Arc::new(RunInfo::of(&run));
        let shared = Shared {
            tasks: VecDeque::new(),
            goal: None,
            single_steps: 0,
            quit: false,
            generation: 0,
            serial: 0,
            time: frame.time,
            frame: frame.clone(),
            fresh: false,
            info: info.clone(),
            rows: Vec::new(),
            failed: None,
            finished: frame.finished,
            errors: Vec::new(),
            unpause: false,
            dead: false,
            nice: None,
            publish_interval: None,
        };
        let sync = Arc::new(Sync {
            state: Mutex::new(shared),
            work: Condvar::new(),
            progress: Condvar::new(),
        });
        let worker_sync = sync.clone();
        let spare = frame.clone();
        let thread = std::thread::Builder::new()
            .name("mps-run".into())
            .spawn(move || worker(run, spare, &worker_sync))
            .expect("the solver thread starts");
        RunHandle {
            sync,
            thread: Some(thread),
            history: info.history.clone(),
            frame,
            info,
            failed: None,
            generation: 0,
            seen_serial: 0,
        }
    }

    /// Takes what the worker published since the last call: the latest
    /// frame, new probe rows, a rebuild, failures. Never waits on a step.
    pub fn refresh(&mut self) -> Refresh {
        let mut out = Refresh::default();
        let mut s = self.sync.lock();
        if s.generation != self.generation {
            self.generation = s.generation;
            self.info = s.info.clone();
            self.history = self.info.history.clone();
            out.rebuilt = true;
        }
        out.unpause = std::mem::take(&mut s.unpause);
        if s.fresh {
            std::mem::swap(&mut s.frame, &mut self.frame);
            s.fresh = false;
        }
        self.history.rows.append(&mut s.rows);
        self.seen_serial = s.serial;
        out.errors = std::mem::take(&mut s.errors);
        self.failed.clone_from(&s.failed);
        if s.dead && self.failed.is_none() {
            self.failed = Some("the solver thread stopped".into());
        }
        out
    }

    /// The latest frame.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }
    /// The case of the run drawn.
    pub fn case(&self) -> &CaseFile {
        &self.info.case
    }
    /// Where it came from.
    pub fn source(&self) -> &str {
        &self.info.source
    }
    /// Still-water level, m.
    pub fn water_level(&self) -> f64 {
        self.info.water_level
    }
    /// Wagner's pressure at the face probes, for a constant-speed entry
    /// ([`RunInfo::wagner`]).
    pub fn wagner(&self) -> &[(usize, Vec<[f64; 2]>)] {
        &self.info.wagner
    }
    /// The theories' force for a constant-speed entry ([`RunInfo::force_theory`]).
    pub fn force_theory(&self) -> &[(&'static str, Vec<[f64; 2]>)] {
        &self.info.force_theory
    }
    /// The case's length-probe columns ([`RunInfo::length_columns`]).
    pub fn length_columns(&self) -> &[usize] {
        &self.info.length_columns
    }
    /// Probe rows up to the latest frame.
    pub fn history(&self) -> &ProbeHistory {
        &self.history
    }
    /// The step failure of the run drawn, if it failed.
    pub fn failed(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// Requests on the run drawn; dropped if the worker has rebuilt since
    /// (they were meant for the old run).
    fn request(&self, f: impl FnOnce(&mut Shared)) {
        let mut s = self.sync.lock();
        if s.generation == self.generation {
            f(&mut s);
            self.sync.work.notify_one();
        }
    }

    /// Asks for `simulated` more seconds, the backlog capped at `max_lag`
    /// simulated seconds ahead of the run; true if the cap cut it (the
    /// solver is behind).
    pub fn advance(&self, simulated: f64, max_lag: f64) -> bool {
        let mut behind = false;
        self.request(|s| {
            // A step past the goal is paid back by the next ticks, so the
            // speed holds below one step per tick too.
            let goal = s.goal.unwrap_or(s.time) + simulated;
            behind = goal - s.time > max_lag;
            s.goal = Some(if behind { s.time + max_lag } else { goal });
        });
        behind
    }

    /// Publishes a frame at most once per `interval` of wall time while
    /// the run steps on, and always after the last step before it stops,
    /// fails or finishes; the probe rows of the steps between arrive with
    /// the next frame. For a frame side that draws nothing but progress:
    /// copying a frame for it after each step, and waking it, cost about
    /// 90 µs a step, 13–15 % of a 615-particle run (docs/benchmarks.md).
    pub fn publish_at_most_every(&self, interval: Duration) {
        self.sync.lock().publish_interval = Some(interval);
    }

    /// Steps on without a goal, as fast as the machine allows.
    pub fn run_unpaced(&self) {
        self.request(|s| s.goal = Some(f64::INFINITY));
    }

    /// No more steps after the one in progress.
    pub fn hold(&self) {
        let mut s = self.sync.lock();
        s.goal = None;
    }

    /// One step, even when held.
    pub fn single_step(&self) {
        self.request(|s| s.single_steps += 1);
    }

    /// Rebuilds the run from `case` on the worker; the frame side sees it
    /// at a later [`Self::refresh`] (`rebuilt`), and a failure in `errors`.
    /// The new run does not step before a request made after that refresh.
    pub fn rebuild(&self, case: CaseFile, source: String, unpause: bool) {
        self.push(Task::Rebuild {
            case: Box::new(case),
            source,
            unpause,
        });
    }

    /// Runs the solver's threads (this one and its pool's) at the lower
    /// scheduling priority `nice` (Linux; 0..19), so that a frame that needs
    /// the CPU gets it first and the solver takes what is left.
    pub fn set_nice(&self, nice: i32) {
        self.sync.lock().nice = Some(nice);
        self.apply(move |_| renice_solver_threads(nice));
    }

    /// Runs `f` on the run between two steps (in order with the other jobs
    /// and rebuilds), without waiting.
    pub fn apply(&self, f: impl FnOnce(&mut Run) + Send + 'static) {
        self.push(Task::Apply(Box::new(f)));
    }

    /// As [`Self::apply`], with `f`'s value sent back.
    pub fn apply_with_reply<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Run) -> T + Send + 'static,
    ) -> Receiver<T> {
        let (send, receive) = mpsc::channel();
        self.apply(move |run| {
            let _ = send.send(f(run));
        });
        receive
    }

    /// Runs `f` on the run between two steps and waits for its value
    /// (at most one step): for tests and the end of a headless run, never
    /// for a frame. `None` if the solver thread has ended.
    pub fn query<T: Send + 'static>(
        &self,
        f: impl FnOnce(&mut Run) -> T + Send + 'static,
    ) -> Option<T> {
        let reply = self.apply_with_reply(f);
        loop {
            match reply.recv_timeout(Duration::from_millis(50)) {
                Ok(v) => return Some(v),
                Err(mpsc::RecvTimeoutError::Disconnected) => return None,
                Err(mpsc::RecvTimeoutError::Timeout) if self.sync.lock().dead => return None,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
        }
    }

    /// Waits until the worker publishes past the frame held, or has
    /// nothing to do, or `timeout` passes. For callers with nothing to draw.
    pub fn wait_for_progress(&self, timeout: Duration) {
        let until = Instant::now() + timeout;
        let mut s = self.sync.lock();
        while s.serial == self.seen_serial && !s.dead && (s.step_wanted() || !s.tasks.is_empty()) {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            s = self
                .sync
                .progress
                .wait_timeout(s, left)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    fn push(&self, task: Task) {
        let mut s = self.sync.lock();
        s.tasks.push_back(task);
        self.sync.work.notify_one();
    }
}

impl Drop for RunHandle {
    fn drop(&mut self) {
        self.sync.lock().quit = true;
        self.sync.work.notify_one();
        if let Some(thread) = self.thread.take() {
            // After the step in progress.
            let _ = thread.join();
        }
    }
}

/// Marks the worker dead when it ends, a panic included.
struct DeathNotice<'a>(&'a Sync);

impl Drop for DeathNotice<'_> {
    fn drop(&mut self) {
        self.0.lock().dead = true;
        self.0.progress.notify_all();
    }
}

fn worker(mut run: Run, mut spare: Box<Frame>, sync: &Sync) {
    let _notice = DeathNotice(sync);
    let mut rows_sent = run.history().rows.len();
    let mut generation = 0;
    let mut last_published = Instant::now();
    loop {
        // Tasks first, then at most one step, then publish.
        let mut s = sync.lock();
        loop {
            if s.quit {
                return;
            }
            if let Some(task) = s.tasks.pop_front() {
                drop(s);
                match task {
                    Task::Apply(job) => job(&mut run),
                    Task::Rebuild {
                        case,
                        source,
                        unpause,
                    } => match Run::new(*case, &source) {
                        Ok(new_run) => {
                            run = new_run;
                            generation += 1;
                            rows_sent = run.history().rows.len();
                            spare.capture(&run, 0, generation);
                            let mut s = sync.lock();
                            s.serial += 1;
                            spare.serial = s.serial;
                            std::mem::swap(&mut s.frame, &mut spare);
                            s.fresh = true;
                            s.info = Arc::new(RunInfo::of(&run));
                            s.rows.clear();
                            s.generation = generation;
                            s.time = run.sim().time();
                            s.finished = run.finished();
                            s.failed = None;
                            // Requests were for the old run.
                            s.goal = None;
                            s.single_steps = 0;
                            s.unpause = unpause;
                            if let Some(nice) = s.nice {
                                renice_solver_threads(nice);
                            }
                            sync.progress.notify_all();
                        }
                        // The running scene stays as it was.
                        Err(e) => {
                            let mut s = sync.lock();
                            s.errors.push(e.to_string());
                            s.serial += 1;
                            sync.progress.notify_all();
                        }
                    },
                }
                s = sync.lock();
                continue;
            }
            if s.step_wanted() {
                s.single_steps = s.single_steps.saturating_sub(1);
                break;
            }
            s = sync.work.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        drop(s);

        let result = run.step();
        let mut s = sync.lock();
        // A frame side that asked for few frames gets one only when the
        // interval has passed or the run stops here.
        if let Some(interval) = s.publish_interval {
            s.time = run.sim().time();
            s.finished = run.finished();
            let stops = !s.step_wanted() || result.is_err();
            if !stops && last_published.elapsed() < interval {
                continue;
            }
        }
        last_published = Instant::now();
        // Copy outside the lock; swap under it.
        let serial = s.serial + 1;
        drop(s);
        spare.capture(&run, serial, generation);
        let new_rows = &run.history().rows[rows_sent.min(run.history().rows.len())..];
        s = sync.lock();
        s.serial = serial;
        std::mem::swap(&mut s.frame, &mut spare);
        s.fresh = true;
        s.rows.extend(new_rows.iter().cloned());
        rows_sent = run.history().rows.len();
        s.time = run.sim().time();
        s.finished = run.finished();
        if let Err(e) = result {
            s.failed = Some(e.to_string());
        }
        sync.progress.notify_all();
    }
}

/// Sets the niceness of every thread of this process named like the
/// solver's (`mps-run`, `mps-solver-N`): on Linux a thread's own.
#[cfg(target_os = "linux")]
fn renice_solver_threads(nice: i32) {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return;
    };
    for task in tasks.flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if !(comm.starts_with("mps-solver") || comm.starts_with("mps-run")) {
            continue;
        }
        if let Some(tid) = task.file_name().to_str().and_then(|t| t.parse().ok()) {
            // SAFETY: a plain system call on a thread id of this process;
            // a failure (a thread that just ended) only leaves its priority.
            unsafe {
                libc::setpriority(libc::PRIO_PROCESS, tid, nice);
            }
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn renice_solver_threads(_nice: i32) {}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame reused for another case's run takes that run's water.
    #[test]
    fn capture_takes_the_new_runs_water() {
        let mut frame = super::super::raster::default_frame();
        assert!((frame.water_level - 0.48).abs() < 1e-12);
        let case = crate::case::CaseFile::parse(
            include_str!("../../cases/hydrostatic.toml"),
            "hydrostatic",
            &["fluid.gravity=5.0".into()],
        )
        .expect("valid");
        let run = Run::new(case, "hydrostatic").expect("builds");
        frame.capture(&run, 7, 1);
        assert!((frame.water_level - 0.3).abs() < 1e-12);
        assert!((frame.weight_density - 5000.0).abs() < 1e-9);
        assert_eq!(frame.particles.len(), run.sim().particles().len());
        assert_eq!((frame.serial, frame.generation), (7, 1));
    }

    /// A run of a shipped case with `sets` applied.
    fn run_of(text: &str, name: &str, sets: &[&str]) -> Run {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let case = crate::case::CaseFile::parse(text, name, &sets).expect("valid");
        Run::new(case, name).expect("builds")
    }

    const WEDGE30: &str = include_str!("../../cases/wedge30_constant_velocity.toml");

    /// With frames at most once an hour, a run stepped to its end publishes
    /// once, at its end: the frame then is the last step's, and every
    /// step's probe row has come with it. A single step while held is
    /// published at once.
    #[test]
    fn a_frame_side_that_asks_for_few_frames_gets_the_last_one_and_every_row() {
        let text = include_str!("../../cases/hydrostatic.toml");
        let run = run_of(
            text,
            "hydrostatic",
            &["solver.l0=0.04", "case.end_time=0.03"],
        );
        let mut handle = RunHandle::new(run);
        handle.publish_at_most_every(Duration::from_secs(3600));
        handle.single_step();
        let until = Instant::now() + Duration::from_secs(60);
        while handle.frame().steps < 1 && Instant::now() < until {
            handle.wait_for_progress(Duration::from_millis(50));
            handle.refresh();
        }
        assert_eq!(handle.frame().steps, 1, "a single step is published");
        let first = handle.frame().serial;
        handle.run_unpaced();
        while !handle.frame().finished && Instant::now() < until {
            handle.wait_for_progress(Duration::from_millis(50));
            handle.refresh();
        }
        let frame = handle.frame();
        assert!(frame.finished, "the run reached its end");
        assert_eq!(frame.serial, first + 1, "one frame for the whole run");
        let steps = frame.steps as usize;
        let rows = handle.history().rows.len();
        let end = handle.query(|run| (run.sim().steps(), run.history().rows.len()));
        assert_eq!(
            end,
            Some((steps as u64, rows)),
            "the frame is the last step's"
        );
        assert!(steps > 10, "{steps} steps");
    }

    /// The panel's lengths plot takes the case's fronts and levels by their
    /// kind, and none of the wedge's own lengths (its keel height, its
    /// wetted half-width).
    #[test]
    fn length_columns_are_the_cases_fronts_and_levels_only() {
        let names = |run: &Run| -> Vec<String> {
            length_columns(run)
                .iter()
                .map(|&c| run.history().columns[c].clone())
                .collect()
        };
        let dam = run_of(
            include_str!("../../cases/dam_break.toml"),
            "dam_break",
            &["solver.l0=0.02"],
        );
        assert_eq!(names(&dam), ["front[m]", "h_left[m]"]);
        let fixed = run_of(
            include_str!("../../cases/wedge45_archimedes.toml"),
            "archimedes",
            &["solver.l0=0.02"],
        );
        assert_eq!(
            names(&fixed),
            [
                "level_x005[m]",
                "level_x015[m]",
                "level_x065[m]",
                "level_x075[m]"
            ]
        );
        let drop = run_of(crate::case::DEFAULT_CASE, "default", &["solver.l0=0.02"]);
        assert!(names(&drop).is_empty(), "{:?}", names(&drop));
    }

    /// The constant-speed entry gets Wagner's curve at each face probe,
    /// peaking near `Cp_max ½ρV²` once the root has passed it and cut at
    /// the chine; a free fall and an entry steeper than 45° get none.
    #[test]
    fn wagners_curves_for_a_constant_speed_entry_only() {
        let run = run_of(WEDGE30, "wedge30", &["solver.l0=0.01"]);
        let curves = wagner_curves(&run);
        assert_eq!(curves.len(), 5, "P1..P5");
        let q = 0.5 * 1000.0;
        let cp_max = validation::wagner_cp_theory(30f64.to_radians());
        let chine = 0.15 / validation::wagner_width_slope(1.0, 30f64.to_radians());
        for (k, (column, points)) in curves.iter().enumerate() {
            assert_eq!(run.history().columns[*column], format!("P{}[Pa]", k + 1));
            let peak = points.iter().map(|p| p[1]).fold(0.0, f64::max);
            assert!(
                (0.7..1.1).contains(&(peak / q / cp_max)),
                "P{}: peak {:.2} of Cp_max",
                k + 1,
                peak / q / cp_max
            );
            let (first, last) = (points[0], points[points.len() - 1]);
            assert!((first[0] - 0.005).abs() < 1e-12 && first[1] == 0.0);
            assert!((last[0] - (0.005 + chine)).abs() < 1e-9);
        }
        let free_fall = run_of(
            include_str!("../../cases/wedge45_drop.toml"),
            "wedge45",
            &["solver.l0=0.02"],
        );
        assert!(wagner_curves(&free_fall).is_empty() && force_theory(&free_fall).is_empty());
        let steep = run_of(
            WEDGE30,
            "wedge60",
            &["solver.l0=0.01", "wedge.deadrise_deg=60.0"],
        );
        assert!(wagner_curves(&steep).is_empty() && force_theory(&steep).is_empty());
    }

    /// The force lines of the constant-speed entry: Wagner's 23.26 and the
    /// MLM's 15.09 ρV³t at 30°, from contact to the chine.
    #[test]
    fn force_theory_lines_for_the_30_degree_entry() {
        let run = run_of(WEDGE30, "wedge30", &["solver.l0=0.01"]);
        let lines = force_theory(&run);
        let names: Vec<_> = lines.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["Wagner", "MLM"]);
        for ((_, points), coefficient) in lines.iter().zip([23.26, 15.09]) {
            let [start, end] = [points[0], points[1]];
            assert_eq!(start, [0.005, 0.0]);
            let slope = end[1] / (end[0] - start[0]) / 1000.0;
            assert!((slope / coefficient - 1.0).abs() < 1e-3, "{slope}");
        }
    }
}
