//! The sandbox's commands without a window: the simulation plugin under
//! `MinimalPlugins`, a coarse 45° drop, then the panel's "Drop" with another
//! wedge, and a refused out-of-range drop that leaves the scene alone.

use std::time::{Duration, Instant};

use bevy::prelude::*;
use mps_lab::app::{
    DropRequest, MpsPlugin, Pacing, SceneRebuilt, SimClock, SimCommand, SimRun, SimStatus,
};
use mps_lab::case::{CaseFile, DEFAULT_CASE, DEFAULT_CASE_NAME, MotionType};
use mps_lab::mps::ParticleKind;
use mps_lab::run::Run;

/// Rebuilds seen so far.
#[derive(Resource, Default)]
struct Rebuilds(usize);

fn count_rebuilds(mut messages: MessageReader<SceneRebuilt>, mut rebuilds: ResMut<Rebuilds>) {
    rebuilds.0 += messages.read().count();
}

fn coarse_app() -> App {
    let case = CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &["solver.l0=0.02".into()])
        .expect("the default case with l0 = 0.02 m is valid");
    let run = Run::new(case, DEFAULT_CASE_NAME).expect("the coarse scene builds");
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(SimRun::new(run))
        .add_plugins(MpsPlugin {
            pacing: Pacing::Unpaced,
        })
        .init_resource::<Rebuilds>()
        .add_systems(Update, count_rebuilds.after(mps_lab::app::SimSet::Commands));
    app.finish();
    app.cleanup();
    app
}

fn drop_request(deadrise_deg: f64, drop_height: f64) -> DropRequest {
    DropRequest {
        deadrise_deg,
        drop_height,
        mass_per_metre: 36.0,
        breadth: 0.4,
        motion: MotionType::FreeFall,
        velocity: 1.0,
    }
}

/// Updates until `done` holds (the solver thread works beside the app).
fn update_until(app: &mut App, what: &str, done: impl Fn(&App) -> bool) {
    let started = Instant::now();
    while !done(app) {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        app.update();
    }
}

/// The run itself, as the solver thread has it now (between two steps).
fn inspect<T: Send + 'static>(app: &App, f: impl FnOnce(&Run) -> T + Send + 'static) -> T {
    app.world()
        .resource::<SimRun>()
        .query(move |run| f(run))
        .expect("the solver thread answers")
}

fn body_particles(run: &Run) -> usize {
    let p = run.sim().particles();
    p.count(ParticleKind::BodySurface) + p.count(ParticleKind::BodyInterior)
}

