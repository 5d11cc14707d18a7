//! The Bevy layer: the simulation plugin shared by the window and the
//! headless runner, and the sandbox window itself.
//!
//! Thin glue: systems read resources, send requests to the solver thread
//! that owns the [`Run`] ([`worker`]), and show what it published. Nothing
//! here computes physics, and no frame waits on a step.

pub mod headless;
pub mod raster;
pub mod render;
pub mod ui;
pub mod window;
pub mod worker;

use std::time::{Duration, Instant};

use bevy::prelude::*;

use crate::case::{CaseFile, MotionType, WedgeSection};
use crate::mps::StepStats;
use crate::run::Run;
use worker::RunHandle;

/// How the simulation is paced. Either way the solver steps on its own
/// thread ([`worker`]); the pacing only decides how many steps it is asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Window: a `FixedUpdate` system asks for `speed × Δt_fixed` more
    /// simulated seconds each tick, never waiting on the solver.
    RealTime,
    /// Headless: an `Update` system asks for steps without end and waits
    /// for the next one (it has nothing to draw).
    Unpaced,
}

/// The running simulation: a handle to the solver thread that owns the
/// [`Run`], with the latest [`Frame`](worker::Frame) it published and a
/// mirror of the probe history.
#[derive(Resource)]
pub struct SimRun(pub RunHandle);

impl SimRun {
    /// Starts the solver thread on `run`.
    pub fn new(run: Run) -> Self {
        Self(RunHandle::new(run))
    }
}

impl std::ops::Deref for SimRun {
    type Target = RunHandle;
    fn deref(&self) -> &RunHandle {
        &self.0
    }
}

impl std::ops::DerefMut for SimRun {
    fn deref_mut(&mut self) -> &mut RunHandle {
        &mut self.0
    }
}

/// The sandbox's own clock: pause, single step, speed.
#[derive(Resource, Clone, Debug)]
pub struct SimClock {
    /// No steps while paused (a single step still goes).
    pub paused: bool,
    /// Simulated seconds per real second wanted.
    pub speed: f64,
    /// Do one step at the next tick, even when paused.
    pub step_once: bool,
    /// How far the solver may trail the wanted time, in real seconds at
    /// the present speed, before the backlog is dropped and the status
    /// says it is behind.
    pub max_lag: Duration,
}

impl Default for SimClock {
    fn default() -> Self {
        Self {
            paused: false,
            speed: 1.0,
            step_once: false,
            max_lag: Duration::from_millis(100),
        }
    }
}

/// What the stepping systems report.
#[derive(Resource, Clone, Debug, Default)]
pub struct SimStatus {
    /// The last step's statistics.
    pub last: Option<StepStats>,
    /// Steps per wall second over the last second.
    pub steps_per_second: f64,
    /// Simulated seconds per wall second over the last second.
    pub real_time_factor: f64,
    /// The solver trails the wanted speed by more than `SimClock::max_lag`.
    pub behind: bool,
    /// The last failure (of a step or of a command), shown to the user.
    pub error: Option<String>,
    /// The simulation stopped on a failure and must be reset.
    pub failed: bool,
    /// The case's end time is reached.
    pub finished: bool,
    window_start: Option<Instant>,
    window_steps: u64,
    window_sim_start: f64,
}

/// A wedge to drop, from the panel.
#[derive(Clone, Debug, PartialEq)]
pub struct DropRequest {
    /// Deadrise angle, degrees (5..85).
    pub deadrise_deg: f64,
    /// Keel height above the still water, m (0..2).
    pub drop_height: f64,
    /// Falling mass per metre of span, kg/m.
    pub mass_per_metre: f64,
    /// Breadth, m.
    pub breadth: f64,
    /// Motion mode.
    pub motion: MotionType,
    /// Entry speed for `constant_velocity`, m/s.
    pub velocity: f64,
}

impl Default for DropRequest {
    /// The source paper's drop: a 45° wedge 0.4 m across, 36 kg/m, released
    /// with its keel 0.05 m above the water (1 m/s if switched to a
    /// constant-speed entry).
    fn default() -> Self {
        DropRequest {
            deadrise_deg: 45.0,
            drop_height: 0.05,
            mass_per_metre: 36.0,
            breadth: 0.4,
            motion: MotionType::FreeFall,
            velocity: 1.0,
        }
    }
}

