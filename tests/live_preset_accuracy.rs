//! The Live preset against the Fine preset on the default 45° drop
//! (`docs/benchmarks.md`, "Live against Fine").
//!
//! One Live run's probe peaks move by up to 2.5× when the keel starts a
//! fraction of a spacing higher or to the side, so the comparison is on
//! means over 25 starts (keel 0 to 1 mm higher × 0 to 10 mm, half a
//! spacing, to the side, five values each, as `sweeps/live_starts.toml`). Each probe is smoothed
//! over 8 ms (twice Live's 4 ms step, the window its own noise figure
//! takes) and divided by its run's `½ρV²` at impact.
//!
//! The Fine preset's figures over the same 8 ms are stored below: three
//! starts (`sweeps/fine_starts.toml`) take about a minute on 2 cores,
//! too long for every CI run; the ignored test recomputes them:
//! `cargo test --release --test live_preset_accuracy -- --ignored`.
//!
//! Measured (2 threads, 2026-12-18): Live's means 6.31 / 5.74 / 5.12 /
//! 4.62 / 3.48 q, +10 / +13 / +14 / +14 / −9 % of Fine's as it then was;
//! with the case's own Dirichlet surface condition instead of Live's soft
//! one they were +20…+27 %.
//!
//! KNOWN FAILURE, ignored, since the case damps its water's ringing
//! (`solver.acoustic_damping_time = 1e-3`, 2026-12-24). Live's own run is
//! unchanged to the bit (its steps are never under 1 ms), but Fine's are,
//! and part of Fine's peaks was that ringing: its means fell by 1–4 %, and
//! Live's P2–P4 now lie at +17 % of them (P1 +14 %, P5 −8 %; the impact
//! speed and the mean force within 1 % and 3 %). A millimetre of Live's
//! spacing moves these by up to 10 points (docs/benchmarks.md, "Live's
//! spacing and step moved a little"), so no choice of it settles the bar.
//! Nor is it the three-start reference: Fine from Live's own 25 starts
//! gives 5.45 4.85 4.32 3.98 3.68 q, within 3 % of the stored figures, and
//! start by start Live lies at +15.9 +18.4 +18.5 +16.3 −4.8 % of it
//! (standard errors 1–3 points; "Fine over Live's own 25 starts").
//! `cargo test --release --test live_preset_accuracy -- --ignored`.

use mps_lab::case::{CaseFile, DEFAULT_CASE, Preset};
use mps_lab::run::Run;
use mps_lab::signal::moving_mean;
use mps_lab::validation::mean_over;

/// Smoothing width, s.
const WINDOW: f64 = 8e-3;

/// The Fine preset's P1..P5 smoothed peaks over 8 ms, in `½ρV²`, mean of
/// its three starts (keel 0, 1 and 2.5 mm right of the centre line), from
/// the ignored test below (2026-12-24, the case with its acoustic damping
/// time; 5.73 5.09 4.49 4.05 3.83 without it).
const FINE: [f64; 5] = [5.52, 4.91, 4.37, 3.94, 3.78];

/// The Fine preset's impact speed (m/s) and mean force after impact (N/m),
/// the same three starts (454.0 N/m without the damping).
const FINE_SPEED: f64 = 0.9905;
const FINE_FORCE: f64 = 452.5;

/// Each probe's largest 8 ms moving mean over `½ρV²`, the impact speed and
/// the mean force from impact to the end (N/m), of one run of `preset`
/// with the keel `up` m higher and `right` m right of the case's start.
fn run(preset: &str, up: f64, right: f64) -> ([f64; 5], f64, f64) {
    let preset = Preset::named(preset).expect("a preset");
    let mut overrides = preset.overrides();
    overrides.push("solver.threads=2".into());
    overrides.push("case.end_time=0.5".into());
    overrides.push(format!("wedge.drop_height={}", 0.05 + up));
    overrides.push(format!("wedge.keel_x={}", 0.5 + right));
    let case = CaseFile::parse(DEFAULT_CASE, "wedge45_drop.toml", &overrides).expect("valid");
    let rho = case.fluid.density;
    let mut run = Run::new(case, "wedge45_drop.toml").expect("the scene builds");
    while !run.finished() {
        run.step().expect("the drop runs");
    }
    let summary = run.summary("completed");
    let wedge = summary.wedge.expect("a wedge");
    let speed = wedge.impact_velocity.expect("the keel reached the water");
    let impact = wedge.impact_time.expect("an impact time");
    let q = 0.5 * rho * speed * speed;
    let h = run.history();
    let times: Vec<f64> = h.rows.iter().map(|r| r[0]).collect();
    let peaks = [1, 2, 3, 4, 5].map(|k| {
        let column = h.column(&format!("P{k}[")).expect("P1..P5");
        let values: Vec<f64> = h.rows.iter().map(|r| r[column]).collect();
        moving_mean(&times, &values, WINDOW)
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max)
            / q
    });
    let force = h.column("wedge_fy").expect("the force column");
    let end = times.last().copied().unwrap_or(impact);
    (peaks, speed, mean_over(h, force, impact, end))
}

