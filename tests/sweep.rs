//! `mps-lab sweep`: the in-process run and its resumption, the commands
//! for running elsewhere and the collection of their folders, and bad
//! sweep files. Coarse spacings and short end times: seconds in all.

mod common;

use std::path::Path;
use std::process::Command;

use common::mps_lab;

/// Writes `text` as `dir/name` and returns its path as a string.
fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write sweep file");
    path.display().to_string()
}

/// The data rows of a `sweep.csv` (header checked to start with `k`).
fn csv_rows(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("sweep.csv")).expect("sweep.csv");
    let mut lines = text.lines();
    assert!(lines.next().expect("header").starts_with("k,"));
    lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

fn column(dir: &Path, name: &str) -> usize {
    let text = std::fs::read_to_string(dir.join("sweep.csv")).expect("sweep.csv");
    text.lines()
        .next()
        .expect("header")
        .split(',')
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no {name} column"))
}

/// The three tables exist, one row per point each; the PNG is a PNG.
fn check_tables(dir: &Path, points: usize) {
    let rows = csv_rows(dir);
    assert_eq!(rows.len(), points, "one CSV row per point");
    let md = std::fs::read_to_string(dir.join("sweep.md")).expect("sweep.md");
    let table_rows = md
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| k "))
        .count();
    assert_eq!(table_rows, points, "one Markdown row per point:\n{md}");
    let png = std::fs::read(dir.join("sweep.png")).expect("sweep.png");
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "sweep.png is a PNG");
}

/// Two coarse dam breaks scored against Martin & Moyce, from a sweep file
/// beside the repository's cases.
const DAM_BREAK: &str = r#"
base = "cases/dam_break.toml"   # not beside this file: the shipped, embedded case
reference = "martin_moyce"

[set]
"solver.threads" = 1
"case.end_time" = 0.17
"solver.remove_escaped_fluid" = true

[vary]
"solver.l0" = [0.0095]
"solver.courant" = [0.2, 0.4]
"#;

#[test]
fn a_sweep_runs_in_process_and_a_rerun_skips_finished_points() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = write(dir.path(), "tiny.toml", DAM_BREAK);
    let out = dir.path().join("out");
    let out_arg = out.display().to_string();
    let first = mps_lab(&["sweep", &file, "--out", &out_arg]);
    let stderr = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "sweep failed: {stderr}");
    check_tables(&out, 2);
    let rows = csv_rows(&out);
    let (status, error) = (column(&out, "status"), column(&out, "error"));
    for row in &rows {
        assert_eq!(row[status], "completed", "{row:?}");
        let e: f64 = row[error].parse().expect("an error figure");
        assert!(e > 0.0 && e < 1.0, "front error {e}");
    }
    assert!(
        rows.iter().any(|r| r[column(&out, "pareto")] == "yes"),
        "a Pareto point"
    );
    for k in 0..2 {
        assert!(out.join(format!("points/{k}/probes.csv")).is_file());
    }

    let summary = out.join("points/0/summary.json");
    let before = std::fs::metadata(&summary)
        .and_then(|m| m.modified())
        .expect("mtime");
    let again = mps_lab(&["sweep", &file, "--out", &out_arg]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "rerun failed: {stderr}");
    assert_eq!(stderr.matches("(earlier run)").count(), 2, "{stderr}");
    assert!(stderr.contains("0 run now"), "{stderr}");
    let after = std::fs::metadata(&summary)
        .and_then(|m| m.modified())
        .expect("mtime");
    assert_eq!(before, after, "a finished point is not run again");
    assert_eq!(csv_rows(&out), rows, "the same table");

    // A point stopped mid-run (no summary) is run again, and only it.
    std::fs::remove_file(out.join("points/1/summary.json")).expect("remove");
    let third = mps_lab(&["sweep", &file, "--out", &out_arg]);
    let stderr = String::from_utf8_lossy(&third.stderr);
    assert!(
        stderr.contains("1 run now, 1 from earlier runs"),
        "{stderr}"
    );
}

/// Two short still tanks scored by the hydrostatic deviation probe.
const HYDROSTATIC: &str = r#"
base = "still_base.toml"          # beside the sweep file
reference = "hydrostatic"

