//! Numerical stability at the extremes of the panel's ranges: the flattest
//! (5°) and steepest (85°) wedges, and the highest drop (2 m, 6.3 m/s at
//! impact), at a coarse l0 = 0.02 m, through the impact.

use mps_lab::case::CaseFile;
use mps_lab::run::Run;

fn drop(deadrise: f64, height: f64, until: f64) -> Run {
    drop_in(deadrise, height, until, &[])
}

fn drop_in(deadrise: f64, height: f64, until: f64, extra: &[&str]) -> Run {
    let mut set = vec![
        "solver.l0=0.02".to_string(),
        format!("wedge.deadrise_deg={deadrise}"),
        format!("wedge.drop_height={height}"),
        format!("case.end_time={until}"),
        "wedge.probe_distances=[0.02]".to_string(),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    let case = CaseFile::load("cases/wedge45_drop.toml".as_ref(), &set).expect("case loads");
    let mut run = Run::new(case, "extremes").expect("scene builds");
    while !run.finished() {
        if let Err(e) = run.step() {
            panic!(
                "{deadrise}° from {height} m failed at t = {:.4} s: {e}",
                run.sim().time()
            );
        }
    }
    run
}

fn impact_speed(run: &Run) -> f64 {
    let summary = run.summary("completed");
    summary
        .wedge
        .and_then(|w| w.impact_velocity)
        .expect("the wedge reached the water")
}

#[test]
fn flat_5_degree_wedge_survives_the_slam() {
    let run = drop(5.0, 0.05, 0.2);
    assert!(impact_speed(&run) > 0.9);
    let v = run.sim().body().expect("wedge").velocity;
    assert!(v.is_finite() && v.abs() < 1.5, "velocity after slam {v}");
}

#[test]
fn steep_85_degree_wedge_enters_cleanly() {
    let run = drop(85.0, 0.05, 0.25);
    assert!(impact_speed(&run) > 0.9);
    assert!(
        run.sim().body().expect("wedge").keel.y < run.water_level(),
        "the wedge entered the water"
    );
}

#[test]
fn two_metre_drop_hits_at_6_3_m_per_s_and_stays_finite() {
    // Free fall from 2 m: sqrt(2 g h) = 6.26 m/s; run 0.1 s past impact.
    // The slam throws spray over the paper tank's 0.8 m walls (a particle
    // crossed the left wall top at 0.95 m, 0.06 s after impact, and left the
    // domain): the walls are raised to 1.6 m, out of the spray's reach in 0.1 s.
    let run = drop_in(30.0, 2.0, 0.74, &["tank.height=1.6"]);
    let v = impact_speed(&run);
    assert!(
        (v - (2.0f64 * 9.81 * 2.0).sqrt()).abs() < 0.05,
        "impact at {v} m/s"
    );
    let p = run.sim().particles();
    assert!(p.pressure.iter().all(|x| x.is_finite()));
}
