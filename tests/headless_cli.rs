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
        Some("t[s],p_bottom[Pa],p_mid[Pa],h_centre[m],p_dev[Pa]")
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
    assert_eq!(
        vtk.len(),
        4,
        "snapshots at t = 0, 0.02, 0.04 s and their time index"
    );
    let first =
        std::fs::read_to_string(out.path().join("vtk/particles_00000.vtu")).expect("vtu file");
    assert!(first.contains("<VTKFile type=\"UnstructuredGrid\""));
    assert!(first.contains("NumberOfPoints=\"1578\"") && first.contains("Name=\"pressure\""));
    assert!(out.path().join("vtk/particles.pvd").is_file());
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
    // Three CG iterations leave the residual above 1e-6 but below the
    // failure threshold (at most 0.56 here): the run completes and says
    // so. (With the paper's source and Laplacian radius; the case's mixed
    // source needs more to get under 1.)
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/hydrostatic.toml",
        "--until",
        "0.02",
        "--set",
        "solver.pressure_source=density",
        "--set",
        "solver.radius_laplacian=4.0",
        "--set",
        "solver.ppe_min_iterations=0",
        "--set",
        "solver.ppe_max_iterations=3",
        "--set",
        "solver.ppe_failure_residual=1.0",
        "--out",
        dir,
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("pressure solves stopped at solver.ppe_max_iterations = 3")
            && stderr.contains("raise solver.ppe_max_iterations"),
        "{stderr}"
    );
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("summary.json")).expect("summary"),
    )
    .expect("valid JSON");
    assert!(summary["ppe"]["unconverged_steps"].as_u64().expect("count") > 0);
}

/// Ctrl-C (SIGINT) ends a headless run after the step in progress: exit
/// status 130, `summary.json` written with status `interrupted`, and every
/// step done is in `probes.csv`.
#[cfg(unix)]
#[test]
fn ctrl_c_ends_the_run_with_a_summary_and_keeps_every_row() {
    interrupt_and_check(1);
}

/// Two SIGINTs 2 ms apart, as `timeout -s INT` or a terminal signalling
/// the process group sends them: the same graceful end, the summary
/// written. (Bevy's handler, used before, exited at the second and left
/// the summary saying `running`: 4 runs in 4 with this gap.)
#[cfg(unix)]
#[test]
fn a_second_ctrl_c_still_writes_the_summary() {
    interrupt_and_check(2);
}

/// Sends `signals` SIGINTs once the run has stepped and checks the
/// graceful end.
#[cfg(unix)]
fn interrupt_and_check(signals: usize) {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    let out = tempfile::tempdir().expect("temp dir");
    let csv_path = out.path().join("probes.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(["--no-window", "--quiet", "--case", "cases/hydrostatic.toml"])
        .args(["--until", "1000", "--out"])
        .arg(out.path())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary starts");
    // Rows appear once stepping has begun, after the handler is installed.
    let started = Instant::now();
    let rows = || std::fs::read_to_string(&csv_path).map_or(0, |s| s.lines().count());
    while rows() < 20 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no rows after 120 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = libc::pid_t::try_from(child.id()).expect("pid fits");
    for k in 0..signals {
        if k > 0 {
            // Apart, or the kernel may merge them into one.
            std::thread::sleep(Duration::from_millis(2));
        }
        // SAFETY: kill(2) with a pid this test spawned and has not reaped.
        let sent = unsafe { libc::kill(pid, libc::SIGINT) };
        assert_eq!(sent, 0, "SIGINT sent");
    }
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if started.elapsed() > Duration::from_secs(180) {
            child.kill().expect("kill");
            panic!("the run did not stop on SIGINT");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().expect("stderr"), &mut stderr)
        .expect("stderr");
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted at t = "), "{stderr}");

    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.path().join("summary.json")).expect("summary written"),
    )
    .expect("valid JSON");
    assert_eq!(summary["status"], "interrupted");
    let steps = summary["steps"].as_u64().expect("steps");
    assert!(steps >= 19);
    let csv = std::fs::read_to_string(&csv_path).expect("probes.csv");
    assert_eq!(
        csv.lines().count() as u64,
        steps + 2,
        "header, t = 0 and one row per step"
    );
    let last_t: f64 = csv
        .lines()
        .last()
        .and_then(|l| l.split(',').next())
        .expect("a row")
        .parse()
        .expect("number");
    let simulated = summary["simulated_time"].as_f64().expect("time");
    assert!(
        (last_t - simulated).abs() < 1e-12,
        "{last_t} vs {simulated}"
    );
}

/// `DIR/case.toml` is the case as run: rerunning it gives the same
/// `probes.csv` to the last digit.
#[test]
fn the_written_case_repeats_the_run_exactly() {
    let first = tempfile::tempdir().expect("temp dir");
    let second = tempfile::tempdir().expect("temp dir");
    let dir = |d: &tempfile::TempDir| d.path().to_str().expect("utf-8 path").to_string();
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        "cases/dam_break.toml",
        "--until",
        "0.03",
        "--set",
        "solver.courant=0.1",
        "--set",
        "fluid_block.0.x_max=0.04",
        "--out",
        &dir(&first),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let case = first.path().join("case.toml");
    let text = std::fs::read_to_string(&case).expect("case.toml written");
    assert!(
        text.contains("courant = 0.1")
            && text.contains("x_max = 0.04")
            && text.contains("end_time = 0.03"),
        "{text}"
    );
    let r = mps_lab(&[
        "--no-window",
        "--quiet",
        "--case",
        case.to_str().expect("utf-8 path"),
        "--out",
        &dir(&second),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let probes = |d: &tempfile::TempDir| {
        std::fs::read_to_string(d.path().join("probes.csv")).expect("probes.csv")
    };
    assert!(probes(&first).lines().count() > 10);
    assert_eq!(probes(&first), probes(&second));
}

/// `--preset` sets l0, the Courant number, the PPE tolerance and the time
/// step's cap (Live also the surface condition) before `--set`; an unknown name is refused with the names
/// allowed.
#[test]
fn a_preset_sets_the_solver_before_the_overrides() {
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("live");
    let output = mps_lab(&[
        "--no-window",
        "--quiet",
        "--preset",
        "live",
        "--set",
        "solver.courant=0.3",
        "--until",
        "0.002",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{output:?}");
    let case = std::fs::read_to_string(out.join("case.toml")).unwrap();
    assert!(case.contains("l0 = 0.02\n"), "{case}");
    assert!(
        case.contains("courant = 0.3\n"),
        "--set comes after the preset: {case}"
    );
    assert!(case.contains("ppe_tolerance = 0.001\n"), "{case}");
    assert!(case.contains("max_dt = 0.004\n"), "{case}");
    assert!(
        case.contains("surface_condition = \"soft\"\n"),
        "Live sets the soft surface condition: {case}"
    );

    let output = mps_lab(&["--no-window", "--preset", "turbo"]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("turbo") && stderr.contains("live"),
        "{stderr}"
    );
}
