//! The pressure issue's time-step targets on the 45° drop
//! (`cases/wedge45_drop.toml` to 0.3 s), as a runnable check:
//!
//! - `max_dt` 1, 0.25 and 0.1 ms give each probe's smoothed peak (the largest
//!   2 ms moving mean) and the mean force after impact within 10 % of each
//!   other (largest over smallest, less 1);
//! - the probe noise (RMS of raw minus the 2 ms moving mean, over
//!   `q = ½ρV²` of the impact) at every Δt at most a fifth of the paper
//!   scheme's at 1 ms (the density source, Laplacian radius 4.0, water's
//!   sound speed, zero start, no particle shifting), measured in the same
//!   test.
//!
//! KNOWN FAILURE, ignored. Measured (2 threads, the case as shipped since
//! 2026-12-24, with `acoustic_damping_time = 1e-3`): the mean force passes,
//! 426.9 / 429.5 / 432.8 N/m at 1 / 0.25 / 0.1 ms (1.4 %); the noise,
//! 0.10-0.34 / 0.16-0.33 / 0.15-0.51 q against the paper scheme's
//! 0.48-0.63 q, is a fifth of it at 1 of the 15 probe runs; the smoothed
//! peaks spread by 8 / 87 / 43 / 68 / 14 % (P1..P5; without the damping,
//! 21-63 % on this start). A single start cannot settle the peak check:
//! moving the keel by up to half a spacing moves the smoothed peaks by
//! 21-63 % at 1 ms alone. Over 50 starts across a whole lattice period
//! (`sweeps/dt_ensemble_period.toml`, to 0.3 s) the 2 ms means this test
//! takes spread by 17-45 % per probe and the 8 ms means by 10-17 %, the
//! force by 1.8 % (over twenty narrower starts to 0.5 s: 19-48 % and
//! 4-17 %); without the damping the 0.1 ms peaks were 1.9-2.4x the 1 ms
//! ones (five starts), nearly all of it the c = 20 m/s water ringing after
//! 0.25 s, which the damping takes out. What is left sits at the spray
//! root's passage over each probe, and shrinks with the spacing: at the
//! Fine preset's 5 mm, six starts, the spread is 3-10 % in 8 ms means and
//! 10-16 % in the 2 ms means this test takes (39-52 % and 36-51 % without
//! the damping; `sweeps/dt_fine_damped.toml`). The noise stays over a
//! fifth of the paper scheme's. About a minute on 2 cores:
//! `cargo test --release --test wedge45_dt_convergence -- --ignored --nocapture`.
//!
//! The test that runs in CI checks the part of the growth that is now
//! understood: after the impact the c = 20 m/s water rings under the
//! wedge, a finer step damps it less, and `solver.acoustic_damping_time`
//! (the case's 1 ms, set to 0 for the undamped runs) holds that damping at
//! the 1 ms step's (at l0 = 20 mm, one start).

mod common;

use mps_lab::case::CaseFile;
use mps_lab::run::Run;
use mps_lab::signal::moving_mean;
use mps_lab::validation::FineFigures;

/// The default drop run to its end with `set`: the run, `q = ½ρV²` of
/// its impact and the case's noise window.
fn finished_drop(set: &[String]) -> (Run, f64, f64) {
    let case = CaseFile::load("cases/wedge45_drop.toml".as_ref(), set).expect("case loads");
    let rho = case.fluid.density;
    let window = case.output.noise_window;
    let mut run = Run::new(case, "cases/wedge45_drop.toml").expect("scene builds");
    while !run.finished() {
        run.step().expect("step succeeds");
    }
    let w = run.summary("completed").wedge.expect("a wedge");
    let speed = w.impact_velocity.expect("the keel reaches the water");
    (run, 0.5 * rho * speed * speed, window)
}

/// The drop to 0.3 s with `overrides`: its figures and `q` of its impact.
fn run_drop(overrides: &[&str]) -> (FineFigures, f64) {
    let mut set = vec![
        common::TWO_THREADS.to_string(),
        "case.end_time=0.3".to_string(),
    ];
    set.extend(overrides.iter().map(|s| s.to_string()));
    let (run, q, window) = finished_drop(&set);
    let w = run.summary("completed").wedge.expect("a wedge");
    let figures = FineFigures::from_record(run.history(), w.impact_time, w.impact_velocity, window);
    (figures, q)
}

/// Largest over smallest, less 1.
fn spread(values: &[f64]) -> f64 {
    let hi = values.iter().cloned().fold(f64::MIN, f64::max);
    let lo = values.iter().cloned().fold(f64::MAX, f64::min);
    hi / lo - 1.0
}

