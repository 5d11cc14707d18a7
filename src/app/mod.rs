//! The Bevy layer: the simulation plugin shared by the window and the
//! headless runner, and the sandbox window itself.
//!
//! Thin glue: systems read resources, call the solver through [`Run`], and
//! write results. Nothing here computes physics.

pub mod headless;
pub mod render;
pub mod ui;
pub mod window;

use std::time::{Duration, Instant};

use bevy::prelude::*;

use crate::case::{CaseFile, MotionType, WedgeSection};
use crate::mps::StepStats;
use crate::run::Run;

/// How the simulation is paced.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pacing {
    /// Window: a `FixedUpdate` system advances simulated time by
    /// `speed × Δt_fixed` each tick, within a per-frame wall-time budget.
    RealTime,
    /// Headless: an `Update` system steps as fast as the machine allows.
    Unpaced,
}

/// The running simulation (with its probes and records).
#[derive(Resource)]
pub struct SimRun(pub Run);

/// The sandbox's own clock: pause, single step, speed.
#[derive(Resource, Clone, Debug)]
pub struct SimClock {
    /// No steps while paused (a single step still goes).
    pub paused: bool,
    /// Simulated seconds per real second wanted.
    pub speed: f64,
    /// Do one step at the next tick, even when paused.
    pub step_once: bool,
    /// Most wall time the solver may take per rendered frame.
    pub frame_budget: Duration,
}

impl Default for SimClock {
    fn default() -> Self {
        Self {
            paused: false,
            speed: 1.0,
            step_once: false,
            frame_budget: Duration::from_millis(25),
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
    /// The wanted speed could not be kept within the frame budget.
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

/// Wall time the solver used in this frame.
#[derive(Resource, Default)]
struct FrameSpent(Duration);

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
    /// Commands applied.
    Commands,
    /// Solver steps.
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
            .init_resource::<FrameSpent>()
            .add_message::<SimCommand>()
            .add_message::<SceneRebuilt>()
            .add_systems(First, reset_frame_budget)
            .configure_sets(Update, (SimSet::Commands, SimSet::Step).chain())
            .add_systems(Update, apply_commands.in_set(SimSet::Commands));
        match self.pacing {
            Pacing::RealTime => {
                app.add_systems(FixedUpdate, step_real_time);
            }
            Pacing::Unpaced => {
                app.add_systems(Update, step_unpaced.in_set(SimSet::Step));
            }
        }
    }
}

fn reset_frame_budget(mut spent: ResMut<FrameSpent>) {
    spent.0 = Duration::ZERO;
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
    mut rebuilt: MessageWriter<SceneRebuilt>,
    mut run: ResMut<SimRun>,
    mut status: ResMut<SimStatus>,
    mut clock: ResMut<SimClock>,
) {
    for command in commands.read() {
        let source = run.0.source().to_string();
        let result = match command {
            SimCommand::Reset => Ok((run.0.case().clone(), source)),
            SimCommand::Drop(drop) => {
                case_with_drop(run.0.case(), drop, &source).map(|c| (c, source))
            }
            SimCommand::Load { case, source } => Ok(((**case).clone(), source.clone())),
        };
        match result.and_then(|(case, source)| Run::new(case, &source).map_err(|e| e.to_string())) {
            Ok(new_run) => {
                run.0 = new_run;
                *status = SimStatus::default();
                if matches!(command, SimCommand::Drop(_)) {
                    clock.paused = false;
                }
                rebuilt.write(SceneRebuilt);
            }
            // The running scene stays as it was: nothing computed is lost.
            Err(message) => status.error = Some(message),
        }
    }
}

/// One step through the run, recording the outcome in the status.
fn do_step(run: &mut Run, status: &mut SimStatus) -> bool {
    match run.step() {
        Ok(stats) => {
            status.last = Some(stats);
            status.window_steps += 1;
            if run.finished() {
                status.finished = true;
            }
            true
        }
        Err(e) => {
            status.error = Some(e.to_string());
            status.failed = true;
            false
        }
    }
}

fn update_rates(run: &Run, status: &mut SimStatus) {
    let now = Instant::now();
    let start = *status.window_start.get_or_insert(now);
    let elapsed = now.duration_since(start).as_secs_f64();
    if elapsed >= 1.0 {
        status.steps_per_second = status.window_steps as f64 / elapsed;
        status.real_time_factor = (run.sim().time() - status.window_sim_start) / elapsed;
        status.window_start = Some(now);
        status.window_steps = 0;
        status.window_sim_start = run.sim().time();
    } else if status.window_steps == 0 && elapsed == 0.0 {
        status.window_sim_start = run.sim().time();
    }
}

fn step_real_time(
    time: Res<Time<Fixed>>,
    mut run: ResMut<SimRun>,
    mut status: ResMut<SimStatus>,
    mut clock: ResMut<SimClock>,
    mut spent: ResMut<FrameSpent>,
) {
    update_rates(&run.0, &mut status);
    if status.failed {
        return;
    }
    if clock.step_once {
        clock.step_once = false;
        let started = Instant::now();
        do_step(&mut run.0, &mut status);
        spent.0 += started.elapsed();
        return;
    }
    if clock.paused || status.finished {
        return;
    }
    let target = run.0.sim().time() + clock.speed * time.delta_secs_f64();
    let mut behind = false;
    while run.0.sim().time() < target && !status.finished {
        if spent.0 >= clock.frame_budget {
            behind = true;
            break;
        }
        let started = Instant::now();
        let ok = do_step(&mut run.0, &mut status);
        spent.0 += started.elapsed();
        if !ok {
            break;
        }
    }
    status.behind = behind;
}

fn step_unpaced(mut run: ResMut<SimRun>, mut status: ResMut<SimStatus>, clock: Res<SimClock>) {
    update_rates(&run.0, &mut status);
    let started = Instant::now();
    while !status.failed && !status.finished && started.elapsed() < clock.frame_budget {
        if !do_step(&mut run.0, &mut status) {
            break;
        }
    }
}
