//! Nothing lost: a headless run killed with SIGKILL continues from its last
//! checkpoint (`--checkpoint-every`, `--resume`) to the very `probes.csv` of
//! a run that was never stopped; a checkpoint resumes only its own case; a
//! disk that fills up mid-run stops the run with a message, keeping whole
//! rows and the summary.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The drop at a coarse spacing, with an acoustic damping time, so that
/// the equation of state's pressure the step carries besides the one the
/// particles move with (`Particles::state_pressure`) must survive the
/// checkpoint too, and viscous, so that the neighbour list a viscous step
/// starts from (the last step's) goes through it as well. Whether a fresh
/// search at the resumed step would find another list depends on the flow
/// at that instant; the unit test
/// `a_viscous_step_starts_from_the_last_steps_list_and_a_state_carries_it`
/// shows that the list matters.
const CASE: [&str; 10] = [
    "--set",
    "solver.l0=0.02",
    "--until",
    "0.3",
    "--set",
    common::TWO_THREADS,
    "--set",
    "solver.acoustic_damping_time=5e-3",
    "--set",
    "fluid.kinematic_viscosity=1e-6",
];

fn run_to_end(out: &Path, extra: &[&str]) {
    let mut args = vec!["--no-window", "--quiet", "--out", out.to_str().unwrap()];
    args.extend(CASE);
    args.extend(extra);
    let output = common::mps_lab(&args);
    assert!(output.status.success(), "{output:?}");
}

/// Starts the run with checkpoints every 0.12 s and kills it (SIGKILL) a
/// few rows after its first checkpoint, before its end. The first comes
/// after the wedge has hit the water (0.101 s), so the state resumed is of
/// water in motion, not of still water.
fn run_and_kill(out: &Path) {
    let mut args = vec![
        "--no-window",
        "--quiet",
        "--checkpoint-every",
        "0.12",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(CASE);
    let mut child = Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("binary starts");
    let started = Instant::now();
    let checkpoint = out.join("checkpoint.bin");
    while !checkpoint.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no checkpoint after 2 minutes"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "ended before a checkpoint"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Rows past the checkpoint, which the resumed run must replace: wait
    // for the probe file to grow, not for a fixed time (on a fast host the
    // whole run once ended within 300 ms of its first checkpoint).
    let probes = out.join("probes.csv");
    let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let at_checkpoint = size(&probes);
    while size(&probes) < at_checkpoint + 2000 && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("SIGKILL");
    child.wait().unwrap();
}

#[test]
fn a_killed_run_resumes_to_the_uninterrupted_probes() {
    let work = tempfile::tempdir().unwrap();
    let (whole, killed) = (work.path().join("whole"), work.path().join("killed"));
    run_to_end(&whole, &[]);
    run_and_kill(&killed);
    let expected = std::fs::read(whole.join("probes.csv")).unwrap();
    let partial = std::fs::read(killed.join("probes.csv")).unwrap();
    assert!(partial.len() < expected.len(), "the kill came too late");
    let summary = std::fs::read_to_string(killed.join("summary.json")).unwrap();
    assert!(summary.contains("\"running\""), "{summary}");

    let output = common::mps_lab(&[
        "--no-window",
        "--quiet",
        "--resume",
        killed.to_str().unwrap(),
    ]);
    assert!(output.status.success(), "{output:?}");
    let resumed = std::fs::read(killed.join("probes.csv")).unwrap();
    assert!(resumed == expected, "resumed probes.csv differs");
    let summary = std::fs::read_to_string(killed.join("summary.json")).unwrap();
    assert!(summary.contains("\"completed\""), "{summary}");
    assert!(
        !killed.join("checkpoint.bin").exists(),
        "a completed run leaves no checkpoint"
    );
}

#[test]
fn a_checkpoint_resumes_only_its_own_case() {
    let work = tempfile::tempdir().unwrap();
    let killed = work.path().join("killed");
    run_and_kill(&killed);
    let case = killed.join("case.toml");
    let text = std::fs::read_to_string(&case).unwrap();
    let edited = text.replace("restitution = 0.2", "restitution = 0.3");
    assert_ne!(edited, text);
    std::fs::write(&case, edited).unwrap();
    let output = common::mps_lab(&[
        "--no-window",
        "--quiet",
        "--resume",
        killed.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(2), "{output:?}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("checkpoint.bin") && stderr.contains("another case"),
        "{stderr}"
    );
}

/// A 64 kB tmpfs fills up in about a third of the run. Needs the right to
/// mount (root); elsewhere the test says so and does nothing.
#[test]
fn a_full_disk_stops_the_run_keeping_whole_rows_and_the_summary() {
    let work = tempfile::tempdir().unwrap();
    let small = work.path().join("small");
    std::fs::create_dir(&small).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(&small)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("cannot mount a small tmpfs here (not root?): full-disk check not run");
        return;
    }
    let out = small.join("run");
    let mut args = vec!["--no-window", "--quiet", "--out", out.to_str().unwrap()];
    args.extend(["--set", "solver.l0=0.02", "--until", "1.0"]);
    let output = common::mps_lab(&args);
    let csv = std::fs::read_to_string(out.join("probes.csv"));
    let summary = std::fs::read_to_string(out.join("summary.json"));
    let _ = Command::new("umount").arg(&small).status();
    assert_eq!(output.status.code(), Some(1), "{output:?}");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("probes.csv") && stderr.contains("No space left"),
        "{stderr}"
    );
    let csv = csv.expect("probes.csv kept");
    assert!(csv.ends_with('\n'), "a half-written row was left");
    let columns = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().count() > 10);
    assert!(csv.lines().all(|l| l.split(',').count() == columns));
    let summary = summary.expect("summary.json kept");
    assert!(summary.contains("No space left"), "{summary}");
}