[set]
"solver.threads" = 1
"solver.l0" = 0.02
"case.end_time" = 0.3

[vary]
"solver.max_dt" = [1e-3, 5e-4]
"#;

/// Writes the still-tank sweep and its base case into `dir`; returns the
/// sweep file's path.
fn still_sweep(dir: &Path) -> String {
    let case = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/hydrostatic.toml"),
    )
    .expect("case");
    write(dir, "still_base.toml", &case);
    write(dir, "still.toml", HYDROSTATIC)
}

#[test]
fn printed_commands_run_in_parallel_and_are_collected() {
    let sweeps = tempfile::tempdir().expect("temp dir");
    let file = still_sweep(sweeps.path());
    let out = sweeps.path().join("out");
    let out_arg = out.display().to_string();
    let printed = mps_lab(&["sweep", &file, "--print-commands", "--out", &out_arg]);
    assert!(
        printed.status.success(),
        "{}",
        String::from_utf8_lossy(&printed.stderr)
    );
    let commands = String::from_utf8(printed.stdout).expect("utf-8");
    let lines: Vec<&str> = commands.lines().collect();
    assert_eq!(lines.len(), 2, "one command per point:\n{commands}");
    assert!(lines[0].starts_with('\''), "a quoted absolute binary path");
    assert!(lines[0].contains("--no-window") && lines[1].contains("solver.max_dt=0.0005"));

    let mut xargs = Command::new("xargs")
        .args(["-d", "\n", "-P", "2", "-n", "1", "sh", "-c"])
        .stdin(std::process::Stdio::piped())
        .spawn()
        .expect("xargs runs");
    use std::io::Write as _;
    xargs
        .stdin
        .take()
        .expect("stdin")
        .write_all(commands.as_bytes())
        .expect("feed commands");
    assert!(xargs.wait().expect("xargs ends").success());

    let collected = mps_lab(&["sweep", &file, "--collect", &out_arg]);
    assert!(
        collected.status.success(),
        "{}",
        String::from_utf8_lossy(&collected.stderr)
    );
    check_tables(&out, 2);
    let error = column(&out, "error");
    for row in csv_rows(&out) {
        let e: f64 = row[error].parse().expect("an error figure");
        assert!(e > 0.0 && e < 0.5, "hydrostatic error {e}");
    }
}

