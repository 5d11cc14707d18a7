//! `--compare` and `--bless`: a shipped reference replays within tolerance,
//! a changed setting is a regression (exit 3) naming the column, a bad
//! reference or tolerance file is bad input (exit 2) naming the file.

mod common;

use std::path::Path;

use common::mps_lab;

const REFERENCE: &str = "tests/references/dam_break";

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Copies the reference folder's files into `to`.
fn copy_reference(to: &Path) {
    for name in ["case.toml", "probes.csv", "summary.json"] {
        std::fs::copy(Path::new(REFERENCE).join(name), to.join(name)).expect("copy");
    }
}

#[test]
fn a_shipped_reference_replays_within_tolerance() {
    let out = tempfile::tempdir().expect("temp dir");
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        &format!("{REFERENCE}/case.toml"),
        "--compare",
        REFERENCE,
        "--out",
        out.path().to_str().expect("utf-8 path"),
    ]);
    let stdout = text(&r.stdout);
    assert_eq!(r.status.code(), Some(0), "{stdout}{}", text(&r.stderr));
    assert!(stdout.contains("compare: PASS"), "{stdout}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("compare.json")).expect("compare.json"),
    )
    .expect("valid JSON");
    assert_eq!(json["verdict"], "pass");
    assert_eq!(json["checks_failed"], 0);
    assert!(json["checks_total"].as_u64().expect("count") >= 15);
}

#[test]
fn a_changed_courant_number_is_a_regression_naming_the_column() {
    let out = tempfile::tempdir().expect("temp dir");
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        &format!("{REFERENCE}/case.toml"),
        "--set",
        "solver.courant=0.1",
        "--compare",
        REFERENCE,
        "--out",
        out.path().to_str().expect("utf-8 path"),
    ]);
    let stdout = text(&r.stdout);
    assert_eq!(r.status.code(), Some(3), "{stdout}{}", text(&r.stderr));
    assert!(stdout.contains("compare: REGRESSION"), "{stdout}");
    // The pressure at the column's foot moves most; its row says FAIL.
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("p_left_bottom[Pa]") && l.ends_with("FAIL")),
        "{stdout}"
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("compare.json")).expect("compare.json"),
    )
    .expect("valid JSON");
    assert_eq!(json["verdict"], "regression");
    assert_eq!(json["checks"][0]["pass"], false, "worst first");
}

#[test]
fn a_run_with_other_columns_is_a_regression_naming_them() {
    // The still tank's probes against the dam break's reference: each
    // column in one folder and not the other fails, named; nothing panics.
    let out = tempfile::tempdir().expect("temp dir");
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.005",
        "--compare",
        REFERENCE,
        "--out",
        out.path().to_str().expect("utf-8 path"),
    ]);
    let stdout = text(&r.stdout);
    assert_eq!(r.status.code(), Some(3), "{stdout}{}", text(&r.stderr));
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("compare.json")).expect("compare.json"),
    )
    .expect("valid JSON");
    let missing: Vec<&str> = json["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .filter(|c| c["check"] == "missing")
        .map(|c| c["column"].as_str().expect("column"))
        .collect();
    for column in [
        "front[m]",
        "p_left_bottom[Pa]",
        "p_bottom[Pa]",
        "h_centre[m]",
    ] {
        assert!(missing.contains(&column), "{column} not in {missing:?}");
    }
    assert!(
        stdout.contains("missing (in the reference, not in the run)"),
        "{stdout}"
    );
}

#[test]
fn a_missing_or_malformed_reference_exits_2_naming_the_file() {
    let out = tempfile::tempdir().expect("temp dir");
    let out_dir = out.path().join("out");
    let compare = |reference: &Path, extra: &[&str]| {
        let mut args = vec![
            "--no-window",
            "--quiet",
            "--case",
            "cases/dam_break.toml",
            "--until",
            "0.01",
            "--out",
            out_dir.to_str().expect("utf-8 path"),
            "--compare",
            reference.to_str().expect("utf-8 path"),
        ];
        args.extend_from_slice(extra);
        let r = mps_lab(&args);
        (r.status.code(), text(&r.stderr))
    };

    let absent = out.path().join("no_such_reference");
    let (code, stderr) = compare(&absent, &[]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("no_such_reference") && stderr.contains("missing"),
        "{stderr}"
    );

    let reference = tempfile::tempdir().expect("temp dir");
    copy_reference(reference.path());
    std::fs::remove_file(reference.path().join("summary.json")).expect("remove");
    let (code, stderr) = compare(reference.path(), &[]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("summary.json"), "{stderr}");

    copy_reference(reference.path());
    let csv = reference.path().join("probes.csv");
    let mut probes = std::fs::read_to_string(&csv).expect("read");
    probes.push_str("0.06,not-a-number,1,2\n");
    std::fs::write(&csv, probes).expect("write");
    let (code, stderr) = compare(reference.path(), &[]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("probes.csv: malformed: line") && stderr.contains("not a number"),
        "{stderr}"
    );
    assert!(!out_dir.exists(), "a bad reference fails before the run");

    // A tolerance file with a misspelt key: named with the file.
    copy_reference(reference.path());
    let tolerances = reference.path().join("tolerances.toml");
    std::fs::write(&tolerances, "[front]\nrell = 0.1\n").expect("write");
    let (code, stderr) = compare(reference.path(), &[]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("tolerances.toml: key `front") && stderr.contains("rell"),
        "{stderr}"
    );
    // A key naming no column of the reference.
    std::fs::write(&tolerances, "[P9]\nrel = 0.1\n").expect("write");
    let (code, stderr) = compare(reference.path(), &[]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("tolerances.toml: key `P9`"), "{stderr}");
}

#[test]
fn bless_writes_a_reference_that_replays_and_refuses_a_failed_run() {
    let work = tempfile::tempdir().expect("temp dir");
    let path = |name: &str| work.path().join(name).to_str().expect("utf-8").to_string();
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.02",
        "--out",
        &path("run"),
        "--bless",
        &path("reference"),
    ]);
    assert!(r.status.success(), "{}", text(&r.stderr));
    let case = std::fs::read_to_string(work.path().join("reference/case.toml")).expect("case");
    assert!(
        case.contains("end_time = 0.02") && case.contains("threads = 0"),
        "{case}"
    );
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        &path("reference/case.toml"),
        "--compare",
        &path("reference"),
        "--out",
        &path("replay"),
    ]);
    assert_eq!(r.status.code(), Some(0), "{}", text(&r.stdout));

    // A failed run is not blessed.
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--set",
        "solver.ppe_min_iterations=0",
        "--set",
        "solver.ppe_max_iterations=1",
        "--set",
        "solver.ppe_failure_residual=1e-6",
        "--out",
        &path("failed"),
        "--bless",
        &path("not_blessed"),
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(
        text(&r.stderr).contains("not blessed"),
        "{}",
        text(&r.stderr)
    );
    assert!(!work.path().join("not_blessed/summary.json").exists());

    // --bless and --compare together are refused.
    let r = mps_lab(&[
        "--no-window",
        "--compare",
        &path("reference"),
        "--bless",
        &path("other"),
    ]);
    assert_eq!(r.status.code(), Some(2));
}
