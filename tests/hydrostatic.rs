//! Still water settles to hydrostatic pressure (`docs/validation.md` §1).
//!
//! `cases/hydrostatic.toml`: water H = 0.3 m deep in a 0.4 m tank, l0 = 0.01 m
//! (30 particle layers), run 1.5 s, at Δt ≤ 1 ms and at Δt ≤ 0.25 ms: a
//! finer step must not make the pressure noisier. Checks: the bottom-centre
//! pressure averaged over the last 0.2 s is within 1% of ρ g H; the RMS
//! deviation of the particle pressures from ρ g (H - y) over the interior
//! fluid, relative to ρ g H, at most 3%; no particle leaves the tank.

mod common;

use mps_lab::case::CaseFile;
use mps_lab::mps::ParticleKind;
use mps_lab::run::Run;
use mps_lab::validation::{hydrostatic_error, hydrostatic_rms, rms};

/// Settles the tank at `max_dt` (s) and checks it; the measured figures
/// for this case's schemes (mixed source, neighbour-distribution surface,
/// Laplacian radius 2.1 l0) are in each test's comment.
fn settles_to_rho_g_h(max_dt: f64) {
    let case = CaseFile::load(
        "cases/hydrostatic.toml".as_ref(),
        &[
            common::TWO_THREADS.to_string(),
            format!("solver.max_dt={max_dt}"),
        ],
    )
    .expect("case loads");
    let rho = case.fluid.density;
    let g = case.fluid.gravity;
    let depth = case.fluid_blocks[0].y_max;
    let width = case.tank.width;
    let end = case.case.end_time;
    let scored = case.clone();
    let mut run = Run::new(case, "cases/hydrostatic.toml").expect("scene builds");

    // RMS deviation sampled every 10 steps over the last 0.2 s.
    let mut rms_samples = Vec::new();
    while !run.finished() {
        run.step().expect("step succeeds");
        let sim = run.sim();
        if sim.time() > end - 0.2 && sim.steps().is_multiple_of(10) {
            rms_samples.push(hydrostatic_rms(sim, rho, g, depth));
        }
    }

    let history = run.history();
    let column = history.column("p_bottom").expect("p_bottom probe");
    let window: Vec<f64> = history
        .rows
        .iter()
        .filter(|r| r[0] > end - 0.2)
        .map(|r| r[column])
        .collect();
    let mean_bottom = window.iter().sum::<f64>() / window.len() as f64;
    let expected = rho * g * depth;
    let error = mean_bottom / expected - 1.0;
    let rms = rms_samples.iter().sum::<f64>() / rms_samples.len() as f64;
    println!(
        "max_dt {max_dt} s: bottom pressure over the last 0.2 s: {mean_bottom:.1} Pa vs rho g H = {expected:.1} Pa ({:+.2}%); \
         RMS deviation from rho g (H - y): {:.2}% of rho g H",
        error * 100.0,
        rms * 100.0
    );
    assert!(
        error.abs() < 0.01,
        "bottom pressure off by {:.2}%",
        error * 100.0
    );
    assert!(
        rms <= 0.03,
        "RMS pressure noise {:.1}% of rho g H",
        rms * 100.0
    );

    // The sweep's measure (the hydrostatic_deviation probe, every step)
    // agrees with the sampled one.
    let probe = hydrostatic_error(run.history(), &scored).expect("p_dev probe");
    assert!(
        (probe - rms).abs() < 0.005,
        "probe figure {probe} vs sampled {rms}"
    );

    let sim = run.sim();
    let p = sim.particles();
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid {
            let x = p.position[i];
            assert!(
                x.x > 0.0 && x.x < width && x.y > 0.0 && x.y < depth * 1.2,
                "fluid particle {i} left the water body: {x}"
            );
        }
    }
}

/// Measured: RMS 0.62%, bottom -0.53% (the paper's density source: 9-12%).
#[test]
fn hydrostatic_tank_settles_at_1_ms() {
    settles_to_rho_g_h(1e-3);
}

/// Measured: RMS 1.03%, bottom -0.58% (the paper's density source: 58%).
#[test]
fn hydrostatic_tank_settles_at_0_25_ms() {
    settles_to_rho_g_h(2.5e-4);
}

/// The bottom-centre pressure over `ρgH`, `(t, p)` at every recorded step
/// after the start, over the first 0.4 s of the tank with the wedge cases'
/// artificial sound speed (c = 20 m/s) and `overrides` besides.
fn bottom_pressure_series_at_c_20(overrides: &[String]) -> Vec<(f64, f64)> {
    let mut set = vec![
        common::TWO_THREADS.to_string(),
        "solver.sound_speed=20".to_string(),
        "case.end_time=0.4".to_string(),
    ];
    set.extend_from_slice(overrides);
    let case = CaseFile::load("cases/hydrostatic.toml".as_ref(), &set).expect("case loads");
    let scale = case.fluid.density * case.fluid.gravity * case.fluid_blocks[0].y_max;
    let mut run = Run::new(case, "cases/hydrostatic.toml").expect("scene builds");
    while !run.finished() {
        run.step().expect("step succeeds");
    }
    let history = run.history();
    let column = history.column("p_bottom").expect("p_bottom probe");
    history
        .rows
        .iter()
        .skip(1)
        .map(|r| (r[0], r[column] / scale))
        .collect()
}

