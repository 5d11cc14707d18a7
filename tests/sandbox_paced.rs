//! The window's stepping without a window: the simulation plugin under
//! `MinimalPlugins` in `Pacing::RealTime`, the solver on its own thread.
//! Frames never wait on it; pause, single step and speed keep their
//! meaning; jobs and rebuilds land between two steps; and the headless
//! runner steps through the same code (the same probe rows to the digit).

use std::time::{Duration, Instant};

use bevy::prelude::*;
use mps_lab::app::headless::{HeadlessOptions, run_headless};
use mps_lab::app::{MpsPlugin, Pacing, SceneRebuilt, SimClock, SimCommand, SimRun, SimStatus};
use mps_lab::case::{CaseFile, DEFAULT_CASE, DEFAULT_CASE_NAME};
use mps_lab::run::Run;

/// Rebuilds seen so far.
#[derive(Resource, Default)]
struct Rebuilds(usize);

fn count_rebuilds(mut messages: MessageReader<SceneRebuilt>, mut rebuilds: ResMut<Rebuilds>) {
    rebuilds.0 += messages.read().count();
}

fn paced_app(case: CaseFile, source: &str, clock: SimClock) -> App {
    let run = Run::new(case, source).expect("the scene builds");
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(SimRun::new(run))
        .add_plugins(MpsPlugin {
            pacing: Pacing::RealTime,
        })
        .insert_resource(clock)
        .init_resource::<Rebuilds>()
        .add_systems(Update, count_rebuilds.after(mps_lab::app::SimSet::Commands));
    app.finish();
    app.cleanup();
    app
}

fn coarse_case() -> CaseFile {
    CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &["solver.l0=0.02".into()])
        .expect("the default case with l0 = 0.02 m is valid")
}

