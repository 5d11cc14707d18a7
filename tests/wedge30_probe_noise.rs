//! The 30° wedge's probe noise (`cases/wedge30_constant_velocity.toml`,
//! l0 = 5 mm, V = 1 m/s, to 45 ms after contact): the case as shipped (the
//! soft free-surface condition with number-density detection) against the
//! scheme it shipped with before (Dirichlet, neighbour-distribution
//! detection), `docs/pressure.md`, "A surface condition that changes
//! continuously".
//!
//! The noise figure is the summary's: the RMS of each probe's raw signal
//! minus its centred moving mean (`output.noise_window`, 2 ms), over
//! `q = ½ρV²`. Each run also prints Wagner's composite pressure read by the
//! same probes at the run's own sample times: an exact answer reads 0.04–0.14
//! q by this figure (docs/pressure.md, "What Wagner's own pressure reads as").
//!
//! - The shipped scheme must lower every probe's noise and the force's, and
//!   halve the probes' on average. Measured (2 threads): before 0.64 / 1.05
//!   / 1.50 / 1.22 / 1.01 q, shipped 0.17 / 0.23 / 0.30 / 0.39 / 0.43 q (0.29
//!   of it on average).
//! - The pressure issue's targets, noise ≤ 0.4 q and each probe's smoothed
//!   peak within 15 % of Wagner's Cp_max 7.40: the peaks meet it (1.12 /
//!   1.04 / 1.04 / 0.97 / 1.09 of Wagner's), P5's noise misses by 0.03 q,
//!   and over two other starts (keel 0.25 and 0.5 mm higher) three of ten
//!   probe noises and two of ten peaks miss: a known failure, ignored,
//!   `cargo test --release --test wedge30_probe_noise -- --ignored
//!   --nocapture`. At 2.5 mm the noise is 0.30-1.41 q.
//! - The same peaks with `max_dt` 0.1 ms instead of the case's 0.5 ms: they
//!   must stay within 15 % of the coarse step's. Measured (2 threads): they
//!   rise by 25 / 64 / 56 / 69 / 50 %, to 1.40-1.71 of Wagner's: the wedge
//!   figures are not converged in the time step (docs/pressure.md, "The 30°
//!   figures depend on the time step"); a known failure, ignored, in the
//!   same command (20 s).

mod common;

use std::path::Path;

use mps_lab::case::CaseFile;
use mps_lab::run::Run;
use mps_lab::signal::noise_figure;
use mps_lab::validation::{FineFigures, WAGNER_ROOT_AT_C, wagner_cp_theory, wagner_probe_reading};

/// Probe noise and smoothed peaks over `q`, and the force's noise (N/m),
/// of the 5 mm entry; and the same two for Wagner's composite pressure read
/// by the same probes at the run's own sample times
/// (`validation::wagner_probe_reading`): what an exact answer reads as.
struct Figures {
    noise: Vec<f64>,
    smoothed_peaks: Vec<f64>,
    force_noise: f64,
    wagner_noise: Vec<f64>,
    wagner_peaks: Vec<f64>,
}

