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
use mps_lab::run::ProbeHistory;
use mps_lab::validation::martin_moyce_front;

/// Relative error of Z at each tabulated T, the simulated clock anchored
/// at Z = 1.44, T = 1.19 (`mps_lab::validation`); and the shift applied.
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
    let history = ProbeHistory::parse_csv(&csv, "probes.csv").expect("probes.csv parses");
    let comparison = martin_moyce_front(&history, a, g).expect("the front covers T = 1.19..3");
    (comparison.points, comparison.shift)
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