#[test]
fn drop_rebuilds_the_scene_and_a_bad_drop_is_refused() {
    let mut app = coarse_app();
    update_until(&mut app, "steps", |app| {
        app.world().resource::<SimRun>().frame().steps >= 3
    });
    let (steps_before, count_before, body_before) = inspect(&app, |run| {
        (
            run.sim().steps(),
            run.sim().particles().len(),
            body_particles(run),
        )
    });
    assert!(steps_before > 0, "the simulation steps");

    // No stepping from here on, so the rebuilt scene is seen as built.
    app.world_mut().resource_mut::<SimClock>().paused = true;
    app.world_mut()
        .write_message(SimCommand::Drop(drop_request(30.0, 0.1)));
    update_until(&mut app, "the rebuild", |app| {
        app.world().resource::<Rebuilds>().0 > 0
    });

    assert_eq!(app.world().resource::<Rebuilds>().0, 1, "one rebuild");
    assert!(
        !app.world().resource::<SimClock>().paused,
        "a drop releases the wedge"
    );
    // The frame published with the rebuild shows the scene as built.
    let run = app.world().resource::<SimRun>();
    let frame = run.frame();
    let wedge = run.case().wedge.as_ref().expect("the case has a wedge");
    assert_eq!(wedge.deadrise_deg, 30.0);
    assert_eq!(wedge.drop_height, 0.1);
    let body = frame.body.as_ref().expect("the scene has a wedge");
    assert!((body.wedge.deadrise - 30f64.to_radians()).abs() < 1e-12);
    assert!(
        (body.keel.y - (run.water_level() + 0.1)).abs() < 1e-9,
        "keel at {} m, water at {} m",
        body.keel.y,
        run.water_level()
    );
    assert_eq!(frame.steps, 0, "a fresh scene");
    assert_eq!(frame.time, 0.0);
    assert_eq!(run.history().rows.len(), 1, "the t = 0 row only");
    let frame_body = frame.particles.kind.iter().filter(|k| k.is_body()).count();
    assert_eq!(frame_body, body.shape.offsets.len());
    assert!(
        frame_body < body_before,
        "a flatter wedge of the same breadth has fewer particles"
    );
    assert_ne!(frame.particles.len(), count_before);
    let count_30 = frame.particles.len();

    // 95° is outside 5..85: refused, named, and the 30° scene stays.
    app.world_mut().resource_mut::<SimClock>().paused = true;
    app.world_mut()
        .write_message(SimCommand::Drop(drop_request(95.0, 0.1)));
    app.update();
    assert_eq!(app.world().resource::<Rebuilds>().0, 1, "no second rebuild");
    let error = app
        .world()
        .resource::<SimStatus>()
        .error
        .clone()
        .expect("the refusal is reported");
    assert!(error.contains("wedge.deadrise_deg"), "{error}");
    let (deadrise, count) = inspect(&app, |run| {
        (
            run.case().wedge.as_ref().map(|w| w.deadrise_deg),
            run.sim().particles().len(),
        )
    });
    assert_eq!(deadrise, Some(30.0));
    assert_eq!(count, count_30);
}

#[test]
fn load_replaces_the_case() {
    let mut app = coarse_app();
    app.update();
    let mut case = app.world().resource::<SimRun>().case().clone();
    case.solver.l0 = 0.025;
    app.world_mut().write_message(SimCommand::Load {
        case: Box::new(case),
        source: "modified".into(),
    });
    update_until(&mut app, "the rebuild", |app| {
        app.world().resource::<Rebuilds>().0 > 0
    });
    let run = app.world().resource::<SimRun>();
    assert_eq!(run.case().solver.l0, 0.025);
    assert_eq!(run.source(), "modified");
    assert_eq!(app.world().resource::<Rebuilds>().0, 1);
    let (l0, source) = inspect(&app, |run| (run.sim().l0(), run.source().to_string()));
    assert_eq!((l0, source.as_str()), (0.025, "modified"));
}

/// "Save case…" writes `to_toml()`; "Open case…" must read it back unchanged.
#[test]
fn saved_case_opens_again() {
    let case = CaseFile::parse(
        DEFAULT_CASE,
        DEFAULT_CASE_NAME,
        &["solver.courant=0.15".into()],
    )
    .expect("valid");
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("saved.toml");
    std::fs::write(&path, case.to_toml()).expect("writable");
    let back = CaseFile::load(&path, &[]).expect("the saved case loads");
    assert_eq!(back, case);
}

/// A drop from the top of the panel's range must still reach the water
/// before the run ends: the case's 0.5 s would stop a 2 m drop mid-air
/// (its fall takes 0.64 s).
#[test]
fn a_high_drop_runs_past_its_impact() {
    let case = CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &[]).expect("valid");
    assert_eq!(case.case.end_time, 0.5);
    let high =
        mps_lab::app::case_with_drop(&case, &drop_request(45.0, 2.0), "test").expect("valid drop");
    let fall = (2.0 * 2.0 / case.fluid.gravity).sqrt();
    assert!((high.case.end_time - (fall + mps_lab::app::AFTER_IMPACT)).abs() < 1e-12);
    // 0.02 m: impact at 0.064 s, 0.4 s later is still before the case's 0.5 s.
    let low =
        mps_lab::app::case_with_drop(&case, &drop_request(45.0, 0.02), "test").expect("valid drop");
    assert_eq!(
        low.case.end_time, 0.5,
        "a short drop keeps the case's end time"
    );
}
