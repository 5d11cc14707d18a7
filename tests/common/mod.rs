//! Helpers shared by the integration tests.

use std::process::{Command, Output};

/// Runs the `mps-lab` binary built for these tests with `args`.
pub fn mps_lab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mps-lab"))
        .args(args)
        .output()
        .expect("binary runs")
}
