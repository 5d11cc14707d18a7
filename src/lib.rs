//! mps-lab: an interactive, real-time sandbox for impact hydrodynamics with
//! the Moving Particle Semi-implicit method.
//!
//! - [`mps`]: the solver, plain Rust (no Bevy), f64.
//! - [`case`]: case files, their validation and particle generation.
//! - [`run`]: a simulation with probes, CSV streaming and the summary.
//! - [`compare`]: a run checked against a stored reference run (`--compare`, `--bless`).
//! - [`app`]: the Bevy plugin, headless runner and sandbox window.
//! - [`bench`]: the solver benchmark.
//! - [`extremes`]: the extremes matrix (stability at the panel's limits).
//! - [`signal`]: moving means and the noise figure of probe signals.
//! - [`validation`]: error measures against the references (tests and sweeps).
//! - [`sweep`]: `mps-lab sweep`: a grid of runs scored against a reference.

pub mod app;
pub mod bench;
pub mod case;
pub mod compare;
pub mod extremes;
pub mod mps;
pub mod run;
pub mod signal;
pub mod sweep;
pub mod validation;
pub mod vtk;