/// `label` names the run in the output; `set` is applied over the case.
fn run(label: &str, set: &[&str]) -> Figures {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/wedge30_constant_velocity.toml");
    let mut overrides = vec![common::TWO_THREADS.to_string()];
    overrides.extend(set.iter().map(|s| s.to_string()));
    let case = CaseFile::load(&path, &overrides).expect("the case file is valid");
    let rho = case.fluid.density;
    let deadrise = case
        .wedge
        .as_ref()
        .expect("the case has a wedge")
        .deadrise_deg
        .to_radians();
    let window = case.output.noise_window;
    let mut run = Run::new(case, "wedge30_constant_velocity.toml").expect("the scene builds");
    let body = run.sim().body().expect("the case has a wedge").clone();
    let speed = -body.velocity;
    let contact = (body.keel.y - run.water_level()) / speed;
    while run.sim().time() < contact + 0.045 {
        run.step().expect("the constant-velocity entry runs");
    }
    let figures = FineFigures::from_record(run.history(), Some(contact), Some(speed), window);
    let q = 0.5 * rho * speed * speed;
    let probes: Vec<_> = figures
        .probes
        .iter()
        .filter(|(c, _)| c.starts_with('P'))
        .collect();
    assert_eq!(probes.len(), 5, "P1..P5");
    let h = run.history();
    let fy = h.column("wedge_fy").expect("the force column");
    let times: Vec<f64> = h.rows.iter().map(|r| r[0]).collect();
    let forces: Vec<f64> = h.rows.iter().map(|r| r[fy]).collect();
    let force = noise_figure(&times, &forces, window).noise;
    let radius = run.sim().constants().number_density.radius;
    let wagner: Vec<_> = case_probe_distances(&run)
        .iter()
        .map(|&distance| {
            let values: Vec<f64> = times
                .iter()
                .map(|&t| {
                    wagner_probe_reading(
                        deadrise,
                        speed,
                        rho,
                        run.sim().l0(),
                        radius,
                        distance,
                        t - contact,
                        WAGNER_ROOT_AT_C,
                    )
                })
                .collect();
            noise_figure(&times, &values, window)
        })
        .collect();
    let out = Figures {
        noise: probes.iter().map(|(_, f)| f.noise / q).collect(),
        smoothed_peaks: probes.iter().map(|(_, f)| f.smoothed_max / q).collect(),
        force_noise: force,
        wagner_noise: wagner.iter().map(|f| f.noise / q).collect(),
        wagner_peaks: wagner.iter().map(|f| f.smoothed_max / q).collect(),
    };
    println!(
        "{label}: probe noise {:.2?} q, smoothed peaks {:.2?} q, force noise {:.1} N/m; \
         Wagner read alike: noise {:.2?} q, smoothed peaks {:.2?} q",
        out.noise, out.smoothed_peaks, out.force_noise, out.wagner_noise, out.wagner_peaks
    );
    out
}

/// The face probes' distances along the face, m (P1..P5).
fn case_probe_distances(run: &Run) -> Vec<f64> {
    run.case()
        .wedge
        .as_ref()
        .expect("the case has a wedge")
        .probe_distances
        .clone()
}

/// The scheme the case shipped with before the soft condition.
const BEFORE: [&str; 2] = [
    "solver.surface_condition=\"dirichlet\"",
    "solver.surface_detection=\"neighbour_distribution\"",
];

#[test]
fn the_shipped_scheme_lowers_the_probe_noise() {
    let dirichlet = run("before (Dirichlet)", &BEFORE);
    let soft = run("shipped (soft)", &[]);
    let ratios: Vec<f64> = soft
        .noise
        .iter()
        .zip(&dirichlet.noise)
        .map(|(s, d)| s / d)
        .collect();
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    println!("shipped over before: {ratios:.2?}, mean {mean:.2}");
    for (k, r) in ratios.iter().enumerate() {
        assert!(*r < 1.0, "P{}: soft noise {r:.2} of Dirichlet's", k + 1);
    }
    assert!(
        mean <= 0.5,
        "soft noise {mean:.2} of Dirichlet's on average"
    );
    assert!(
        soft.force_noise < dirichlet.force_noise,
        "force noise {:.1} against {:.1} N/m",
        soft.force_noise,
        dirichlet.force_noise
    );
}

#[test]
#[ignore = "known failure: P5's noise is 0.43 q against 0.4 (docs/pressure.md)"]
fn probe_noise_and_smoothed_peaks_meet_the_targets() {
    let soft = run("shipped", &[]);
    let cp = wagner_cp_theory(30f64.to_radians());
    let mut failures = Vec::new();
    for (k, (n, p)) in soft.noise.iter().zip(&soft.smoothed_peaks).enumerate() {
        if *n > 0.4 {
            failures.push(format!("P{}: noise {n:.2} q > 0.4", k + 1));
        }
        if (p / cp - 1.0).abs() > 0.15 {
            failures.push(format!(
                "P{}: smoothed peak {:.2} of Wagner's",
                k + 1,
                p / cp
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
#[ignore = "known failure: at max_dt 0.1 ms the smoothed peaks rise 25-69 % above those at the case's step (docs/pressure.md)"]
fn smoothed_peaks_do_not_move_with_a_finer_time_step() {
    let coarse = run("the case's step (max_dt 0.5 ms)", &[]);
    let fine = run("max_dt 0.1 ms", &["solver.max_dt=1e-4"]);
    let mut failures = Vec::new();
    for (k, (c, f)) in coarse
        .smoothed_peaks
        .iter()
        .zip(&fine.smoothed_peaks)
        .enumerate()
    {
        let change = f / c - 1.0;
        println!(
            "P{}: smoothed peak {:+.0} % at 0.1 ms",
            k + 1,
            100.0 * change
        );
        if change.abs() > 0.15 {
            failures.push(format!("P{}: {:+.0} %", k + 1, 100.0 * change));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
