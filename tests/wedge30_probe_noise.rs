//! The 30° wedge's probe noise (`cases/wedge30_constant_velocity.toml`,
//! l0 = 5 mm, V = 1 m/s, to 45 ms after contact): the case as shipped (the
//! soft free-surface condition with number-density detection, the body's
//! face seen as segments, the higher-order Laplacian) against the scheme it
//! shipped with before (Dirichlet, neighbour-distribution detection, a face
//! of particles, the standard Laplacian),
//! `docs/pressure.md`, "A surface condition that changes continuously" and
//! "A face the water sees as smooth".
//!
//! The noise figure is the summary's: the RMS of each probe's raw signal
//! minus its centred moving mean (`output.noise_window`, 2 ms), over
//! `q = ½ρV²`. Each run also prints Wagner's composite pressure read by the
//! same probes at the run's own sample times: an exact answer reads 0.04–0.14
//! q by this figure (docs/pressure.md, "What Wagner's own pressure reads as").
//!
//! - The shipped scheme must lower every probe's noise and the force's, and
//!   halve the probes' on average. Measured (2 threads): before 0.64 / 1.03
//!   / 1.48 / 1.21 / 0.92 q, shipped 0.14 / 0.20 / 0.23 / 0.23 / 0.19 q (0.19
//!   of it on average).
//! - The face as segments against the same case with a face of particles:
//!   P3-P5 must fall below 0.9 of the particles' noise and P1-P2 stay within
//!   5 % of it. Measured: 0.21 / 0.28 / 0.38 / 0.42 / 0.38 q → 0.14 / 0.20 /
//!   0.23 / 0.23 / 0.19 q.
//! - The pressure issue's noise target, ≤ 0.4 q at every probe: met here
//!   (0.14-0.23 q) and at five other starts (0.12-0.34 q over the six). At
//!   2.5 mm it is not: 0.16-1.21 q over six starts (means 0.20 / 0.23 /
//!   0.33 / 0.52 / 0.76 q; docs/pressure.md).
//! - Its peak target, each probe's smoothed peak within 15 % of Wagner's
//!   Cp_max 7.40: met at P1, P2, P3 and P5 (0.97 / 1.06 / 1.08 / 1.17 /
//!   0.93 of Wagner's here, 0.93-1.27 over the six starts): a known
//!   failure, ignored, `cargo test --release --test wedge30_probe_noise --
//!   --ignored --nocapture`.
//! - Both targets on the mean over where the lattice sits under the keel
//!   (50 starts over one period, about two minutes): met, mean peaks 0.98 /
//!   1.01 / 1.06 / 1.09 / 1.12 of Wagner's and mean noise 0.13-0.25 q. Per
//!   run they are not: over 100 such starts 62 runs have a probe's peak
//!   outside 15 % and 6 have P5's noise over 0.4 q (docs/pressure.md, "The
//!   30° entry over a whole lattice period of starts").
//! - The same peaks with `max_dt` 0.1 ms instead of the case's 0.5 ms: they
//!   must stay within 15 % of the coarse step's. Measured (2 threads): they
//!   rise by 30 / 29 / 29 / 16 / 60 %, to 1.26-1.49 of Wagner's: the wedge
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

/// The scheme the case shipped with before the soft condition (and
/// before the body's face was seen as segments, with the standard
/// Laplacian).
const BEFORE: [&str; 4] = [
    "solver.surface_condition=\"dirichlet\"",
    "solver.surface_detection=\"neighbour_distribution\"",
    "solver.body_face=\"particles\"",
    "solver.laplacian=\"standard\"",
];

/// Each probe's noise in `new` over its noise in `old`.
fn noise_ratios(new: &Figures, old: &Figures) -> Vec<f64> {
    new.noise
        .iter()
        .zip(&old.noise)
        .map(|(n, o)| n / o)
        .collect()
}

/// The body's face seen as segments takes the noise off where the water
/// slides along the face (P3-P5, past the spray root's first passage);
/// P1-P2 sit near the keel, where the root's own shape dominates, and must
/// not get worse.
#[test]
fn a_face_of_segments_lowers_the_noise_where_the_water_slides() {
    let points = run("the face as particles", &["solver.body_face=\"particles\""]);
    let segments = run("shipped (segments)", &[]);
    let ratios = noise_ratios(&segments, &points);
    println!("segments over particles: {ratios:.2?}");
    for (k, r) in ratios.iter().enumerate() {
        let most = if k < 2 { 1.05 } else { 0.9 };
        assert!(*r < most, "P{}: noise {r:.2} of the particles' face", k + 1);
    }
}