/// A reader that stops early (`| head -1`) closes the pipe: the command
/// list stops there without a panic and exits 0, as a filter does.
#[test]
fn printed_commands_stop_quietly_when_the_reader_leaves() {
    let sweeps = tempfile::tempdir().expect("temp dir");
    let file = still_sweep(sweeps.path());
    let out_arg = sweeps.path().join("out").display().to_string();
    // The read end is closed before the binary starts, so its first write
    // finds no reader whatever the timing.
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let output = Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(["sweep", &file, "--print-commands", "--out", &out_arg])
        .stdout(writer)
        .output()
        .expect("binary runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{:?}: {stderr}", output.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_fine_sweep_is_scored_against_its_finest_point() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = write(
        dir.path(),
        "fine.toml",
        r#"
base = "cases/wedge30_constant_velocity.toml"
reference = "fine"
finest = { "solver.l0" = 0.015 }

[set]
"solver.threads" = 1
"case.end_time" = 0.02

[vary]
"solver.l0" = [0.02, 0.015]
"#,
    );
    let out = dir.path().join("out");
    let run = mps_lab(&["sweep", &file, "--out", &out.display().to_string()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("[1/2] point 1"),
        "the finest runs first: {stderr}"
    );
    let rows = csv_rows(&out);
    let error = column(&out, "error");
    let finest: f64 = rows[1][error].parse().expect("figure");
    let coarse: f64 = rows[0][error].parse().expect("figure");
    assert_eq!(finest, 0.0, "the finest point against itself");
    assert!(coarse > 0.0, "the coarse point differs");
}

/// Two groups (the pressure solve's tolerance) of two starts each (a 2 × 2
/// checkerboard of the keel's start): `starts.csv` holds each group's
/// means over its runs, which this test recomputes from the runs' own
/// records.
#[test]
fn a_sweep_with_starts_gives_each_group_its_means_over_them() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = write(
        dir.path(),
        "starts.toml",
        r#"
base = "cases/wedge30_constant_velocity.toml"
reference = "wagner"
starts = ["height", "side"]
start_pattern = "checkerboard"
peak_window = 4e-3

[set]
"solver.threads" = 1
"solver.l0" = 0.02

[vary]
"solver.ppe_tolerance" = [1e-3, 1e-6]
height = { "wedge.drop_height" = [0.005, 0.01], "case.end_time" = [0.045, 0.05] }
side = { "wedge.keel_x" = [0.5, 0.51] }
"#,
    );
    let out = dir.path().join("out");
    let run = mps_lab(&["sweep", &file, "--out", &out.display().to_string()]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    check_tables(&out, 4);

    let text = std::fs::read_to_string(out.join("starts.csv")).expect("starts.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2, "one row per tolerance:\n{text}");
    let at = |name: &str| {
        header
            .iter()
            .position(|c| *c == name)
            .unwrap_or_else(|| panic!("no {name} in {header:?}"))
    };
    let value = |row: &[&str], name: &str| -> f64 {
        row[at(name)]
            .parse()
            .unwrap_or_else(|_| panic!("{name}: {row:?}"))
    };
    assert_eq!(rows[0][at("solver.ppe_tolerance")], "0.001");
    assert_eq!(rows[0][at("unit")], "q");

    // Each group's points are 0-1 and 2-3 (the start varies fastest).
    for (g, row) in rows.iter().enumerate() {
        assert_eq!(value(row, "completed"), 2.0);
        let mut peaks = Vec::new();
        let mut noise = Vec::new();
        for k in [2 * g, 2 * g + 1] {
            let point = out.join(format!("points/{k}"));
            let csv = std::fs::read_to_string(point.join("probes.csv")).expect("probes.csv");
            let history =
                mps_lab::run::ProbeHistory::parse_csv(&csv, "probes.csv").expect("parses");
            let p3 = history.column("P3[").expect("P3");
            let times: Vec<f64> = history.rows.iter().map(|r| r[0]).collect();
            let values: Vec<f64> = history.rows.iter().map(|r| r[p3]).collect();
            let q = 0.5 * 1000.0 * 1.0; // ½ρV² at the case's 1 m/s
            let peak = mps_lab::signal::noise_figure(&times, &values, 4e-3).smoothed_max;
            let rms = mps_lab::signal::noise_figure(&times, &values, 2e-3).noise;
            peaks.push(peak / q);
            noise.push(rms / q);
        }
        let mean = (peaks[0] + peaks[1]) / 2.0;
        // The sample deviation of two values is |a − b|/√2; over √2.
        let se = (peaks[0] - peaks[1]).abs() / 2.0;
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1e-9);
        assert!(close(value(row, "peak_P3_mean"), mean), "{row:?} {peaks:?}");
        assert!(close(value(row, "peak_P3_se"), se), "{row:?} {peaks:?}");
        assert!(close(value(row, "peak_P3_max"), peaks[0].max(peaks[1])));
        assert!(close(
            value(row, "noise_P3_mean"),
            (noise[0] + noise[1]) / 2.0
        ));
        assert!(mean > 1.0, "a peak of some q: {mean}");
    }
    // The mean smoothed signal of the second group at 10 ms after impact
    // (sampled every 4 ms / 20), against the two runs' own signals there.
    let series = std::fs::read_to_string(out.join("starts/1.csv")).expect("starts/1.csv");
    let header: Vec<&str> = series.lines().next().expect("header").split(',').collect();
    assert_eq!(header[0], "t_after_impact[s]");
    let p3 = header
        .iter()
        .position(|c| *c == "P3_mean[q]")
        .expect("P3_mean");
    let row: Vec<f64> = series
        .lines()
        .nth(1 + 50)
        .expect("a row at 10 ms")
        .split(',')
        .map(|v| v.parse().expect("number"))
        .collect();
    assert!((row[0] - 0.01).abs() < 1e-12, "{row:?}");
    let mut at_10ms = Vec::new();
    for k in [2, 3] {
        let point = out.join(format!("points/{k}"));
        let csv = std::fs::read_to_string(point.join("probes.csv")).expect("probes.csv");
        let history = mps_lab::run::ProbeHistory::parse_csv(&csv, "probes.csv").expect("parses");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(point.join("summary.json")).expect("summary"),
        )
        .expect("json");
        let t = summary["wedge"]["impact_time"].as_f64().expect("impact") + 0.01;
        let c = history.column("P3[").expect("P3");
        let times: Vec<f64> = history.rows.iter().map(|r| r[0]).collect();
        let values: Vec<f64> = history.rows.iter().map(|r| r[c]).collect();
        let smoothed = mps_lab::signal::moving_mean(&times, &values, 4e-3);
        let j = times.iter().position(|&x| x >= t).expect("reached") - 1;
        let a = (t - times[j]) / (times[j + 1] - times[j]);
        at_10ms.push((smoothed[j] + a * (smoothed[j + 1] - smoothed[j])) / 500.0);
    }
    let expected = (at_10ms[0] + at_10ms[1]) / 2.0;
    assert!(
        (row[p3] - expected).abs() <= 1e-6 * expected.abs(),
        "{} against {at_10ms:?}",
        row[p3]
    );
    assert!(out.join("starts/1.png").is_file());

    let md = std::fs::read_to_string(out.join("starts.md")).expect("starts.md");
    assert!(md.contains("of Wagner's Cp_max 7.40"), "{md}");
    assert!(md.contains("How far the groups' means lie apart"), "{md}");
    assert!(md.contains("| 1e-6 | 2 of 2 |"), "{md}");
}

/// A bad sweep file exits 2 with a message naming the file and the key.
fn refused(text: &str, key: &str) {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = write(dir.path(), "bad.toml", text);
    let out = dir.path().join("out").display().to_string();
    let result = mps_lab(&["sweep", &file, "--out", &out]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bad.toml"), "names the file: {stderr}");
    assert!(stderr.contains(key), "names `{key}`: {stderr}");
    assert!(!Path::new(&out).exists(), "nothing run");
}

#[test]
fn bad_sweep_files_are_refused_naming_the_key() {
    let head = "base = \"cases/dam_break.toml\"\nreference = \"martin_moyce\"\n";
    refused(
        &format!("{head}referense = \"wagner\"\n[vary]\n\"solver.l0\" = [0.01]\n"),
        "referense",
    );
    refused(
        &format!("{head}[vary]\n\"solver.l00\" = [0.01]\n"),
        "solver.l00",
    );
    refused(&format!("{head}[vary]\n\"solver.l0\" = []\n"), "solver.l0");
    refused(
        &format!("{head}[set]\n\"probe.7.x\" = 0.1\n[vary]\n\"solver.l0\" = [0.01]\n"),
        "probe.7.x",
    );
    refused(
        &format!("{head}[vary]\n\"solver.courant\" = [0.2, -1.0]\n"),
        "solver.courant",
    );
    refused(
        "base = \"no_such_case.toml\"\nreference = \"wagner\"\n[vary]\n\"solver.l0\" = [0.01]\n",
        "base",
    );
}

#[test]
fn every_shipped_sweep_file_is_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("sweeps/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let sweep = mps_lab::sweep::Sweep::load(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!sweep.points.is_empty(), "{}", path.display());
            checked += 1;
        }
    }
    assert!(checked >= 3, "{checked} sweep files");
}

/// The case `docs/benchmarks.md` times against MPS-Basic keeps its size:
/// 231 fluid particles, as MPS-Basic's own dam break has.
#[test]
fn the_peer_benchmark_case_builds() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peer_dam_break.toml");
    let case = mps_lab::case::CaseFile::load(&path, &[]).expect("valid case");
    let scene = mps_lab::case::build_scene(&case, "peer_dam_break.toml").expect("builds");
    let p = &scene.setup.particles;
    let fluid = p
        .kind
        .iter()
        .filter(|k| **k == mps_lab::mps::ParticleKind::Fluid)
        .count();
    assert_eq!(fluid, 231);
    assert_eq!(p.len(), 615);
}
