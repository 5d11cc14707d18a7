//! Helpers shared by the integration tests (each test file uses some).
#![allow(dead_code)]

use std::process::{Command, Output};

/// The override that pins the solver to two threads. The physics tests use
/// it so that their figures are the same on any machine: results depend on
/// the thread count (one preconditioner block per thread) and only on it,
/// and the noisy flows carry a round-off difference into every digit.
pub const TWO_THREADS: &str = "solver.threads=2";

/// Runs the `mps-lab` binary built for these tests with `args`.
pub fn mps_lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(args)
        .output()
        .expect("binary runs")
}