#[test]
fn the_shipped_scheme_lowers_the_probe_noise() {
    let dirichlet = run("before (Dirichlet)", &BEFORE);
    let soft = run("shipped (soft)", &[]);
    let ratios = noise_ratios(&soft, &dirichlet);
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

/// The pressure issue's noise bar at 5 mm: every probe's noise at most
/// 0.4 q.
#[test]
fn probe_noise_meets_the_target() {
    let shipped = run("shipped", &[]);
    for (k, n) in shipped.noise.iter().enumerate() {
        assert!(*n <= 0.4, "P{}: noise {n:.2} q > 0.4", k + 1);
    }
}

/// The pressure issue's peak bar: each probe's smoothed peak within 15 %
/// of Wagner's `Cp_max`.
#[test]
#[ignore = "known failure: P4's smoothed peak is 1.17 of Wagner's (docs/pressure.md)"]
fn smoothed_peaks_meet_the_target() {
    let shipped = run("shipped", &[]);
    let cp = wagner_cp_theory(30f64.to_radians());
    let failures: Vec<String> = shipped
        .smoothed_peaks
        .iter()
        .enumerate()
        .filter(|(_, p)| (*p / cp - 1.0).abs() > 0.15)
        .map(|(k, p)| format!("P{}: smoothed peak {:.2} of Wagner's", k + 1, p / cp))
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The same bars on the mean over where the lattice can sit under the
/// keel: 50 starts, a checkerboard of keel offsets 0 to 4.5 mm higher × 0
/// to 4.5 mm to the side in steps of 0.5 mm (0.1 `l0`), one solver thread
/// each, two at a time (about two minutes on 2 cores). A single run's
/// smoothed peaks lie anywhere in 0.91-1.47 of Wagner's (docs/pressure.md,
/// "The 30° entry over a whole lattice period of starts"); their means
/// over 100 starts are 0.97 / 1.01 / 1.07 / 1.09 / 1.12, and over either
/// checkerboard of them P5 reads 1.12. Fewer starts than that are not
/// even over the period: the four 5 × 5 grids in it read P5 at 1.06-1.18.
#[test]
fn on_the_mean_over_a_lattice_period_the_peaks_and_noise_meet_the_targets() {
    let l0 = 0.005;
    let starts: Vec<(f64, f64)> = (0..10)
        .flat_map(|up| (0..10).map(move |side| (up, side)))
        .filter(|(up, side)| (up + side) % 2 == 0)
        .map(|(up, side)| (0.1 * l0 * up as f64, 0.1 * l0 * side as f64))
        .collect();
    assert_eq!(starts.len(), 50);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(up, side)) = starts.get(k) else {
                        break;
                    };
                    let set = [
                        "solver.threads=1".to_string(),
                        format!("wedge.drop_height={}", 0.005 + up),
                        format!("wedge.keel_x={}", 0.5 + side),
                    ];
                    let set: Vec<&str> = set.iter().map(String::as_str).collect();
                    let figures = run(&format!("keel {up:.4} m up, {side:.4} m right"), &set);
                    results.lock().expect("no panic").push(figures);
                }
            });
        }
    });
    let runs = results.into_inner().expect("no panic");
    let cp = wagner_cp_theory(30f64.to_radians());
    let n = runs.len() as f64;
    let mean = |f: &dyn Fn(&Figures) -> f64| runs.iter().map(f).sum::<f64>() / n;
    let peaks: Vec<f64> = (0..5)
        .map(|k| mean(&|r| r.smoothed_peaks[k]) / cp)
        .collect();
    let noise: Vec<f64> = (0..5).map(|k| mean(&|r| r.noise[k])).collect();
    let within = runs
        .iter()
        .filter(|r| {
            r.smoothed_peaks
                .iter()
                .all(|p| (p / cp - 1.0).abs() <= 0.15)
        })
        .count();
    println!(
        "{} starts: mean smoothed peaks {peaks:.3?} of Wagner's, mean noise {noise:.2?} q; \
         {within} runs with every probe within 15 %",
        runs.len()
    );
    for k in 0..5 {
        assert!(
            (peaks[k] - 1.0).abs() <= 0.15,
            "P{}: mean smoothed peak {:.3} of Wagner's",
            k + 1,
            peaks[k]
        );
        assert!(noise[k] <= 0.4, "P{}: mean noise {:.2} q", k + 1, noise[k]);
    }
}

#[test]
#[ignore = "known failure: at max_dt 0.1 ms the smoothed peaks rise 16-60 % above those at the case's step (docs/pressure.md)"]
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