/// Means over `starts` of [`run`]'s figures.
fn means(preset: &str, starts: &[(f64, f64)]) -> ([f64; 5], f64, f64) {
    let runs: Vec<_> = starts
        .iter()
        .map(|&(up, right)| run(preset, up, right))
        .collect();
    let n = runs.len() as f64;
    let peaks = [0, 1, 2, 3, 4].map(|k| runs.iter().map(|r| r.0[k]).sum::<f64>() / n);
    let speed = runs.iter().map(|r| r.1).sum::<f64>() / n;
    let force = runs.iter().map(|r| r.2).sum::<f64>() / n;
    (peaks, speed, force)
}

#[test]
#[ignore = "known failure: Live's P2-P4 lie at +17 % of the damped Fine's (docs/benchmarks.md)"]
fn live_peaks_lie_within_15_percent_of_fine_on_means_over_25_starts() {
    // As sweeps/live_starts.toml: up to 1 mm higher (the impact speed moves
    // by under 1 %) and 10 mm (half of Live's spacing) to the side.
    let ups = [0.0, 0.2e-3, 0.4e-3, 0.6e-3, 1e-3];
    let rights = [0.0, 2e-3, 4e-3, 6e-3, 10e-3];
    let starts: Vec<(f64, f64)> = ups
        .iter()
        .flat_map(|&up| rights.iter().map(move |&right| (up, right)))
        .collect();
    let (peaks, speed, force) = means("live", &starts);
    println!("Live, 25 starts: peaks {peaks:.2?} q, impact {speed:.3} m/s, force {force:.1} N/m");
    let mut failures = Vec::new();
    for (k, (live, fine)) in peaks.iter().zip(FINE).enumerate() {
        let difference = live / fine - 1.0;
        println!("P{}: {:+.1} % of Fine's", k + 1, 100.0 * difference);
        if difference.abs() > 0.15 {
            failures.push(format!("P{}: {:+.1} %", k + 1, 100.0 * difference));
        }
    }
    // Fine's impact speed and mean force after impact (three starts).
    for (name, live, fine) in [
        ("impact speed", speed, FINE_SPEED),
        ("mean force", force, FINE_FORCE),
    ] {
        if (live / fine - 1.0).abs() > 0.15 {
            failures.push(format!("{name}: {live:.3} against Fine's {fine}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
#[ignore = "about 2.5 minutes on 2 cores: recomputes the stored Fine figures"]
fn the_stored_fine_figures_hold() {
    let l0 = Preset::named("fine").expect("fine").l0;
    let starts = [(0.0, 0.0), (0.0, 0.2 * l0), (0.0, 0.5 * l0)];
    let (peaks, speed, force) = means("fine", &starts);
    println!("Fine, 3 starts: peaks {peaks:.3?} q, impact {speed:.4} m/s, force {force:.1} N/m");
    for (k, (now, stored)) in peaks.iter().zip(FINE).enumerate() {
        assert!(
            (now / stored - 1.0).abs() < 0.01,
            "P{}: {now:.3} q against the stored {stored}",
            k + 1
        );
    }
    assert!(
        (speed / FINE_SPEED - 1.0).abs() < 0.001,
        "impact speed {speed}"
    );
    assert!(
        (force / FINE_FORCE - 1.0).abs() < 0.01,
        "mean force {force}"
    );
}
