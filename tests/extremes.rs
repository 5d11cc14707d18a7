//! Numerical stability at the extremes of the panel's ranges: the flattest
//! (5°) and steepest (85°) wedges, and the highest drop (2 m, 6.3 m/s at
//! impact), at a coarse l0 = 0.02 m, through the impact.

mod common;

use mps_lab::case::CaseFile;
use mps_lab::mps::{ParticleKind, SimError};
use mps_lab::run::{Run, RunError};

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
        common::TWO_THREADS.to_string(),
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
    // crossed the left wall top at 0.95 m, 0.06 s after impact); here the walls
    // are raised to 1.6 m, out of the spray's reach in 0.1 s, so that all of
    // the water stays in the computation (the next test keeps the 0.8 m tank).
    let run = drop_in(30.0, 2.0, 0.74, &["tank.height=1.6"]);
    let v = impact_speed(&run);
    assert!(
        (v - (2.0f64 * 9.81 * 2.0).sqrt()).abs() < 0.05,
        "impact at {v} m/s"
    );
    let p = run.sim().particles();
    assert!(p.pressure.iter().all(|x| x.is_finite()));
}

#[test]
fn two_metre_drop_in_the_paper_tank_removes_its_spray_and_runs_on() {
    // The default case deletes fluid thrown out of the domain: the 2 m drop
    // into the paper's 0.8 m tank runs 0.4 s past impact (as the panel's Drop
    // does) and counts what it lost.
    let case = CaseFile::load(
        "cases/wedge45_drop.toml".as_ref(),
        &["solver.l0=0.02".to_string()],
    )
    .expect("case loads");
    let fluid_at_start = Run::new(case, "extremes")
        .expect("scene builds")
        .sim()
        .particles()
        .count(ParticleKind::Fluid);
    let run = drop(45.0, 2.0, 1.05);
    let removed = run.sim().removed_fluid();
    assert!(removed > 0, "no spray left the domain");
    assert!(
        removed < fluid_at_start / 20,
        "{removed} of {fluid_at_start} fluid particles lost"
    );
    let summary = run.summary("completed");
    assert_eq!(summary.particles.fluid_removed, removed);
    assert_eq!(summary.particles.fluid + removed, fluid_at_start);
    // The body's particles moved down with the deletions: still on its hull.
    let sim = run.sim();
    let body = sim.body().expect("wedge");
    for (k, i) in body.particle_range().enumerate() {
        assert!(sim.particles().kind[i].is_body());
        let expected = body.keel + body.shape.offsets[k];
        assert!((sim.particles().position[i] - expected).length() < 1e-9);
    }
}

#[test]
fn without_removal_spray_leaving_the_domain_fails_the_run() {
    let set: Vec<String> = [
        "solver.l0=0.02",
        "wedge.drop_height=2.0",
        "case.end_time=1.05",
        "solver.remove_escaped_fluid=false",
        common::TWO_THREADS,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let case = CaseFile::load("cases/wedge45_drop.toml".as_ref(), &set).expect("case loads");
    let mut run = Run::new(case, "extremes").expect("scene builds");
    let error = loop {
        match run.step() {
            Ok(_) if run.finished() => panic!("the spray never left the domain"),
            Ok(_) => {}
            Err(e) => break e.to_string(),
        }
    };
    assert!(error.contains("left the domain"), "{error}");
}

/// The case the issue found dying on one bad step (`courant = 1`,
/// `max_dt = 0.01` on the default drop) is redone with smaller steps, and
/// when those cannot save it, it stops with the diagnosis after them.
#[test]
fn a_courant_one_drop_is_retried_before_it_stops() {
    let set: Vec<String> = [
        "solver.courant=1",
        "solver.max_dt=0.01",
        "case.end_time=0.3",
        common::TWO_THREADS,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let case = CaseFile::load("cases/wedge45_drop.toml".as_ref(), &set).expect("case loads");
    let max_retries = case.solver.max_retries;
    let mut run = Run::new(case, "courant one").expect("scene builds");
    let outcome = loop {
        match run.step() {
            Ok(_) if run.finished() => break None,
            Ok(_) => {}
            Err(e) => break Some(e),
        }
    };
    match outcome {
        None => assert!(run.retry_summary().total > 0, "completed without a retry"),
        Some(RunError::Simulation(SimError::Unrecovered { retries, cause, .. })) => {
            assert_eq!(retries, max_retries);
            // Still at the failed step's start, with finite state to write.
            let p = run.sim().particles();
            assert!(p.position.iter().all(|x| x.is_finite()));
            assert!(run.summary("failed").retries.total >= max_retries);
            eprintln!("stopped at t = {:.4} s: {cause}", run.sim().time());
        }
        Some(other) => panic!("failed without retries: {other}"),
    }
}

/// A fast subset of the extremes matrix (`mps-lab --extremes-matrix`,
/// table in `docs/extremes.md`): the cheapest coarse cells of the design
/// complete or stop with a diagnosis, and a completed fall meets `√(2gh)`
/// at the surface and never gains energy.
#[test]
fn the_cheapest_cells_of_the_extremes_matrix_complete_or_are_diagnosed() {
    use mps_lab::extremes::{design, run_cell};
    let mut cells = design(60);
    cells.retain(|c| c.l0 == 0.02 && c.drop_height > 0.0 && c.drop_height <= 0.5);
    cells.truncate(3);
    assert!(!cells.is_empty());
    for cell in cells {
        let r = run_cell(cell, 2).expect("the case is valid");
        eprintln!("{}", r.markdown_row());
        if r.status == "completed" {
            let v = r.impact_speed.expect("the keel reached the water");
            assert!(
                (v / r.free_fall_speed - 1.0).abs() < 0.03,
                "{cell:?}: impact {v} against {}",
                r.free_fall_speed
            );
            let fallen = cell.mass_per_metre * 9.81 * cell.drop_height;
            assert!(
                r.energy_rise <= 0.05 * fallen,
                "{cell:?}: energy rose {}",
                r.energy_rise
            );
        } else {
            assert!(r.status.starts_with("failed: "), "{}", r.status);
            assert!(r.status.len() > 20, "no diagnosis: {}", r.status);
        }
    }
}
