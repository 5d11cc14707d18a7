//! The source paper's 45° drop (`cases/wedge45_drop.toml`, `l0 = 0.01 m`,
//! 0.5 s simulated, about 15-25 s of wall time on 2 cores), run once through
//! the CLI path (`run_headless`), then checked from what it writes:
//! `summary.json` and `probes.csv`.
//!
//! - Free fall: the keel reaches the still water at `V = sqrt(2 g h)`.
//! - Coupling: the reported motion columns obey `M dV/dt = -M g + F_y` and
//!   `dy/dt = (V^n + V^{n+1})/2` step by step.
//! - The run reaches 0.5 s without blow-up and the summary gives the peak
//!   pressures P1..P5 with their times, and the impact and least velocities
//!   (the least downward speed is negative: the wedge heaves back up).

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use mps_lab::app::headless::{HeadlessOptions, run_headless};
use mps_lab::case::CaseFile;
use mps_lab::run::ProbeHistory;
use mps_lab::validation::FallingTheory;

/// What the one shared run left behind.
struct DropRun {
    /// `summary.json`, parsed.
    summary: serde_json::Value,
    /// `probes.csv`: header and rows.
    columns: Vec<String>,
    rows: Vec<Vec<f64>>,
    /// The case, for g, h and M.
    case: CaseFile,
    /// Keeps the output folder alive for the tests.
    _out: tempfile::TempDir,
}

impl DropRun {
    fn column(&self, prefix: &str) -> usize {
        self.columns
            .iter()
            .position(|c| c.starts_with(prefix))
            .unwrap_or_else(|| panic!("probes.csv has no column {prefix}"))
    }
}

fn case_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/wedge45_drop.toml")
}

/// Runs the case once for every test of this file.
fn drop_run() -> &'static DropRun {
    static RUN: OnceLock<DropRun> = OnceLock::new();
    RUN.get_or_init(|| {
        let path = case_path();
        let case = CaseFile::load(&path, &[common::TWO_THREADS.to_string()])
            .expect("the case file is valid");
        let out = tempfile::tempdir().expect("a temporary folder");
        run_headless(HeadlessOptions {
            case: case.clone(),
            source: path.display().to_string(),
            out_dir: out.path().to_path_buf(),
            progress: false,
            vtk_interval: None,
            handle_ctrl_c: false,
            checkpoint_every: None,
            resume: false,
        })
        .expect("the 45 degree drop runs to its end time");
        let text = std::fs::read_to_string(out.path().join("summary.json")).expect("summary.json");
        let summary = serde_json::from_str(&text).expect("summary.json is JSON");
        let csv = std::fs::read_to_string(out.path().join("probes.csv")).expect("probes.csv");
        let mut lines = csv.lines();
        let columns = lines
            .next()
            .expect("a header")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect())
            .collect();
        DropRun {
            summary,
            columns,
            rows,
            case,
            _out: out,
        }
    })
}

fn number(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("summary has no number `{key}`: {v}"))
}

#[test]
fn keel_reaches_the_water_at_the_free_fall_speed() {
    let run = drop_run();
    let wedge = run.case.wedge.as_ref().expect("the case has a wedge");
    let g = run.case.fluid.gravity;
    let expected = (2.0 * g * wedge.drop_height).sqrt();
    let impact = number(&run.summary["wedge"], "impact_velocity");
    let error = (impact - expected) / expected;
    println!(
        "impact velocity {impact:.5} m/s, sqrt(2 g h) = {expected:.5} m/s, error {:.3} %",
        error * 100.0
    );
    assert!(
        error.abs() < 0.005,
        "impact at {impact} m/s, free fall gives {expected} m/s"
    );
}

/// The step's force, velocity and position columns are those of one and the
/// same update: `M (V^{n+1} - V^n)/Δt + M g = F_y^{n+1}` and
/// `(y^{n+1} - y^n)/Δt = (V^n + V^{n+1})/2`. `probes.csv` holds 10
/// significant digits, so a velocity difference carries up to ~1e-9 m/s of
/// rounding and, over a 0.5 ms step, ~2e-6 m/s² on the acceleration; with
/// M = 36 kg/m that is under 1e-4 N/m. The tolerance, 1e-6 of `M g + |F|`
/// plus 1e-3 N/m, is far above rounding and far below any real mismatch (a
/// force one step stale differs by tens of N/m during the impact).
#[test]
fn reported_motion_obeys_the_momentum_balance() {
    let run = drop_run();
    let wedge = run.case.wedge.as_ref().expect("the case has a wedge");
    let mass = wedge.mass_per_metre.expect("free fall has a mass");
    let g = run.case.fluid.gravity;
    let (t, y, v, f) = (
        0,
        run.column("wedge_y"),
        run.column("wedge_v"),
        run.column("wedge_fy"),
    );
    let mut worst_force: f64 = 0.0;
    let mut worst_position: f64 = 0.0;
    let mut largest_force: f64 = 0.0;
    for pair in run.rows.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let dt = b[t] - a[t];
        let inertia = mass * (b[v] - a[v]) / dt + mass * g;
        let tolerance = 1e-6 * (mass * g + b[f].abs()) + 1e-3;
        worst_force = worst_force.max((inertia - b[f]).abs() / tolerance);
        largest_force = largest_force.max(b[f]);
        let speed = (b[y] - a[y]) / dt;
        let mean_velocity = 0.5 * (a[v] + b[v]);
        worst_position = worst_position.max((speed - mean_velocity).abs() / 1e-5);
    }
    println!(
        "momentum balance: worst mismatch {worst_force:.3} of its tolerance, \
         position update {worst_position:.3} of 1e-5 m/s; largest F_y {largest_force:.1} N/m"
    );
    assert!(
        largest_force > mass * g,
        "the water never stopped the wedge's acceleration"
    );
    assert!(
        worst_force <= 1.0,
        "M dV/dt + M g differs from F_y by {worst_force} tolerances"
    );
    assert!(
        worst_position <= 1.0,
        "dy/dt differs from the mean velocity by {worst_position} x 1e-5 m/s"
    );
}