/// Commands to the simulation, from the panel or a test.
#[derive(Message, Clone, Debug)]
pub enum SimCommand {
    /// Rebuild the scene from the present case.
    Reset,
    /// Reset the scene with this wedge and drop it.
    Drop(DropRequest),
    /// Replace the case (a new file, or changed reset-only settings).
    Load {
        /// The validated case.
        case: Box<CaseFile>,
        /// Where it came from.
        source: String,
    },
}

/// Sent after the scene was rebuilt (reset, drop or load).
#[derive(Message, Clone, Debug)]
pub struct SceneRebuilt;

/// System sets of the plugin, in order.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SimSet {
    /// Commands sent to the solver thread, then its latest frame taken
    /// (and `SceneRebuilt` sent for a rebuild it finished).
    Commands,
    /// Steps asked for (headless: and waited on).
    Step,
}

/// The simulation plugin: the same for the window and `--no-window`.
/// Needs a [`SimRun`] resource inserted before the app runs.
pub struct MpsPlugin {
    /// How stepping is paced.
    pub pacing: Pacing,
}

impl Plugin for MpsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SimClock>()
            .init_resource::<SimStatus>()
            .add_message::<SimCommand>()
            .add_message::<SceneRebuilt>()
            .configure_sets(Update, (SimSet::Commands, SimSet::Step).chain())
            .add_systems(
                Update,
                (apply_commands, take_frame)
                    .chain()
                    .in_set(SimSet::Commands),
            );
        match self.pacing {
            Pacing::RealTime => {
                app.add_systems(Startup, solver_yields_to_frames)
                    .add_systems(FixedUpdate, pace_real_time);
            }
            Pacing::Unpaced => {
                app.add_systems(Update, pace_unpaced.in_set(SimSet::Step));
            }
        }
    }
}

/// Simulated time a drop runs past the keel's impact at least, s.
pub const AFTER_IMPACT: f64 = 0.4;

/// A case with the panel's wedge in it, validated; its end time covers the
/// fall and [`AFTER_IMPACT`] seconds after it.
pub fn case_with_drop(
    case: &CaseFile,
    drop: &DropRequest,
    source: &str,
) -> Result<CaseFile, String> {
    let mut new_case = case.clone();
    let water_width = case.tank.width;
    let previous = case.wedge.clone();
    new_case.wedge = Some(WedgeSection {
        deadrise_deg: drop.deadrise_deg,
        breadth: drop.breadth,
        keel_x: previous.as_ref().map_or(0.5 * water_width, |w| w.keel_x),
        drop_height: drop.drop_height,
        motion: drop.motion,
        mass_per_metre: Some(drop.mass_per_metre),
        velocity: Some(drop.velocity),
        impact_velocity: None,
        probe_distances: previous
            .as_ref()
            .map_or_else(Vec::new, |w| w.probe_distances.clone()),
        interior_layers: previous.as_ref().map_or(2, |w| w.interior_layers),
    });
    // Keep probes on the face: drop the ones a smaller wedge no longer reaches.
    if let Some(w) = &mut new_case.wedge {
        let face = 0.5 * w.breadth / w.deadrise_deg.to_radians().cos();
        w.probe_distances.retain(|d| *d <= face);
    }
    // Run long enough to see the impact: the fall takes sqrt(2h/g) from rest
    // (h/V at constant speed); keep AFTER_IMPACT seconds after it.
    let g = case.fluid.gravity;
    let height = drop.drop_height.max(0.0);
    let fall = match drop.motion {
        MotionType::FreeFall if g > 0.0 => (2.0 * height / g).sqrt(),
        MotionType::ConstantVelocity if drop.velocity > 0.0 => height / drop.velocity,
        _ => 0.0,
    };
    new_case.case.end_time = new_case.case.end_time.max(fall + AFTER_IMPACT);
    new_case.validate(source).map_err(|e| e.to_string())?;
    Ok(new_case)
}

