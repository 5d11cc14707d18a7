//! Dam break against Martin & Moyce (1952), n² = 2 (`docs/validation.md`
//! §2), through the same code path as
//! `mps-lab --no-window --case cases/dam_break.toml`.
//!
//! Resolution: a/l0 = 20 (l0 = 2.8575 mm, 800 fluid particles). The surge
//! front Z = x/a is read from `probes.csv`.
//!
//! The clock: Martin & Moyce could not record the instant the column was
//! released (their gate took time to lift), so their times are normalised
//! so that Z = 1.44 at T = 1.19. The simulated clock starts at the release;
//! it is anchored the same way (shifted so that the simulated front reaches
//! Z = 1.44 at T = 1.19) and the front compared over T ∈ [1.19, 3].
//! Unanchored, every MPS code measured leads by 15-21% at T ≈ 1.2.

mod common;

use mps_lab::app::headless::{HeadlessOptions, run_headless};
use mps_lab::case::CaseFile;

/// Martin & Moyce, Table 2 (n² = 2), T from 1.0 to 3.0.
const MARTIN_MOYCE: [(f64, f64); 11] = [
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
    (2.65, 3.22),
    (2.83, 3.44),
    (2.98, 3.67),
];

/// Relative error of Z at each tabulated T, the simulated clock anchored
/// at Z = 1.44, T = 1.19; and the shift applied.
fn front_errors() -> (Vec<(f64, f64, f64)>, f64) {
    let case = CaseFile::load(
        "cases/dam_break.toml".as_ref(),
        &[common::TWO_THREADS.to_string()],
    )
    .expect("case loads");
    let a = case.fluid_blocks[0].x_max;
    let g = case.fluid.gravity;
    let out = tempfile::tempdir().expect("temp dir");
    let options = HeadlessOptions {
        case,
        source: "cases/dam_break.toml".into(),
        out_dir: out.path().to_path_buf(),
        progress: false,
        vtk_interval: None,
        handle_ctrl_c: false,
        checkpoint_every: None,
        resume: false,
    };
    run_headless(options).expect("dam break runs");
    let csv = std::fs::read_to_string(out.path().join("probes.csv")).expect("probes.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let front = header
        .iter()
        .position(|c| c.starts_with("front"))
        .expect("front column");
    let scale = (2.0 * g / a).sqrt();
    let samples: Vec<(f64, f64)> = lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            (v[0] * scale, v[front] / a)
        })
        .collect();
    // The simulated T at which the front first reaches Z = 1.44.
    let k = samples
        .iter()
        .position(|s| s.1 >= 1.44)
        .expect("the front reaches Z = 1.44");
    let (t0, z0) = samples[k - 1];
    let (t1, z1) = samples[k];
    let t_anchor = t0 + (t1 - t0) * (1.44 - z0) / (z1 - z0);
    let shift = 1.19 - t_anchor;
    let errors = MARTIN_MOYCE
        .iter()
        .map(|&(t, z_exp)| {
            let k = samples
                .iter()
                .position(|s| s.0 + shift >= t)
                .expect("run reaches T");
            let (t0, z0) = samples[k - 1];
            let (t1, z1) = samples[k];
            let z = z0 + (z1 - z0) * (t - shift - t0) / (t1 - t0);
            (t, z, z / z_exp - 1.0)
        })
        .collect();
    (errors, shift)
}

fn report(errors: &[(f64, f64, f64)]) -> f64 {
    let rms = (errors.iter().map(|e| e.2 * e.2).sum::<f64>() / errors.len() as f64).sqrt();
    for (t, z, e) in errors {
        println!("T = {t:.2}: Z = {z:.3} ({:+.1}%)", e * 100.0);
    }
    println!("RMS relative error over T = 1.19..3: {:.1}%", rms * 100.0);
    rms
}

/// Anchored, the front is within 6% of Martin & Moyce at every tabulated
/// T in [1.19, 3] (measured: within 5%).
#[test]
fn anchored_surge_front_within_6_percent_from_t_1_19_to_3() {
    let (errors, shift) = front_errors();
    println!("clock shifted by {shift:+.3} in T to put Z = 1.44 at T = 1.19");
    report(&errors);
    for (t, z, e) in &errors {
        assert!(
            e.abs() < 0.06,
            "T = {t}: Z = {z:.3} is {:+.1}% off Martin & Moyce (anchored)",
            e * 100.0
        );
    }
}
