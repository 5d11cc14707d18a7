//! The solver's settings: one struct, read straight from a case file's
//! `[solver]` table (serde), validated by `case`, handed to [`Simulation`].
//!
//! [`Simulation`]: super::Simulation

use serde::{Deserialize, Serialize};

use super::particles::ParticleKind;

/// Source term of the pressure Poisson equation (the right-hand side of
/// `<∇²P>_i = b_i`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureSource {
    /// Koshizuka & Oka (1996), the source paper's Eq. 12: particle number
    /// density deviation, `b_i = -r (ρ/Δt²) (n*_i - n0)/n0`, `r` the
    /// source relaxation.
    #[default]
    Density,
    /// Khayyer & Gotoh (2009) higher-order source (HS): the analytic rate of
    /// change of the number density, `b_i = (ρ/(n0 Δt)) Σ_j (r_e/r_ij³) r_ij·u*_ij`,
    /// with the error-compensating terms of Khayyer & Gotoh (2011) (ECS)
    /// when [`SolverSettings::error_compensation`] is set.
    HigherOrder,
    /// Tanaka & Masunaga (2010), Lee et al. (2011): velocity divergence
    /// plus a weighted density deviation,
    /// `b_i = (1-γ) (ρ/Δt) <∇·u*>_i - γ (ρ/Δt²) (n*_i - n0)/n0`,
    /// γ = [`SolverSettings::mixed_source_weight`].
    Mixed,
}

/// Laplacian model of the pressure equation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianModel {
    /// Koshizuka & Oka (1996), Eq. 10: `(2d/(λ n0)) Σ_j (φ_j - φ_i) w(r_ij)`.
    #[default]
    Standard,
    /// Khayyer & Gotoh (2010) higher-order Laplacian (HL), 2D, for
    /// `w = r_e/r - 1`: `(1/n0) Σ_j (φ_j - φ_i) (∂²w/∂r² - (1/r) ∂w/∂r)
    /// = (1/n0) Σ_j (φ_j - φ_i) 3 r_e/r_ij³`.
    HigherOrder,
}

/// How free-surface (Dirichlet, `P = 0`) particles are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceDetection {
    /// The source paper's: `n*_i < β n0`.
    #[default]
    NumberDensity,
    /// `n*_i < β n0` and, besides, a one-sided neighbourhood: the
    /// weighted neighbour centroid lies more than
    /// [`SolverSettings::surface_centroid_offset`] `l0` from the particle
    /// (the particle-centroid deviation of Xu & Jin 2016, as PolyMPS has
    /// it). An interior particle whose number density is low only because
    /// its neighbours are disordered keeps its equation.
    NeighbourDistribution,
}

/// The pressure-equation condition of a free-surface particle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceCondition {
    /// The source paper's: a free-surface particle carries `P = 0` and has
    /// no equation, so a particle's condition switches in one step when its
    /// number density crosses the threshold.
    #[default]
    Dirichlet,
    /// mps-lab's own (not from a paper): a free-surface particle keeps an
    /// equation in which the neighbours it lacks are air at `P = 0`, a
    /// diagonal term that grows from 0 at the threshold as its number
    /// density falls (`pressure_equation::SurfaceAir`), so its condition
    /// changes continuously as it joins or leaves the water. Its density
    /// deviation counts only when positive (a surface particle lacks
    /// neighbours; that is not expansion).
    Soft,
}

/// How the water sees a body's surface particles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyFace {
    /// The source paper's: each body particle is a point, like every other.
    /// Water sliding along the face feels the row's bumps, one per `l0`.
    #[default]
    Particles,
    /// mps-lab's own, after the wall weight functions of Harada, Koshizuka
    /// & Shimazaki (2008) and the polygon walls of Mitsume et al. (2015),
    /// whose wall contributions depend only on the distance to a smooth
    /// wall: the body keeps its particles (their pressure equations, the
    /// probes and the force are unchanged), but each surface particle's
    /// pairs with particles not of the body (number density, source,
    /// Laplacian, gradient, surface test, shifting) take the mean of the
    /// point pair's over the `l0` of face it stands for
    /// (`operators::Segments`). A straight face then reads as a smooth
    /// line to water sliding along it. On the 30° entry the probe noise
    /// falls from 0.17–0.46 to 0.14–0.37 q at 5 mm (three starts) and from
    /// 0.31–2.09 to 0.22–1.11 q at 2.5 mm (six starts; docs/pressure.md).
    Segments,
}