fn apply_commands(
    mut commands: MessageReader<SimCommand>,
    run: Res<SimRun>,
    mut status: ResMut<SimStatus>,
) {
    for command in commands.read() {
        let source = run.source().to_string();
        let result = match command {
            SimCommand::Reset => Ok((run.case().clone(), source)),
            SimCommand::Drop(drop) => {
                case_with_drop(run.case(), drop, &source).map(|c| (c, source))
            }
            SimCommand::Load { case, source } => Ok(((**case).clone(), source.clone())),
        };
        match result {
            // Built on the solver thread; `take_frame` sees it done.
            Ok((case, source)) => {
                run.rebuild(case, source, matches!(command, SimCommand::Drop(_)));
            }
            // The running scene stays as it was: nothing computed is lost.
            Err(message) => status.error = Some(message),
        }
    }
}

/// Takes the solver thread's latest frame into the status; on a rebuild,
/// a fresh status and [`SceneRebuilt`].
fn take_frame(
    mut run: ResMut<SimRun>,
    mut status: ResMut<SimStatus>,
    mut clock: ResMut<SimClock>,
    mut rebuilt: MessageWriter<SceneRebuilt>,
) {
    let refresh = run.refresh();
    if refresh.rebuilt {
        *status = SimStatus::default();
        if refresh.unpause {
            clock.paused = false;
        }
        rebuilt.write(SceneRebuilt);
    }
    if let Some(e) = refresh.errors.into_iter().last() {
        status.error = Some(e);
    }
    if let Some(e) = run.failed() {
        if !status.failed {
            status.error = Some(e.to_string());
        }
        status.failed = true;
    }
    let frame = run.frame();
    status.last = frame.last;
    status.finished = frame.finished;
    update_rates(frame, &mut status);
}

fn update_rates(frame: &worker::Frame, status: &mut SimStatus) {
    let now = Instant::now();
    let Some(start) = status.window_start else {
        status.window_start = Some(now);
        status.window_steps = frame.steps;
        status.window_sim_start = frame.time;
        return;
    };
    let elapsed = now.duration_since(start).as_secs_f64();
    if elapsed >= 1.0 {
        status.steps_per_second = frame.steps.saturating_sub(status.window_steps) as f64 / elapsed;
        status.real_time_factor = (frame.time - status.window_sim_start) / elapsed;
        status.window_start = Some(now);
        status.window_steps = frame.steps;
        status.window_sim_start = frame.time;
    }
}

/// Niceness of the solver's threads beside a window (the environment's
/// `MPS_LAB_SOLVER_NICE`, 0..19, overrides it; 0: no change).
const SOLVER_NICE: i32 = 10;

/// Beside a window the solver's threads run at a lower priority: on a
/// machine with few cores a frame gets the CPU it needs first, the solver
/// everything left over (all of it while nothing is drawn).
fn solver_yields_to_frames(run: Res<SimRun>) {
    let nice = std::env::var("MPS_LAB_SOLVER_NICE")
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
        .map_or(SOLVER_NICE, |n| n.clamp(0, 19));
    if nice > 0 {
        run.set_nice(nice);
    }
}

/// Single step, pause, and `speed × Δt_fixed` more simulated seconds per
/// tick; returns at once, whatever the solver is doing.
fn pace_real_time(
    time: Res<Time<Fixed>>,
    run: Res<SimRun>,
    mut status: ResMut<SimStatus>,
    mut clock: ResMut<SimClock>,
) {
    if status.failed {
        return;
    }
    if clock.step_once {
        clock.step_once = false;
        run.single_step();
    }
    if clock.paused || status.finished {
        run.hold();
        status.behind = false;
        return;
    }
    let lag = clock.speed * clock.max_lag.as_secs_f64();
    status.behind = run.advance(clock.speed * time.delta_secs_f64(), lag);
}

/// Steps without end (unless paused), waiting for the next one: the
/// headless runner has nothing to draw in between.
fn pace_unpaced(run: Res<SimRun>, mut clock: ResMut<SimClock>, status: Res<SimStatus>) {
    if status.failed || status.finished {
        return;
    }
    if clock.step_once {
        clock.step_once = false;
        run.single_step();
    }
    if clock.paused {
        run.hold();
    } else {
        run.run_unpaced();
    }
    run.wait_for_progress(Duration::from_millis(100));
}