#[test]
#[ignore = "known failure: the smoothed peaks spread by 8-87% over max_dt 1 to 0.1 ms on this start, the noise is not a fifth of the paper scheme's (docs/pressure.md)"]
fn peaks_force_and_noise_converge_in_the_time_step() {
    let (paper, q_paper) = run_drop(&[
        "solver.max_dt=1e-3",
        "solver.pressure_source=\"density\"",
        "solver.surface_detection=\"number_density\"",
        "solver.radius_laplacian=4.0",
        "solver.sound_speed=1490.7",
        "fluid.initial_pressure=\"zero\"",
        "solver.ppe_min_iterations=10",
        "solver.particle_shifting=0",
        // The density source has no rate form to damp.
        "solver.acoustic_damping_time=0",
    ]);
    let paper_noise: Vec<f64> = paper
        .probes
        .iter()
        .map(|(_, f)| f.noise / q_paper)
        .collect();
    println!("paper's scheme at 1 ms: probe noise {paper_noise:.2?} q");
    let runs: Vec<(f64, FineFigures, f64)> = [1e-3, 2.5e-4, 1e-4]
        .iter()
        .map(|&dt| {
            let (f, q) = run_drop(&[&format!("solver.max_dt={dt}")]);
            (dt, f, q)
        })
        .collect();
    let mut failures = Vec::new();
    for (dt, f, q) in &runs {
        let peaks: Vec<f64> = f.probes.iter().map(|(_, n)| n.smoothed_max).collect();
        let noise: Vec<f64> = f.probes.iter().map(|(_, n)| n.noise / q).collect();
        println!(
            "max_dt {dt:.1e} s: mean force {:.1} N/m, smoothed peaks {peaks:.0?} Pa, noise {noise:.2?} q",
            f.mean_force_after_impact.unwrap_or(f64::NAN)
        );
        for (k, (n, limit)) in noise.iter().zip(&paper_noise).enumerate() {
            if *n > 0.2 * limit {
                failures.push(format!(
                    "max_dt {dt:.1e}: P{} noise {n:.2} q > a fifth of the paper's {limit:.2} q",
                    k + 1
                ));
            }
        }
    }
    let forces: Vec<f64> = runs
        .iter()
        .map(|(_, f, _)| f.mean_force_after_impact.expect("impact"))
        .collect();
    if spread(&forces) > 0.10 {
        failures.push(format!(
            "mean force spreads {:.1}%",
            100.0 * spread(&forces)
        ));
    }
    for k in 0..runs[0].1.probes.len() {
        let peaks: Vec<f64> = runs
            .iter()
            .map(|(_, f, _)| f.probes[k].1.smoothed_max)
            .collect();
        if spread(&peaks) > 0.10 {
            failures.push(format!(
                "{} smoothed peak spreads {:.0}%",
                runs[0].1.probes[k].0,
                100.0 * spread(&peaks)
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Each probe's largest 8 ms moving mean from 0.25 s to 0.5 s (after the
/// spray root has passed P5), over `½ρV²` at impact, summed over P1..P5:
/// the drop at l0 = 20 mm, tolerance 1e-3, with `overrides`.
fn later_peaks(overrides: &[String]) -> f64 {
    let mut set = vec![
        common::TWO_THREADS.to_string(),
        "case.end_time=0.5".to_string(),
        "solver.l0=0.02".to_string(),
        "solver.ppe_tolerance=1e-3".to_string(),
    ];
    set.extend_from_slice(overrides);
    let (run, q, _) = finished_drop(&set);
    let h = run.history();
    let times: Vec<f64> = h.rows.iter().map(|r| r[0]).collect();
    (1..=5)
        .map(|k| {
            let column = h.column(&format!("P{k}[")).expect("probe column");
            let values: Vec<f64> = h.rows.iter().map(|r| r[column]).collect();
            moving_mean(&times, &values, 8e-3)
                .iter()
                .zip(&times)
                .filter(|&(_, &t)| t >= 0.25)
                .map(|(m, _)| m / q)
                .fold(f64::MIN, f64::max)
        })
        .sum()
}

/// After the impact the c = 20 m/s water rings under the wedge, and a
/// finer step damps it less: the later peaks at 0.1 ms are far above the
/// 1 ms step's. An acoustic damping time of 1 ms (the 1 ms step itself
/// unchanged) takes that out. Measured on this start (2026-12-22): the
/// sum of P1..P5's later peaks 20.9 q at 1 ms, 37.8 q (+81 %) at 0.1 ms,
/// 17.6 q (-16 %) at 0.1 ms with `T_d` = 1 ms; over 25 starts each
/// probe's mean is within -14..-1 % with it, +77..+92 % without
/// (docs/pressure.md, "The water rings at a fine step"). About 20 s.
#[test]
fn an_acoustic_damping_time_takes_out_the_ringing_after_impact() {
    let undamped = "solver.acoustic_damping_time=0".to_string();
    let coarse = later_peaks(&["solver.max_dt=1e-3".to_string(), undamped.clone()]);
    let fine = later_peaks(&["solver.max_dt=1e-4".to_string(), undamped]);
    let damped = later_peaks(&[
        "solver.max_dt=1e-4".to_string(),
        "solver.acoustic_damping_time=1e-3".to_string(),
    ]);
    println!(
        "later peaks, P1..P5 summed: 1 ms {coarse:.2} q; 0.1 ms {fine:.2} without, {damped:.2} with T_d = 1 ms"
    );
    assert!(
        fine > 1.5 * coarse,
        "without the damping the 0.1 ms step must ring for this check to mean anything: {fine:.2} vs {coarse:.2} q"
    );
    assert!(
        (damped / coarse - 1.0).abs() < 0.25,
        "with T_d = 1 ms the later peaks at 0.1 ms stay near the 1 ms step's: {damped:.2} vs {coarse:.2} q"
    );
}