/// Frames at about 200 per second for `duration`.
fn frames_for(app: &mut App, duration: Duration) {
    let started = Instant::now();
    while started.elapsed() < duration {
        app.update();
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn frames_until(app: &mut App, what: &str, done: impl Fn(&App) -> bool) {
    let started = Instant::now();
    while !done(app) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        app.update();
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn steps(app: &App) -> u64 {
    app.world().resource::<SimRun>().frame().steps
}

#[test]
fn frames_never_wait_on_the_solver_and_pause_and_single_step_work() {
    let mut app = paced_app(coarse_case(), DEFAULT_CASE_NAME, SimClock::default());
    frames_until(&mut app, "steps", |app| steps(app) >= 3);

    // The solver thread held by a job between two steps until the test lets
    // it go (or 30 s pass): frames go on meanwhile. No frame time is
    // asserted (a loaded machine makes any bound flaky); a frame that
    // waited on the solver would wait for the 30 s release, so the frames
    // below would not end before it.
    let (release, held) = std::sync::mpsc::channel::<()>();
    app.world().resource::<SimRun>().apply(move |_| {
        let _ = held.recv_timeout(Duration::from_secs(30));
    });
    let started = Instant::now();
    frames_for(&mut app, Duration::from_millis(400));
    let framed_for = started.elapsed();
    assert!(
        app.world().resource::<SimStatus>().behind,
        "a solver stuck for longer than max_lag is behind real time"
    );
    release.send(()).expect("the job is still waiting");
    assert!(
        framed_for < Duration::from_secs(20),
        "frames waited on the held solver ({framed_for:?})"
    );

    // Paused: the step in progress ends, no other starts.
    app.world_mut().resource_mut::<SimClock>().paused = true;
    frames_for(&mut app, Duration::from_millis(400));
    let held = steps(&app);
    frames_for(&mut app, Duration::from_millis(300));
    assert_eq!(steps(&app), held, "no steps while paused");

    // Single step: exactly one.
    app.world_mut().resource_mut::<SimClock>().step_once = true;
    frames_until(&mut app, "the single step", |app| steps(app) > held);
    frames_for(&mut app, Duration::from_millis(300));
    assert_eq!(steps(&app), held + 1, "one step");
    assert_eq!(
        app.world().resource::<SimRun>().history().rows.len() as u64,
        held + 2,
        "the probe history is mirrored row by row (t = 0 first)"
    );
}

#[test]
fn the_speed_sets_simulated_seconds_per_real_second() {
    // 0.01 simulated s per real s: about ten 1 ms steps a second, not one
    // per fixed tick (64 a second).
    let clock = SimClock {
        speed: 0.01,
        ..SimClock::default()
    };
    let mut app = paced_app(coarse_case(), DEFAULT_CASE_NAME, clock);
    app.update();
    let started = Instant::now();
    frames_for(&mut app, Duration::from_millis(1500));
    let real = started.elapsed().as_secs_f64();
    let t = app.world().resource::<SimRun>().frame().time;
    // At most a step and a half-second's backlog ahead or behind.
    assert!(t > 0.002, "simulated {t} s in {real} s");
    assert!(t <= 0.01 * real + 0.003, "simulated {t} s in {real} s");
}

#[test]
fn jobs_and_rebuilds_land_between_steps() {
    let mut app = paced_app(coarse_case(), DEFAULT_CASE_NAME, SimClock::default());
    frames_until(&mut app, "steps", |app| steps(app) >= 2);

    // A live setting while it steps: applied between two steps, then shown.
    let mut live = app.world().resource::<SimRun>().frame().live;
    live.courant = 0.05;
    let reply = app
        .world()
        .resource::<SimRun>()
        .apply_with_reply(move |run| {
            let before = run.sim().steps();
            run.sim_mut().set_live_settings(live);
            before
        });
    frames_until(&mut app, "the new live settings", |app| {
        app.world().resource::<SimRun>().frame().live == live
    });
    let applied_at = reply.recv().expect("the job ran");
    frames_until(&mut app, "a step after the job", |app| {
        steps(app) > applied_at + 1
    });
    let frame = app.world().resource::<SimRun>().frame();
    assert_eq!(frame.live.courant, 0.05);

    // A reset while it steps: the new run does not step before the frame
    // side has seen it (and could queue its own jobs for it).
    app.world_mut().write_message(SimCommand::Reset);
    frames_until(&mut app, "the rebuild", |app| {
        app.world().resource::<Rebuilds>().0 == 1
    });
    let run = app.world().resource::<SimRun>();
    assert_eq!(run.frame().steps, 0);
    assert_eq!(run.history().rows.len(), 1);
    let first_job_sees = run
        .query(|run| run.sim().steps())
        .expect("the solver thread answers");
    assert_eq!(first_job_sees, 0, "a job sent on the rebuild comes first");
    frames_until(&mut app, "steps of the new run", |app| steps(app) >= 2);
    let status = app.world().resource::<SimStatus>();
    assert!(status.error.is_none() && !status.failed, "{status:?}");
}

#[test]
fn headless_and_the_paced_app_step_through_the_same_code() {
    let case = CaseFile::load(
        std::path::Path::new("cases/hydrostatic.toml"),
        &["case.end_time=0.03".into()],
    )
    .expect("valid");
    let out = tempfile::tempdir().expect("temp dir");
    run_headless(HeadlessOptions {
        case: case.clone(),
        source: "cases/hydrostatic.toml".into(),
        out_dir: out.path().to_path_buf(),
        progress: false,
        vtk_interval: Some(0.0),
        handle_ctrl_c: false,
        checkpoint_every: None,
        resume: false,
    })
    .expect("the headless run completes");
    let headless = std::fs::read_to_string(out.path().join("probes.csv")).expect("probes.csv");

    // As fast as it goes, in the window's pacing, to the end time.
    let clock = SimClock {
        speed: 100.0,
        ..SimClock::default()
    };
    let mut app = paced_app(case, "cases/hydrostatic.toml", clock);
    frames_until(&mut app, "the end time", |app| {
        app.world().resource::<SimStatus>().finished
    });
    let mut paced = Vec::new();
    app.world()
        .resource::<SimRun>()
        .history()
        .write_csv(&mut paced)
        .expect("in memory");
    assert_eq!(String::from_utf8(paced).expect("utf-8"), headless);
}
