//! Helpers shared by the integration tests (each test file uses some).
#![allow(dead_code)]

use std::process::{Command, Output};

/// The override that pins the solver to two threads: the physics tests'
/// machine load is the same everywhere. Their results do not depend on it
/// (`solver.ppe_blocks`, not the thread count, sets the preconditioner's
/// blocks; `tests/determinism.rs`).
pub const TWO_THREADS: &str = "solver.threads=2";

/// Runs the `mps-lab` binary built for these tests with `args`.
pub fn mps_lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(args)
        .output()
        .expect("binary runs")
}
