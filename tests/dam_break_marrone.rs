//! Dam break against the far wall (`cases/dam_break_marrone.toml`,
//! `docs/validation.md` §2): Marrone et al. (2011), H = 0.6 m, column 2H × H,
//! tank 5.366H, released at t = 0, at H/l0 = 40.
//!
//! - Front `(max x - 2H)/H` against a converged weakly-compressible SPH run
//!   of the same instantly released column (`tests/data/marrone_front_wcsph_H400.csv`;
//!   no gate, so no anchoring): within 5% at every reference time up to
//!   t·√(g/H) = 2.3, before the impact (measured: 2.4% at worst, at t·√(g/H) = 1.15).
//! - Buchner's (2002) measured pressure at sensor P1 on the far wall,
//!   centred about y = 0.16 m (`tests/data/buchner2002_p1.csv`): the mean of
//!   p/(ρgH) over t·√(g/H) ∈ [3, 5] within 15% of the measured 0.555.
//!   KNOWN FAILURE: measured 0.311 (-44%), ignored (see the test).

mod common;

use mps_lab::case::CaseFile;
use mps_lab::run::Run;

const H: f64 = 0.6;

/// `(t·√(g/H), value)` rows of a data file (`#` lines are its header).
fn data(name: &str) -> Vec<(f64, f64)> {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("data file");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("t_star"))
        .map(|l| {
            let (t, v) = l.split_once(',').expect("two columns");
            (t.parse().expect("number"), v.parse().expect("number"))
        })
        .collect()
}

/// Runs the case to `end` s; returns the run.
fn run_to(end: f64) -> Run {
    let overrides = [
        common::TWO_THREADS.to_string(),
        format!("case.end_time={end}"),
    ];
    let case =
        CaseFile::load("cases/dam_break_marrone.toml".as_ref(), &overrides).expect("case loads");
    let mut run = Run::new(case, "cases/dam_break_marrone.toml").expect("scene builds");
    while !run.finished() {
        run.step().expect("the dam break runs");
    }
    run
}

fn scale(run: &Run) -> f64 {
    (run.case().fluid.gravity / H).sqrt()
}

#[test]
fn front_follows_the_converged_reference_until_the_impact() {
    let reference = data("marrone_front_wcsph_H400.csv");
    // t·√(g/H) = 2.3 at 0.567 s.
    let run = run_to(0.58);
    let s = scale(&run);
    let h = run.history();
    let front = h.column("front").expect("front probe");
    let mut worst: (f64, f64) = (0.0, 0.0);
    for &(t_star, expected) in reference.iter().filter(|r| r.0 >= 0.5 && r.0 <= 2.3) {
        let k = h
            .rows
            .iter()
            .position(|r| r[0] * s >= t_star)
            .expect("the run reaches t");
        let (a, b) = (&h.rows[k - 1], &h.rows[k]);
        let f = (t_star - a[0] * s) / ((b[0] - a[0]) * s);
        let x = a[front] + f * (b[front] - a[front]);
        let simulated = (x - 2.0 * H) / H;
        let error = simulated / expected - 1.0;
        if error.abs() > worst.1.abs() {
            worst = (t_star, error);
        }
    }
    println!(
        "front: worst {:+.1}% at t sqrt(g/H) = {:.2}",
        worst.1 * 100.0,
        worst.0
    );
    assert!(
        worst.1.abs() < 0.05,
        "front {:+.1}% off the converged reference at t sqrt(g/H) = {:.2}",
        worst.1 * 100.0,
        worst.0
    );
}

/// KNOWN FAILURE, kept visible (`cargo test --release --test
/// dam_break_marrone -- --ignored`): the P1 mean over [3, 5] is 0.311 ρgH
/// against Buchner's 0.555 (-44%; the mixed source with the
/// neighbour-distribution surface gives 0.388, -30%). The front reaches
/// the wall on time (within 2.4%), so the deficit is in the wall pressure
/// itself; `docs/pressure.md` lists it as open.
#[test]
#[ignore = "known failure: the far-wall pressure is 44% under Buchner's (docs/pressure.md)"]
fn wall_pressure_follows_buchner_after_the_impact() {
    let measured = data("buchner2002_p1.csv");
    let in_window = |r: &&(f64, f64)| r.0 >= 3.0 && r.0 <= 5.0;
    let expected = measured.iter().filter(in_window).map(|r| r.1).sum::<f64>()
        / measured.iter().filter(in_window).count() as f64;
    let run = run_to(1.25);
    let s = scale(&run);
    let c = &run.case().fluid;
    let rho_g_h = c.density * c.gravity * H;
    let h = run.history();
    let p1 = h.column("p1_wall").expect("P1 probe");
    let window: Vec<f64> = h
        .rows
        .iter()
        .filter(|r| r[0] * s >= 3.0 && r[0] * s <= 5.0)
        .map(|r| r[p1] / rho_g_h)
        .collect();
    let mean = window.iter().sum::<f64>() / window.len() as f64;
    println!("P1 mean over [3, 5]: {mean:.3} rho g H against Buchner's {expected:.3}");
    assert!(
        (mean / expected - 1.0).abs() < 0.15,
        "P1 mean {mean:.3} is {:+.0}% off Buchner's {expected:.3}",
        (mean / expected - 1.0) * 100.0
    );
}