/// Numerical settings of the method: the `[solver]` table of a case file.
/// Defaults: the source paper's Table 1 and Koshizuka's sample code (see
/// `docs/pressure.md` for what each scheme measured).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Initial particle spacing `l0`, m.
    pub l0: f64,
    /// Courant number `C`: `Δt ≤ C l0 / u_max`.
    pub courant: f64,
    /// Largest time step, s.
    pub max_dt: f64,
    /// Interaction radius for number density, gradient and source terms, in units of `l0`.
    pub radius_number_density: f64,
    /// Interaction radius for the Laplacian, in units of `l0`.
    pub radius_laplacian: f64,
    /// Source term of the pressure equation.
    pub pressure_source: PressureSource,
    /// Khayyer & Gotoh's (2011) error-compensating terms (ECS) on the
    /// higher-order source.
    pub error_compensation: bool,
    /// γ of the mixed source, dimensionless (Tanaka & Masunaga 2010: 0.01).
    pub mixed_source_weight: f64,
    /// Factor on the density source (Koshizuka's sample code: 0.2; the paper: 1).
    pub source_relaxation: f64,
    /// Laplacian model of the pressure equation.
    pub laplacian: LaplacianModel,
    /// Sound speed c, m/s, of the compressibility term (compressibility
    /// `κ = 1/(ρ c²)`), in the form each source implies
    /// (`pressure_equation::compressibility`); 0: incompressible. Water's
    /// 1490.7 m/s (Koshizuka's sample code's κ = 0.45e-9 1/Pa at 1000
    /// kg/m³) is about 4e-5 of the diagonal at Δt = 1 ms and does nothing;
    /// an artificial 20-30 m/s spreads a newly wetted particle's kick over
    /// `l0/c` (the wedge cases use 20).
    pub sound_speed: f64,
    /// Acoustic damping time `T_d`, s: with an artificial sound speed, the
    /// water's compression waves (the column's ringing, the wedge's bounce
    /// on the soft water) are damped by the implicit step alone, and that
    /// damping fades as the step shrinks. A step shorter than `T_d` adds a
    /// bulk viscosity `ρc²(T_d - Δt)` (`pressure_equation::compressibility`),
    /// so a finer step damps them as a step of `T_d` did (the rate form's
    /// damping; the mixed source's density part, a spring on the positions,
    /// it does not reach: docs/pressure.md). 0: off. Only with a sound
    /// speed and a rate-form source (`mixed`, `higher_order`).
    pub acoustic_damping_time: f64,
    /// Free-surface detection.
    pub surface_detection: SurfaceDetection,
    /// The pressure-equation condition of a free-surface particle.
    pub surface_condition: SurfaceCondition,
    /// Free-surface (Dirichlet) threshold β: a fluid particle with `n* < β n0` may be free surface.
    pub surface_threshold: f64,
    /// The same threshold for wall and body-surface particles. Their solid
    /// side is always full, so water standing a little off the wall lowers
    /// their `n*` by a few percent without exposing them to air.
    pub solid_surface_threshold: f64,
    /// Neighbour-centroid offset, in `l0`, beyond which a particle under
    /// the number-density threshold is free surface
    /// ([`SurfaceDetection::NeighbourDistribution`]).
    pub surface_centroid_offset: f64,
    /// Relative residual at which the pressure solve has converged.
    pub ppe_tolerance: f64,
    /// Pressure-solve iterations always done.
    pub ppe_min_iterations: usize,
    /// Relaxation ω of the modified incomplete Cholesky preconditioner,
    /// in `[0, 1)`: 0 is the plain DIC; see `ppe::Iccg::set_relaxation`.
    pub ppe_mic_relaxation: f64,
    /// Pressure-solve iterations at most.
    pub ppe_max_iterations: usize,
    /// A step whose final relative residual is above this fails (the solve diverged).
    pub ppe_failure_residual: f64,
    /// Most blocks of the parallel preconditioner (the count used is the
    /// cheapest up to this, from the matrix alone). A setting, not the
    /// thread count, so that a run gives the same bits on any number of
    /// threads and any machine. 2, for 2 cores: on 2 threads 4 blocks were
    /// 8-20 % slower per step (more separator rows for the one thread that
    /// sweeps them, and more iterations; docs/benchmarks.md).
    pub ppe_blocks: usize,
    /// Particles closer than this (units of `l0`) that approach each other collide.
    pub collision_distance: f64,
    /// Restitution coefficient of the collision model.
    pub restitution: f64,
    /// Clamp negative pressures to zero after the solve.
    pub clamp_negative_pressure: bool,
    /// Pressure gradient with the first-order corrective matrix (GC) for
    /// interior fluid particles whose neighbourhood is nearly full; false:
    /// the paper's plain stabilised form everywhere.
    pub gradient_correction: bool,
    /// Fill (determinant of the neighbourhood matrix over the lattice's) from
    /// which the correction applies; below it the plain form is kept.
    pub gradient_correction_min_fill: f64,
    /// Tsuruta, Khayyer & Gotoh's (2013) dynamic stabilisation (DS) after
    /// the pressure correction: fluid pairs closer than `(1 - C) l0` are
    /// pushed apart along their pre-correction direction (see
    /// `projection::dynamic_stabilization`).
    pub dynamic_stabilization: bool,
    /// How the water sees a body's surface particles.
    pub body_face: BodyFace,
    /// Particle shifting after the correction (`projection::particle_shift`):
    /// Skillen et al.'s constant `A` (they give 1 to 6); 0 is off.
    pub particle_shifting: f64,
    /// Fluid particles that leave the domain are deleted and counted
    /// instead of failing the run; solid particles leaving it still fail.
    pub remove_escaped_fluid: bool,
    /// A failed step (non-finite value, pressure solve above
    /// `ppe_failure_residual`, a particle leaving the domain, a fluid
    /// particle moving more than `max_step_displacement` in one step) is
    /// redone from its start with half the time step, at most this many
    /// times, before the run fails; 0: the first failure ends the run.
    /// The time step never goes below `2^-max_retries` of the Courant
    /// step, across steps too (a step after a retry starts where the last
    /// left off and grows back by a quarter per good step).
    pub max_retries: usize,
    /// Largest plausible displacement of a fluid particle in one step, in
    /// units of `l0`; a larger one fails the step (see `max_retries`).
    pub max_step_displacement: f64,
    /// Solver threads (0: as many as the machine has).
    pub threads: usize,
}