#[test]
fn drop_reaches_half_a_second_and_summarises_peaks() {
    let run = drop_run();
    let s = &run.summary;
    assert_eq!(s["status"], "completed");
    assert!(number(s, "simulated_time") >= 0.5 - 1e-9);
    let w = &s["wedge"];
    let impact_time = number(w, "impact_time");
    let impact = number(w, "impact_velocity");
    let least = number(w, "min_velocity_after_impact");
    println!(
        "impact at {impact_time:.4} s, {impact:.4} m/s; least speed after impact {least:.4} m/s; \
         max F_y {:.1} N/m",
        number(w, "max_force")
    );
    // With 36 kg/m the wedge floats at a draft of sqrt(M/ρ) = 0.19 m, so it
    // overshoots and heaves back up: the least downward speed is negative.
    assert!(
        least < 0.5 * impact,
        "the water hardly slows the wedge: least speed {least} m/s after {impact} m/s"
    );
    let probes = s["probes"].as_array().expect("probe extremes");
    let theory_history = ProbeHistory {
        columns: run.columns.clone(),
        rows: run.rows.clone(),
    };
    let level = run
        .case
        .fluid_blocks
        .iter()
        .map(|b| b.y_max)
        .fold(0.0, f64::max);
    let mut theory = FallingTheory::default();
    theory.update(0, &run.case, &theory_history, (run.case.solver.l0, level));
    for name in ["P1", "P2", "P3", "P4", "P5"] {
        let e = probes
            .iter()
            .find(|e| e["column"].as_str().is_some_and(|c| c.starts_with(name)))
            .unwrap_or_else(|| panic!("summary has no {name}"));
        let peak = number(e, "max");
        let when = number(e, "time_of_max");
        println!("{name}: peak {peak:.0} Pa at {when:.4} s");
        assert!(
            peak.is_finite() && peak > 0.0,
            "{name} never saw pressure: {peak}"
        );
        assert!(
            when > impact_time,
            "{name} peaks at {when} s, before the keel touches the water at {impact_time} s"
        );
        let column = run.column(name);
        let csv_peak = run.rows.iter().map(|r| r[column]).fold(f64::MIN, f64::max);
        assert!(
            (csv_peak - peak).abs() <= 1e-8 * peak.abs(),
            "{name}: summary peak {peak} Pa, probes.csv peak {csv_peak} Pa"
        );
        // The wedge's speed at the smoothed peak is the record's at that
        // row; the 36 kg/m wedge is still speeding up when the spray root
        // passes P1 (its weight exceeds the water's force for ~40 ms).
        let smoothed_at = number(&e["noise"], "time_of_smoothed_max");
        let speed = number(e, "wedge_speed_at_smoothed_max");
        let v = run.column("wedge_v");
        let row = run
            .rows
            .iter()
            .min_by(|a, b| {
                (a[0] - smoothed_at)
                    .abs()
                    .total_cmp(&(b[0] - smoothed_at).abs())
            })
            .expect("rows");
        // probes.csv holds ten significant figures.
        assert!(
            (speed + row[v]).abs() <= 1e-8 * speed.abs(),
            "{name}: the speed at {smoothed_at} s: {speed} m/s, probes.csv {}",
            -row[v]
        );
        println!("{name}: smoothed peak at {smoothed_at:.4} s, the wedge at {speed:.3} m/s");
        if name == "P1" {
            assert!(
                speed > impact,
                "P1's peak at {speed} m/s, slower than the impact's {impact}"
            );
        }
        // Wagner's solution along this fall's record, as the summary gives
        // it, is what the record itself gives.
        let wagner = number(e, "wagner_peak_along_record");
        let (_, points) = theory
            .probes
            .iter()
            .find(|(c, _)| theory_history.columns[*c].starts_with(name))
            .expect("a curve per face probe");
        let from_csv = points.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        assert!(
            wagner > 0.0 && (wagner / from_csv - 1.0).abs() < 1e-6,
            "{name}: the summary's Wagner peak {wagner} Pa, the record's {from_csv} Pa"
        );
        println!(
            "{name}: smoothed peak {:.0} Pa, Wagner along the record {wagner:.0} Pa, ratio {:.2}",
            number(&e["noise"], "smoothed_max"),
            number(&e["noise"], "smoothed_max") / wagner
        );
    }
}
