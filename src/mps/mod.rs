//! The MPS solver: a plain library on glam and rayon, with no Bevy in it.
//!
//! Vocabulary follows Koshizuka & Oka (1996) and the source paper
//! (`number_density`, `n0`, `lambda`, `re`, `l0`, `beta`, `ppe`).

/// The fewest elements a parallel loop of a few operations per element
/// gives each thread: below it the loop runs on one, since waking a
/// second costs a few microseconds and such a loop over a small system
/// (MPS-Basic's 615 particles) takes less than one.
pub(crate) const CHEAP_MIN_LEN: usize = 2048;

pub mod body;
pub mod explicit;
pub mod kernel;
pub mod neighbours;
pub mod operators;
pub mod particles;
pub mod ppe;
pub mod pressure_equation;
pub mod probes;
pub mod projection;
pub mod settings;
pub mod simulation;
pub mod surface;

pub use body::{BodyMotion, BodyShape, RigidBody, Wedge};
pub use kernel::{KernelConstants, LatticeConstants, weight};
pub use neighbours::{Aabb, CellGrid, NeighbourList};
pub use particles::{ParticleKind, Particles, PressureCondition};
pub use settings::{
    BodyFace, LaplacianModel, PressureSource, SolverSettings, SurfaceCondition, SurfaceDetection,
    acoustic_damping_can_act,
};
pub use simulation::{
    FluidProperties, LiveSettings, PhaseTimes, SimError, Simulation, SimulationSetup,
    SimulationState, StepStats,
};