/// Whether an acoustic damping time can act with this source and sound
/// speed: only compressible water (`sound_speed > 0`) has compression
/// waves, and only a rate-form source (`mixed`, `higher_order`) a rate to
/// damp. The case check refuses a damping time where it cannot act, the
/// pressure equation adds none, and the panel greys it out.
pub fn acoustic_damping_can_act(source: PressureSource, sound_speed: f64) -> bool {
    sound_speed > 0.0 && source != PressureSource::Density
}

impl SolverSettings {
    /// The free-surface threshold β of a particle of `kind`: the solids'
    /// for wall and body-surface particles, the fluid's for the rest.
    pub fn surface_threshold_for(&self, kind: ParticleKind) -> f64 {
        if kind.is_solid() {
            self.solid_surface_threshold
        } else {
            self.surface_threshold
        }
    }
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            l0: 0.01,
            courant: 0.2,
            max_dt: 1e-3,
            radius_number_density: 2.1,
            radius_laplacian: 4.0,
            pressure_source: PressureSource::default(),
            error_compensation: true,
            mixed_source_weight: 0.01,
            source_relaxation: 0.2,
            laplacian: LaplacianModel::default(),
            sound_speed: 1490.7,
            acoustic_damping_time: 0.0,
            surface_detection: SurfaceDetection::default(),
            surface_condition: SurfaceCondition::default(),
            surface_threshold: 0.97,
            solid_surface_threshold: 0.90,
            surface_centroid_offset: 0.2,
            ppe_tolerance: 1e-6,
            ppe_min_iterations: 10,
            ppe_mic_relaxation: 0.95,
            ppe_max_iterations: 100,
            ppe_failure_residual: 1e-2,
            ppe_blocks: 2,
            collision_distance: 0.5,
            restitution: 0.2,
            clamp_negative_pressure: true,
            gradient_correction: true,
            gradient_correction_min_fill: 0.9,
            dynamic_stabilization: false,
            body_face: BodyFace::default(),
            particle_shifting: 0.0,
            remove_escaped_fluid: false,
            max_retries: 4,
            max_step_displacement: 1.0,
            threads: 0,
        }
    }
}