/// Bottom-centre pressure over `ρgH`, in 20 ms bins over the first 0.4 s,
/// of the tank at c = 20 m/s with the given `[fluid] initial_pressure`.
fn bottom_pressure_at_c_20(initial_pressure: &str) -> Vec<f64> {
    let series =
        bottom_pressure_series_at_c_20(&[format!("fluid.initial_pressure=\"{initial_pressure}\"")]);
    let mut bins = vec![(0.0, 0usize); 20];
    for (t, p) in series {
        let k = ((t / 0.02) as usize).min(19);
        bins[k].0 += p;
        bins[k].1 += 1;
    }
    bins.iter().map(|(s, n)| s / *n as f64).collect()
}

/// With c = 20 m/s a column started at zero pressure is dropped onto the
/// floor by gravity and rings at its quarter-wave period `4H/c` (60 ms
/// here); started at `ρg(H - y)`, pre-compressed to the equation of
/// state, it stays put. Measured: from zero the bins swing 0.55-1.59 ρgH;
/// hydrostatic, 0.97-1.00.
#[test]
fn a_hydrostatic_start_does_not_ring_at_c_20() {
    let still = bottom_pressure_at_c_20("hydrostatic");
    let ringing = bottom_pressure_at_c_20("zero");
    println!("hydrostatic start: {still:.2?}\nzero start:        {ringing:.2?}");
    for (k, b) in still.iter().enumerate() {
        assert!(
            (b - 1.0).abs() < 0.05,
            "hydrostatic start, bin {k} (from {} ms): bottom at {b:.3} of rho g H",
            20 * k
        );
    }
    let swing = ringing.iter().fold(0.0f64, |m, b| m.max((b - 1.0).abs()));
    assert!(
        swing > 0.3,
        "the zero start must ring for this check to mean anything: {swing:.2}"
    );
}

/// RMS of the bottom-centre pressure about its mean over 0.2-0.4 s, over
/// `ρgH`, of the tank at c = 20 m/s started at zero pressure (so the column
/// rings, see above), with the pure rate-form source (the mixed source at
/// γ = 0), at `max_dt` and `solver.acoustic_damping_time` = `damping`.
fn ring_down(max_dt: f64, damping: f64) -> f64 {
    let late: Vec<f64> = bottom_pressure_series_at_c_20(&[
        "solver.mixed_source_weight=0".to_string(),
        "fluid.initial_pressure=\"zero\"".to_string(),
        format!("solver.max_dt={max_dt:e}"),
        format!("solver.acoustic_damping_time={damping:e}"),
    ])
    .into_iter()
    .filter(|&(t, _)| t >= 0.2)
    .map(|(_, p)| p)
    .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    rms(late.iter().map(|p| p - mean))
}

/// The implicit step damps the column's ringing by about its own length
/// per unit time, so at 0.25 ms the ringing outlives the one at 1 ms; an
/// acoustic damping time of 1 ms adds a bulk viscosity `ρc²(T_d - Δt)`
/// to the shorter step, and the ring-down is the 1 ms step's again.
/// Measured (2026-12-22): 0.123 at 1 ms; at 0.25 ms 0.369 without, 0.133
/// with. With the mixed source's density part as the cases have it
/// (γ = 0.01), a spring on the particles' positions whose weight grows as
/// the step shrinks, the damping does not reach the column's ringing:
/// 0.210 at 1 ms, at 0.25 ms 0.522 without and 0.491 with (1 thread)
/// (docs/pressure.md, "The water rings at a fine step").
#[test]
fn an_acoustic_damping_time_holds_the_ring_down_as_the_step_shrinks() {
    let coarse = ring_down(1e-3, 1e-3);
    let fine = ring_down(2.5e-4, 0.0);
    let damped = ring_down(2.5e-4, 1e-3);
    println!(
        "ringing RMS over 0.2-0.4 s: 1 ms {coarse:.3}; 0.25 ms {fine:.3} without, {damped:.3} with T_d = 1 ms"
    );
    assert!(
        fine > 2.0 * coarse,
        "the finer step must ring longer for this check to mean anything: {fine:.3} vs {coarse:.3}"
    );
    assert!(
        (damped / coarse - 1.0).abs() < 0.2,
        "with T_d = 1 ms the 0.25 ms step rings down as the 1 ms step: {damped:.3} vs {coarse:.3}"
    );
}
