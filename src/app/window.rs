//! The sandbox window: Bevy's default plugins (for the features this crate
//! enables), egui, the simulation paced in real time, the particle renderer
//! and the panel. Optionally a screenshot once simulated time passes a
//! given value (for tests and CI), and a once-a-second log of frame and
//! step rates on stderr.

use std::path::PathBuf;
use std::time::Instant;

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use bevy::window::WindowResolution;
use bevy_egui::EguiPlugin;

use super::render::{RenderPlugin, SceneView};
use super::ui::UiPlugin;
use super::{MpsPlugin, Pacing, SimClock, SimRun, SimStatus};
use crate::case::CaseFile;
use crate::run::Run;

/// Options of the window beyond the case.
#[derive(Clone, Debug, Default)]
pub struct WindowOptions {
    /// Save a screenshot (PNG) here once simulated time passes `screenshot_at`.
    pub screenshot: Option<PathBuf>,
    /// Simulated time for the screenshot, s.
    pub screenshot_at: f64,
    /// Quit once the screenshot is saved.
    pub exit_after_screenshot: bool,
    /// Log frames per second, steps per second and the real-time factor to
    /// stderr once a second.
    pub stats: bool,
    /// Initial speed factor (simulated s per real s); `None`: 1.
    pub speed: Option<f64>,
    /// Start paused.
    pub paused: bool,
}

/// Screenshot plan and progress.
#[derive(Resource, Debug)]
struct ScreenshotPlan {
    path: PathBuf,
    at: f64,
    exit: bool,
    requested: bool,
    saved: bool,
    /// The simulation had failed when the screenshot was taken.
    failed: bool,
}

/// Frame counter for `--stats`.
#[derive(Resource)]
struct StatsLog {
    since: Instant,
    frames: u32,
}

/// Opens the sandbox window on `case` and runs until it is closed.
pub fn run_window(case: CaseFile, source: &str, options: WindowOptions) -> anyhow::Result<()> {
    let run = Run::new(case, source)?;
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: "mps-lab".into(),
            resolution: WindowResolution::new(1280, 800),
            ..default()
        }),
        ..default()
    }))
    .add_plugins(EguiPlugin::default())
    .insert_resource(SimRun::new(run))
    .add_plugins(MpsPlugin {
        pacing: Pacing::RealTime,
    })
    .add_plugins((RenderPlugin, UiPlugin));
    app.insert_resource(SimClock {
        speed: options.speed.unwrap_or(1.0),
        paused: options.paused,
        ..default()
    });
    if let Some(path) = options.screenshot.clone() {
        app.insert_resource(ScreenshotPlan {
            path,
            at: options.screenshot_at,
            exit: options.exit_after_screenshot,
            requested: false,
            saved: false,
            failed: false,
        })
        .add_systems(Update, screenshot_when_due);
    }
    if options.stats {
        app.insert_resource(StatsLog {
            since: Instant::now(),
            frames: 0,
        })
        .add_systems(Update, log_stats);
    }
    match app.run() {
        AppExit::Success => Ok(()),
        AppExit::Error(code) => anyhow::bail!("the window exited with code {code}"),
    }
}

fn screenshot_when_due(
    mut commands: Commands,
    plan: Option<ResMut<ScreenshotPlan>>,
    run: Res<SimRun>,
    status: Res<SimStatus>,
    view: Res<SceneView>,
    mut exit: MessageWriter<AppExit>,
    mut frames_since_due: Local<u32>,
) {
    let Some(mut plan) = plan else {
        return;
    };
    if plan.saved {
        if plan.exit {
            // A failed simulation fails the screenshot run (CI sees it).
            exit.write(if plan.failed {
                AppExit::error()
            } else {
                AppExit::Success
            });
        }
        return;
    }
    let due = run.frame().time >= plan.at || status.failed || status.finished;
    if !due || plan.requested || view.panel_width <= 0.0 {
        return;
    }
    // Give the mesh and the panel two frames to show the due state.
    *frames_since_due += 1;
    if *frames_since_due < 3 {
        return;
    }
    plan.requested = true;
    plan.failed = status.failed;
    if status.failed {
        warn!(
            "simulation failed before the screenshot time: {:?}",
            status.error
        );
    }
    info!(
        "screenshot at t = {:.4} s to {}",
        run.frame().time,
        plan.path.display()
    );
    commands
        .spawn(Screenshot::primary_window())
        .observe(save_to_disk(plan.path.clone()))
        .observe(
            |_: On<ScreenshotCaptured>, mut plan: ResMut<ScreenshotPlan>| {
                plan.saved = true;
            },
        );
}

fn log_stats(
    mut log: ResMut<StatsLog>,
    run: Res<SimRun>,
    status: Res<SimStatus>,
    view: Res<SceneView>,
    meshes: Query<&Mesh2d>,
    mesh_assets: Res<Assets<Mesh>>,
) {
    log.frames += 1;
    let elapsed = log.since.elapsed().as_secs_f64();
    if elapsed < 1.0 {
        return;
    }
    let frame = run.frame();
    // Every 2D mesh entity is one draw call in the 2D pass (egui and the
    // particle image's sprite aside).
    let mesh_entities = meshes.iter().count();
    let vertices: usize = meshes
        .iter()
        .filter_map(|m| mesh_assets.get(&m.0))
        .map(|m| m.count_vertices())
        .sum();
    eprintln!(
        "stats: fps {:.1}  steps/s {:.1}  real-time factor {:.3}{}  t = {:.4} s  particles {} in a {}x{} image, {} mesh entity(ies), {} vertices",
        log.frames as f64 / elapsed,
        status.steps_per_second,
        status.real_time_factor,
        if status.behind { " (behind)" } else { "" },
        frame.time,
        view.drawn_particles,
        view.image_size.0,
        view.image_size.1,
        mesh_entities,
        vertices,
    );
    log.since = Instant::now();
    log.frames = 0;
}
