//! The headless runner: files written, streamed rows kept on failure, exit codes.

mod common;

use common::mps_lab;

#[test]
fn writes_probes_csv_and_summary_json() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().to_str().expect("utf-8 path");
    let r = mps_lab(&[
        "--no-window",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.05",
        "--out",
        dir,
        "--vtk-interval",
        "0.02",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(out.path().join("probes.csv")).expect("probes.csv");
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("t[s],p_bottom[Pa],p_mid[Pa],h_centre[m]")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert_eq!(rows.len(), 51, "t = 0 plus one row per 1 ms step");
    assert!((rows.last().expect("rows")[0] - 0.05).abs() < 1e-9);

    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("summary.json")).expect("summary"),
    )
    .expect("valid JSON");
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["steps"], 50);
    assert_eq!(summary["particles"]["fluid"], 1200);
    assert!(
        summary["ppe"]["mean_iterations"]
            .as_f64()
            .expect("iterations")
            >= 10.0
    );
    assert_eq!(summary["probes"][0]["column"], "p_bottom[Pa]");
    assert!(summary["probes"][0]["max"].as_f64().expect("max") > 0.0);

    let vtk: Vec<_> = std::fs::read_dir(out.path().join("vtk"))
        .expect("vtk folder")
        .collect();
    assert_eq!(vtk.len(), 3, "snapshots at t = 0, 0.02, 0.04 s");
    let first =
        std::fs::read_to_string(out.path().join("vtk/particles_00000.vtk")).expect("vtk file");
    assert!(first.starts_with("# vtk DataFile Version 3.0"));
    assert!(first.contains("POINTS 1578 double") && first.contains("SCALARS pressure double 1"));
}

#[test]
fn numerical_failure_exits_1_and_keeps_what_was_computed() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().to_str().expect("utf-8 path");
    // One CG iteration cannot bring the residual to 1e-6: the solve fails
    // as soon as the still water needs pressure.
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
        dir,
    ]);
    assert_eq!(r.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("pressure solve did not converge"),
        "{stderr}"
    );
    let summary =
        std::fs::read_to_string(out.path().join("summary.json")).expect("summary written");
    assert!(summary.contains("\"status\": \"failed: pressure solve did not converge"));
    let csv = std::fs::read_to_string(out.path().join("probes.csv")).expect("probes.csv");
    assert!(csv.lines().count() >= 2, "header and t = 0 row kept");
}

#[test]
fn unconverged_pressure_solves_are_reported_but_not_fatal() {
    let out = tempfile::tempdir().expect("temp dir");
    let dir = out.path().to_str().expect("utf-8 path");
    // Two CG iterations leave the residual above 1e-6 but below the
    // failure threshold: the run completes and says so.
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.02",
        "--set",
        "solver.ppe_min_iterations=0",
        "--set",
        "solver.ppe_max_iterations=2",
        "--set",
        "solver.ppe_failure_residual=1.0",
        "--out",
        dir,
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("pressure solves stopped at solver.ppe_max_iterations = 2")
            && stderr.contains("raise solver.ppe_max_iterations"),
        "{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("summary.json")).expect("summary"),
    )
    .expect("valid JSON");
    assert!(summary["ppe"]["unconverged_steps"].as_u64().expect("count") > 0);
}
