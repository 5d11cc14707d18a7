//! The semi-implicit MPS step (the paper's Figure 2) over a scene.

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec2;

use super::body::{BodyMotion, RigidBody};
use super::kernel::KernelConstants;
use super::neighbours::{Aabb, CellGrid, NeighbourList};
use super::operators::{Segments, number_density};
use super::particles::{ParticleKind, Particles};
use super::ppe::{Iccg, SolveReport, SolverLimits};
use super::pressure_equation::{self, EquationInput, PressureEquation};
use super::settings::{BodyFace, SolverSettings};
use super::{explicit, projection, surface};

/// Physical properties of the fluid and the field it sits in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FluidProperties {
    /// Density ρ, kg/m³.
    pub density: f64,
    /// Kinematic viscosity ν, m²/s (0: inviscid, the viscous term is skipped).
    pub kinematic_viscosity: f64,
    /// Gravitational acceleration, m/s² (vector; usually `(0, -9.81)`).
    pub gravity: DVec2,
}

/// The part of [`SolverSettings`] that may change between two steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveSettings {
    /// Courant number.
    pub courant: f64,
    /// Relative residual at which the pressure solve has converged.
    pub ppe_tolerance: f64,
    /// Fluid free-surface threshold β.
    pub surface_threshold: f64,
    /// Corrective-matrix pressure gradient on or off.
    pub gradient_correction: bool,
    /// Delete fluid particles that leave the domain instead of failing.
    pub remove_escaped_fluid: bool,
    /// Dynamic stabilisation (DS) on or off.
    pub dynamic_stabilization: bool,
    /// Particle shifting's constant `A` (0: off).
    pub particle_shifting: f64,
}

/// Everything a simulation starts from.
#[derive(Clone, Debug)]
pub struct SimulationSetup {
    /// Fluid properties.
    pub fluid: FluidProperties,
    /// Numerical settings, `l0` among them.
    pub settings: SolverSettings,
    /// All particles (fluid, walls, body).
    pub particles: Particles,
    /// The rigid body, whose particles are already in `particles`.
    pub body: Option<RigidBody>,
    /// A particle outside this rectangle is a failure, m.
    pub domain: Aabb,
}

/// Wall time spent in each phase of a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Cell grid and neighbour lists.
    pub neighbours: Duration,
    /// Explicit predictor, collision, number density, boundary conditions.
    pub explicit: Duration,
    /// Pressure equation assembly.
    pub ppe_assembly: Duration,
    /// ICCG solve.
    pub ppe_solve: Duration,
    /// Pressure gradient, correction, body update.
    pub correction: Duration,
}

impl PhaseTimes {
    /// Sum of the phases.
    pub fn total(&self) -> Duration {
        self.neighbours + self.explicit + self.ppe_assembly + self.ppe_solve + self.correction
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Steps done so far, this one included.
    pub step: u64,
    /// Simulated time after the step, s.
    pub time: f64,
    /// Time step used, s.
    pub dt: f64,
    /// The pressure solve.
    pub ppe: SolveReport,
    /// Unknowns of the pressure equation.
    pub ppe_unknowns: usize,
    /// Particles on the free surface.
    pub free_surface_particles: usize,
    /// Largest speed before the step (fluid particles and the body), m/s:
    /// the one the Courant condition used.
    pub max_speed: f64,
    /// Times this step was redone with a smaller time step.
    pub retries: usize,
    /// Wall time per phase.
    pub phases: PhaseTimes,
}

/// What a user can do about a particle of `kind` leaving the domain: fluid
/// that splashes out of an open tank can be deleted instead.
fn escape_hint(kind: &ParticleKind) -> &'static str {
    if *kind == ParticleKind::Fluid {
        " (`solver.remove_escaped_fluid = true` deletes fluid that leaves the domain instead)"
    } else {
        ""
    }
}

/// Why a step failed. The simulation keeps its state from before the
/// failing step's end; it should not be stepped again.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A particle left the domain.
    #[error(
        "{kind:?} particle {index} left the domain at ({x:.4}, {y:.4}) m at t = {time:.5} s{}",
        escape_hint(.kind)
    )]
    LeftDomain {
        /// Particle index.
        index: usize,
        /// Its kind.
        kind: ParticleKind,
        /// Position, m.
        x: f64,
        /// Position, m.
        y: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// A position or velocity became NaN or infinite.
    #[error("non-finite {what} at particle {index} at t = {time:.5} s")]
    NotFinite {
        /// Which quantity.
        what: &'static str,
        /// Particle index.
        index: usize,
        /// Simulated time, s.
        time: f64,
    },
    /// The pressure solve did not converge.
    #[error(
        "pressure solve did not converge at t = {time:.5} s: relative residual {residual:.3e} after {iterations} iterations"
    )]
    PressureSolve {
        /// Iterations done.
        iterations: usize,
        /// Final relative residual.
        residual: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// A fluid particle moved implausibly far in one step.
    #[error(
        "fluid particle {index} moved {distance:.2} l0 in one step at t = {time:.5} s \
         (solver.max_step_displacement = {limit} l0)"
    )]
    Jump {
        /// Particle index.
        index: usize,
        /// Its displacement in the step, in units of `l0`.
        distance: f64,
        /// The limit, in units of `l0`.
        limit: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// The largest fluid speed more than doubled in one step.
    #[error(
        "fluid particle {index} reached {after:.3} m/s in one step at t = {time:.5} s, \
         from a largest speed of {before:.3} m/s"
    )]
    SpeedJump {
        /// Particle index.
        index: usize,
        /// Largest speed before the step, m/s.
        before: f64,
        /// Largest fluid speed after it, m/s.
        after: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// A free-falling body gained mechanical energy: still water has none
    /// to give, so its `½ M V² + M g y` can only fall below its start.
    #[error(
        "the body's energy rose {rise:.3e} J/m above its start at t = {time:.5} s \
         (allowed {allowed:.3e} J/m)"
    )]
    BodyEnergy {
        /// Rise above the start, J per metre of span.
        rise: f64,
        /// What round-off and the fluid's noise may give, J/m.
        allowed: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// The body came within `0.75 l0` of the tank's wall particles:
    /// bodies and walls do not collide in this model, so the run cannot go
    /// on; a deeper or wider tank (or a lighter body, a lower drop) can.
    #[error(
        "the wedge reached the tank's wall or floor at ({x:.4}, {y:.4}) m at t = {time:.5} s: \
         bodies and walls do not collide; the tank is too small for this drop"
    )]
    BodyHitWall {
        /// Where, m.
        x: f64,
        /// Where, m.
        y: f64,
        /// Simulated time, s.
        time: f64,
    },
    /// A step still failed after its retries with smaller time steps; the
    /// simulation is back at the step's start.
    #[error("{cause} (after {retries} retries, the last at Δt = {last_dt:.3e} s)")]
    Unrecovered {
        /// Retries done.
        retries: usize,
        /// The last time step tried, s.
        last_dt: f64,
        /// The last attempt's failure.
        cause: Box<SimError>,
    },
    /// The solver's thread pool could not be made.
    #[error("cannot start the solver's thread pool: {0}")]
    ThreadPool(String),
}

impl SimError {
    /// Whether a smaller time step may avoid it (not when the body has
    /// reached a wall).
    pub fn retryable(&self) -> bool {
        !matches!(self, SimError::BodyHitWall { .. } | SimError::ThreadPool(_))
    }

    /// The failure itself, under any retries.
    pub fn cause(&self) -> &SimError {
        match self {
            SimError::Unrecovered { cause, .. } => cause.cause(),
            other => other,
        }
    }
}

/// What the body-energy check compares with.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct BodyEnergy {
    keel: f64,
    velocity: f64,
    lowest_keel: f64,
}

/// Everything that evolves in a simulation, for a checkpoint: with the
/// same setup, [`Simulation::restore`] continues bit for bit as the run it
/// was taken from (the pressure equation is rebuilt every step from the
/// particles, and so are the neighbour lists, except the one a viscous
/// step starts from, which is kept: [`Simulation::list_from_last_step`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SimulationState {
    settings: SolverSettings,
    particles: Particles,
    body: Option<RigidBody>,
    time: f64,
    steps: u64,
    removed_fluid: usize,
    dt_scale: f64,
    retries: usize,
    body_energy: Option<BodyEnergy>,
    /// The neighbour list the next viscous step starts from, when the case
    /// is viscous and the last step built one.
    neighbours: Option<NeighbourList>,
}

/// What of a rigid body changes in a step.
#[derive(Clone, Copy, Debug)]
struct BodyState {
    first_particle: usize,
    keel: DVec2,
    velocity: f64,
    acceleration: f64,
    fluid_force: DVec2,
}

impl BodyState {
    fn of(body: &RigidBody) -> Self {
        Self {
            first_particle: body.first_particle,
            keel: body.keel,
            velocity: body.velocity,
            acceleration: body.acceleration,
            fluid_force: body.fluid_force,
        }
    }

    fn put_into(self, body: &mut RigidBody) {
        body.first_particle = self.first_particle;
        body.keel = self.keel;
        body.velocity = self.velocity;
        body.acceleration = self.acceleration;
        body.fluid_force = self.fluid_force;
    }
}

/// The state a step starts from, kept to redo a failed step.
#[derive(Clone, Debug, Default)]
struct StepStart {
    particles: Particles,
    /// The body's moving part (its shape never changes).
    body: Option<BodyState>,
    time: f64,
    steps: u64,
    removed_fluid: usize,
    body_energy: Option<BodyEnergy>,
}

/// An MPS simulation: particles, their neighbour structures, the pressure
/// solver's work space and the optional rigid body.
pub struct Simulation {
    fluid: FluidProperties,
    settings: SolverSettings,
    constants: KernelConstants,
    particles: Particles,
    body: Option<RigidBody>,
    domain: Aabb,
    grid: CellGrid,
    neighbours: NeighbourList,
    /// Whether `neighbours` is the list the last completed step built, at
    /// its predicted positions `r*`, for these same particles. A viscous
    /// step then takes its viscous term over it instead of searching again
    /// at `r^n`: the particles have moved since by the pressure correction
    /// (and the shifting) only, and a pair that has come inside the
    /// Laplacian's radius since weighs `w(r) = r_e/r - 1`, nearly 0 there.
    /// A second search cost a
    /// tenth of MPS-Basic's viscous dam break (docs/benchmarks.md);
    /// MPS-Basic searches three times a step, Koshizuka's sample code
    /// once (its buckets a tenth wider than the radius).
    list_from_last_step: bool,
    /// The pairs of `neighbours` within the number-density radius at `r*`,
    /// when the Laplacian's radius is larger: the collision, the number
    /// density and the pressure gradient then run over a quarter of the
    /// pairs (2.1 and 4.0 `l0`, the paper's), to the same bits. Listed
    /// before the collision, and again after it only if it moved a
    /// particle, so it always holds the positions after it. Empty when the
    /// radii are equal.
    near_neighbours: NeighbourList,
    equation: PressureEquation,
    iccg: Iccg,
    /// `ν ∇²u` of the fluid particles, m/s².
    viscous_acceleration: Vec<DVec2>,
    /// Velocity change of the collision model, m/s.
    collision_velocity_change: Vec<DVec2>,
    /// Velocity change of the pressure gradient, m/s.
    pressure_velocity_change: Vec<DVec2>,
    /// Positions before the pressure correction (dynamic stabilisation).
    predicted_position: Vec<DVec2>,
    /// Particle shifting's displacements (work array).
    shift: Vec<DVec2>,
    time: f64,
    steps: u64,
    removed_fluid: usize,
    /// The present step's start, to redo it.
    start: StepStart,
    /// Factor on the Courant time step: halved for each retry, grown back
    /// by a quarter per successful step up to 1.
    dt_scale: f64,
    /// Retries over the run.
    retries: usize,
    /// A free-falling body's keel height and velocity at the start, and
    /// its lowest keel height so far (in `start` for a redone step).
    body_energy: Option<BodyEnergy>,
    pool: Arc<rayon::ThreadPool>,
    /// A one-thread pool for the pressure solve when `pool` has more
    /// threads (see [`SolveThreading`]).
    one_thread: Option<Arc<rayon::ThreadPool>>,
    solve_threading: SolveThreading,
    /// The pressure solve's warm start (see [`extrapolated_warm_start`]).
    warm_start: Vec<f64>,
    /// [`BodyFace::Segments`]: each particle's `l0 t` along its face
    /// (zero but for body surface particles) and whether it is the body's;
    /// empty otherwise (see [`Segments`]).
    segment_along: Vec<DVec2>,
    segment_body: Vec<bool>,
    /// How much further than the largest radius each particle's pairs
    /// reach in the neighbour list: half a segment, `l0/2`, for body
    /// surface particles; empty without segments.
    segment_reach: Vec<f64>,
}

/// The warm start of the next pressure solve: each particle's last two
/// solved values extrapolated linearly, `2 P^n - P^{n-1}`, where both
/// solves had it as an unknown (a non-zero value), else its last value.
/// The pressure of calm water and of a steady entry changes smoothly from
/// step to step, so the extrapolation starts the solve closer to its
/// answer: 15 % fewer iterations on the still tank, 9 % on the 45° drop,
/// none in a dam break's violent flow (docs/benchmarks.md). The answer is
/// the same to the solver's tolerance.
fn extrapolated_warm_start<'a>(p: &Particles, out: &'a mut Vec<f64>) -> &'a [f64] {
    out.clear();
    if p.previous_solved_pressure.len() != p.solved_pressure.len() {
        out.extend_from_slice(&p.solved_pressure);
    } else {
        out.extend(
            p.solved_pressure
                .iter()
                .zip(&p.previous_solved_pressure)
                .map(|(&now, &before)| {
                    if now != 0.0 && before != 0.0 {
                        2.0 * now - before
                    } else {
                        now
                    }
                }),
        );
    }
    out
}

/// Whether the pressure solve runs on the solver's threads or on one.
///
/// The answer does not change the solution: the preconditioner's blocks
/// are fixed by `ppe_blocks`, not by the threads, and the dot products add
/// fixed chunks in order. It changes only the time: every
/// conjugate-gradient iteration forks and joins one to three times (the
/// blocks' sweeps; the vector updates above 2048 rows), and on a small
/// system that can cost more than the second thread saves
/// (docs/benchmarks.md, "the solve on one thread when that is faster"). So the solve is
/// timed per iteration both ways, one thread first, then all of them;
/// after that it runs the faster way, and the other way once every
/// [`SolveThreading::REPROBE`] solves, so that a system that grows or
/// shrinks (a dam break's surface, a machine that gets busy) is followed.
#[derive(Clone, Copy, Debug, Default)]
struct SolveThreading {
    /// Seconds per iteration, `[one thread, all]`: the mean of the last
    /// measurement and the one before.
    per_iteration: [Option<f64>; 2],
    /// Solves recorded.
    solves: u64,
}

impl SolveThreading {
    /// Every this many solves, the slower way is timed again.
    const REPROBE: u64 = 64;

    /// True to solve on all the threads, false on one.
    fn choose_all(&self) -> bool {
        match self.per_iteration {
            [None, _] => false,
            [Some(_), None] => true,
            [Some(one), Some(all)] => (all < one) != self.solves.is_multiple_of(Self::REPROBE),
        }
    }

    /// Records a solve's wall time and iterations (the factorisation and
    /// the start count as one iteration more).
    fn record(&mut self, all: bool, elapsed: std::time::Duration, iterations: usize) {
        let seconds = elapsed.as_secs_f64() / (iterations + 1) as f64;
        let slot = &mut self.per_iteration[usize::from(all)];
        *slot = Some(slot.map_or(seconds, |old| 0.5 * (old + seconds)));
        self.solves += 1;
    }
}

impl Simulation {
    /// Builds a simulation, computing `n0` and `λ` for both radii.
    pub fn new(setup: SimulationSetup) -> Result<Self, SimError> {
        let l0 = setup.settings.l0;
        let constants = KernelConstants::new(
            l0,
            setup.settings.radius_number_density * l0,
            setup.settings.radius_laplacian * l0,
        );
        let mut builder =
            rayon::ThreadPoolBuilder::new().thread_name(|i| format!("mps-solver-{i}"));
        if setup.settings.threads > 0 {
            builder = builder.num_threads(setup.settings.threads);
        }
        let pool = builder
            .build()
            .map_err(|e| SimError::ThreadPool(e.to_string()))?;
        // Vertical slabs (shorter cuts between preconditioner blocks) when
        // the particles spread wider than tall.
        let (low, high) = setup.particles.position.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let extent = high - low;
        // Body segments reach half a spacing beyond their particles.
        let segments = setup.body.is_some() && setup.settings.body_face == BodyFace::Segments;
        let reach = constants.max_radius() + if segments { 0.5 * l0 } else { 0.0 };
        let grid = CellGrid::new(setup.domain, reach).with_column_order(extent.x > extent.y);
        let n = setup.particles.len();
        let mut sim = Self {
            fluid: setup.fluid,
            settings: setup.settings,
            constants,
            particles: setup.particles,
            body: setup.body,
            domain: setup.domain,
            grid,
            neighbours: NeighbourList::default(),
            list_from_last_step: false,
            near_neighbours: NeighbourList::default(),
            equation: PressureEquation::default(),
            iccg: Iccg::default(),
            viscous_acceleration: vec![DVec2::ZERO; n],
            collision_velocity_change: vec![DVec2::ZERO; n],
            pressure_velocity_change: vec![DVec2::ZERO; n],
            predicted_position: Vec::new(),
            shift: Vec::new(),
            time: 0.0,
            steps: 0,
            removed_fluid: 0,
            start: StepStart::default(),
            dt_scale: 1.0,
            retries: 0,
            body_energy: None,
            one_thread: None,
            solve_threading: SolveThreading::default(),
            warm_start: Vec::new(),
            segment_along: Vec::new(),
            segment_body: Vec::new(),
            segment_reach: Vec::new(),
            pool: Arc::new(pool),
        };
        if sim.pool.current_num_threads() > 1 {
            sim.one_thread = Some(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .thread_name(|_| "mps-solver-one".into())
                    .build()
                    .map_err(|e| SimError::ThreadPool(e.to_string()))?,
            ));
        }
        sim.place_body(0.0);
        sim.body_energy = sim.body.as_ref().and_then(|b| {
            b.mass_per_metre().map(|_| BodyEnergy {
                keel: b.keel.y,
                velocity: b.velocity,
                lowest_keel: b.keel.y,
            })
        });
        sim.check_particles()?;
        Ok(sim)
    }

    /// Initial particle spacing `l0`, m.
    pub fn l0(&self) -> f64 {
        self.settings.l0
    }
    /// Fluid properties.
    pub fn fluid(&self) -> &FluidProperties {
        &self.fluid
    }
    /// Numerical settings in force.
    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }
    /// `n0` and `λ` of both radii.
    pub fn constants(&self) -> &KernelConstants {
        &self.constants
    }
    /// All particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }
    /// The rigid body, if the scene has one.
    pub fn body(&self) -> Option<&RigidBody> {
        self.body.as_ref()
    }
    /// The domain particles must stay in, m.
    pub fn domain(&self) -> Aabb {
        self.domain
    }
    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Steps done.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Solver threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }
    /// Neighbour list at the largest radius, from the last step's predicted positions.
    pub fn neighbours(&self) -> &NeighbourList {
        &self.neighbours
    }

    /// The settings that can change between two steps without a reset.
    pub fn live_settings(&self) -> LiveSettings {
        LiveSettings {
            courant: self.settings.courant,
            ppe_tolerance: self.settings.ppe_tolerance,
            surface_threshold: self.settings.surface_threshold,
            gradient_correction: self.settings.gradient_correction,
            remove_escaped_fluid: self.settings.remove_escaped_fluid,
            dynamic_stabilization: self.settings.dynamic_stabilization,
            particle_shifting: self.settings.particle_shifting,
        }
    }

    /// Changes the settings that can change between two steps without a reset.
    pub fn set_live_settings(&mut self, live: LiveSettings) {
        self.settings.courant = live.courant;
        self.settings.ppe_tolerance = live.ppe_tolerance;
        self.settings.surface_threshold = live.surface_threshold;
        self.settings.gradient_correction = live.gradient_correction;
        self.settings.remove_escaped_fluid = live.remove_escaped_fluid;
        self.settings.dynamic_stabilization = live.dynamic_stabilization;
        self.settings.particle_shifting = live.particle_shifting;
    }

    /// The time step for a largest speed (m/s): `min(max_dt, C l0 / speed)`, s,
    /// with the speed over fluid particles and the body.
    fn dt_for_speed(&self, speed: f64) -> f64 {
        if speed > 0.0 {
            self.settings
                .max_dt
                .min(self.settings.courant * self.settings.l0 / speed)
        } else {
            self.settings.max_dt
        }
    }

    fn max_speed(&self) -> f64 {
        max_speed(&self.particles, self.body.as_ref())
    }

    /// Puts the body's particles at the keel position and body velocity, with
    /// the keel displaced vertically by `dy` from its stored position.
    fn place_body(&mut self, dy: f64) {
        if let Some(body) = &self.body {
            let keel = body.keel + DVec2::new(0.0, dy);
            let v = DVec2::new(0.0, body.velocity);
            for (k, i) in body.particle_range().enumerate() {
                self.particles.position[i] = keel + body.shape.offsets[k];
                self.particles.velocity[i] = v;
            }
        }
    }

    /// Fails on a non-finite position or velocity, and on a particle outside
    /// the domain unless it is fluid and the settings remove escaped fluid:
    /// then those are deleted (the body's range moves down with them).
    fn check_particles(&mut self) -> Result<(), SimError> {
        let mut escaped = Vec::new();
        let p = &self.particles;
        for i in 0..p.len() {
            let x = p.position[i];
            if !x.is_finite() {
                return Err(SimError::NotFinite {
                    what: "position",
                    index: i,
                    time: self.time,
                });
            }
            if !p.velocity[i].is_finite() {
                return Err(SimError::NotFinite {
                    what: "velocity",
                    index: i,
                    time: self.time,
                });
            }
            if !self.domain.contains(x) {
                if self.settings.remove_escaped_fluid && p.kind[i] == ParticleKind::Fluid {
                    escaped.push(i);
                    continue;
                }
                return Err(SimError::LeftDomain {
                    index: i,
                    kind: p.kind[i],
                    x: x.x,
                    y: x.y,
                    time: self.time,
                });
            }
        }
        if !escaped.is_empty() {
            // The neighbour list's indices are the old ones.
            self.list_from_last_step = false;
            self.particles.remove(&escaped);
            let n = self.particles.len();
            self.viscous_acceleration.truncate(n);
            self.collision_velocity_change.truncate(n);
            self.pressure_velocity_change.truncate(n);
            if let Some(body) = &mut self.body {
                body.first_particle -= escaped.partition_point(|&i| i < body.first_particle);
            }
            self.removed_fluid += escaped.len();
        }
        Ok(())
    }

    /// Fluid particles deleted so far for leaving the domain
    /// ([`SolverSettings::remove_escaped_fluid`]).
    pub fn removed_fluid(&self) -> usize {
        self.removed_fluid
    }

    /// The body's surface particles as segments of their faces when the
    /// settings ask for it ([`BodyFace::Segments`]): each surface
    /// particle's `l0` along its face's tangent (the keel particle's is
    /// horizontal, across the two sloping faces it stands for). Redone with
    /// each neighbour list, since removed fluid shifts the body's indices.
    fn refresh_segments(&mut self) {
        self.segment_along.clear();
        self.segment_body.clear();
        self.segment_reach.clear();
        let Some(body) = &self.body else {
            return;
        };
        if self.settings.body_face != BodyFace::Segments {
            return;
        }
        let n = self.particles.len();
        self.segment_along.resize(n, DVec2::ZERO);
        self.segment_body.resize(n, false);
        self.segment_reach.resize(n, 0.0);
        let l0 = self.settings.l0;
        for (k, i) in body.particle_range().enumerate() {
            self.segment_body[i] = true;
            if self.particles.kind[i] == ParticleKind::BodySurface {
                self.segment_along[i] = body.shape.normals[k].normalize_or_zero().perp() * l0;
                self.segment_reach[i] = 0.5 * l0;
            }
        }
    }

    fn rebuild_neighbours(&mut self) {
        self.refresh_segments();
        self.grid.rebuild(&self.particles.position);
        // Only particles in the pressure equation need their own neighbours:
        // dummies are read as neighbours (number density, viscosity) only.
        let kinds = &self.particles.kind;
        let extra = (!self.segment_reach.is_empty()).then_some(self.segment_reach.as_slice());
        self.grid.neighbour_list_of(
            self.constants.max_radius(),
            extra,
            |i| kinds[i].in_pressure_equation(),
            &mut self.neighbours,
        );
    }

    /// The evolving state, for a checkpoint.
    pub fn state(&self) -> SimulationState {
        SimulationState {
            settings: self.settings,
            particles: self.particles.clone(),
            body: self.body.clone(),
            time: self.time,
            steps: self.steps,
            removed_fluid: self.removed_fluid,
            dt_scale: self.dt_scale,
            retries: self.retries,
            body_energy: self.body_energy,
            neighbours: (self.list_from_last_step && self.fluid.kinematic_viscosity > 0.0)
                .then(|| self.neighbours.clone()),
        }
    }

    /// Continues from a checkpoint's state (taken from a simulation of the
    /// same case). The thread count stays this simulation's.
    pub fn restore(&mut self, state: SimulationState) {
        self.settings = SolverSettings {
            threads: self.settings.threads,
            ..state.settings
        };
        self.particles = state.particles;
        self.body = state.body;
        self.time = state.time;
        self.steps = state.steps;
        self.removed_fluid = state.removed_fluid;
        self.dt_scale = state.dt_scale;
        self.retries = state.retries;
        self.body_energy = state.body_energy;
        self.list_from_last_step = state.neighbours.is_some();
        if let Some(list) = state.neighbours {
            self.neighbours = list;
        }
        self.fit_work_space();
    }

    /// Steps redone with a smaller time step so far.
    pub fn retries(&self) -> usize {
        self.retries
    }

    /// Advances the simulation by one time step. A step that fails is
    /// redone from its start with half the time step, up to
    /// [`SolverSettings::max_retries`] times; after a retry the time step
    /// grows back by a quarter per step. When the retries are spent the
    /// simulation is left at the step's start and the error says so.
    pub fn step(&mut self) -> Result<StepStats, SimError> {
        let pool = Arc::clone(&self.pool);
        pool.install(|| self.step_with_retries())
    }

    /// The per-particle work arrays sized to the particles.
    fn fit_work_space(&mut self) {
        let n = self.particles.len();
        for v in [
            &mut self.viscous_acceleration,
            &mut self.collision_velocity_change,
            &mut self.pressure_velocity_change,
        ] {
            v.resize(n, DVec2::ZERO);
        }
    }

    fn save_start(&mut self) {
        // Every step: copied into the arrays kept from the last one, and of
        // the body only what moves.
        self.start.particles.copy_from(&self.particles);
        self.start.body = self.body.as_ref().map(BodyState::of);
        self.start.time = self.time;
        self.start.steps = self.steps;
        self.start.removed_fluid = self.removed_fluid;
        self.start.body_energy = self.body_energy;
    }

    fn restore_start(&mut self) {
        // The failed step's list is at its own `r*`, perhaps without the
        // fluid it removed: the retry searches afresh.
        self.list_from_last_step = false;
        self.particles.copy_from(&self.start.particles);
        if let (Some(body), Some(state)) = (&mut self.body, self.start.body) {
            state.put_into(body);
        }
        self.time = self.start.time;
        self.steps = self.start.steps;
        self.removed_fluid = self.start.removed_fluid;
        self.body_energy = self.start.body_energy;
        self.fit_work_space();
    }

    fn step_with_retries(&mut self) -> Result<StepStats, SimError> {
        let max_retries = self.settings.max_retries;
        self.save_start();
        let mut scale = self.dt_scale;
        let mut retries = 0;
        // The time step never shrinks below the one a full ladder of
        // retries reaches from the full step: each retry halves it, and a
        // good step only grows it back by a quarter, so without this floor
        // a particle flying out of the domain (free flight: no shorter step
        // stops it) was chased in ever smaller steps, a Zeno crawl at
        // Δt = 1e-16 s, instead of failing.
        let floor = 0.5f64.powi(max_retries as i32);
        loop {
            match self.step_inner(scale) {
                Ok(mut stats) => {
                    stats.retries = retries;
                    self.retries += retries;
                    self.dt_scale = (scale * 1.25).min(1.0);
                    return Ok(stats);
                }
                Err(cause) => {
                    let last_dt = self.dt_for_speed(self.start_max_speed()) * scale;
                    self.restore_start();
                    if retries == max_retries || scale * 0.5 < floor || !cause.retryable() {
                        self.retries += retries;
                        return Err(if retries == 0 {
                            cause
                        } else {
                            SimError::Unrecovered {
                                retries,
                                last_dt,
                                cause: Box::new(cause),
                            }
                        });
                    }
                    retries += 1;
                    scale *= 0.5;
                }
            }
        }
    }

    /// The largest speed at the saved step start.
    fn start_max_speed(&self) -> f64 {
        let fluid = max_speed(&self.start.particles, None);
        fluid.max(self.start.body.map_or(0.0, |b| b.velocity.abs()))
    }

    /// Fails if a fluid particle moved more than the plausible distance
    /// since the step's start (skipped when particles were removed).
    fn check_displacement(&self) -> Result<(), SimError> {
        let p = &self.particles;
        let before = &self.start.particles;
        if p.len() != before.len() {
            return Ok(());
        }
        let limit = self.settings.max_step_displacement * self.settings.l0;
        let worst = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| (i, p.position[i].distance_squared(before.position[i])))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        let speed_before = self.start_max_speed();
        let speed_after = max_speed(p, None);
        if speed_after > 2.0 * speed_before + 1.0 {
            let index = (0..p.len())
                .filter(|&i| p.kind[i] == ParticleKind::Fluid)
                .max_by(|&a, &b| {
                    p.velocity[a]
                        .length_squared()
                        .total_cmp(&p.velocity[b].length_squared())
                })
                .unwrap_or(0);
            return Err(SimError::SpeedJump {
                index,
                before: speed_before,
                after: speed_after,
                time: self.time,
            });
        }
        if worst.1 > limit * limit {
            return Err(SimError::Jump {
                index: worst.0,
                distance: worst.1.sqrt() / self.settings.l0,
                limit: self.settings.max_step_displacement,
                time: self.time,
            });
        }
        Ok(())
    }

    /// Fails if a body particle is within `0.75 l0` of a wall or dummy wall
    /// particle (neighbour lists of the predicted positions, which reach
    /// further than that): a needle-like keel can pass between two wall
    /// particles `l0` apart at `l0/2` from each.
    fn check_body_clearance(&self) -> Result<(), SimError> {
        let Some(body) = &self.body else {
            return Ok(());
        };
        let p = &self.particles;
        let limit = 0.75 * self.settings.l0;
        for i in body.particle_range() {
            let hit = self.neighbours.of(i).iter().any(|&j| {
                let j = j as usize;
                matches!(p.kind[j], ParticleKind::Wall | ParticleKind::DummyWall)
                    && p.position[j].distance_squared(p.position[i]) < limit * limit
            });
            if hit {
                return Err(SimError::BodyHitWall {
                    x: p.position[i].x,
                    y: p.position[i].y,
                    time: self.time,
                });
            }
        }
        Ok(())
    }

    /// Fails if a free-falling body's `½ M V² + M g y` rose above its start
    /// by more than 5% of the potential energy it has given up so far
    /// (`M g` times its deepest fall), plus round-off.
    fn check_body_energy(&mut self) -> Result<(), SimError> {
        let (Some(body), Some(e)) = (&self.body, &mut self.body_energy) else {
            return Ok(());
        };
        let Some(mass) = body.mass_per_metre() else {
            return Ok(());
        };
        e.lowest_keel = e.lowest_keel.min(body.keel.y);
        let g = -self.fluid.gravity.y;
        let rise = 0.5 * mass * (body.velocity.powi(2) - e.velocity.powi(2))
            + mass * g * (body.keel.y - e.keel);
        let given_up = mass * g * (e.keel - e.lowest_keel);
        let allowed = 0.05 * given_up + 1e-9 * mass * g.abs().max(1.0) * self.settings.l0;
        if rise > allowed {
            return Err(SimError::BodyEnergy {
                rise,
                allowed,
                time: self.time,
            });
        }
        Ok(())
    }

    fn step_inner(&mut self, dt_scale: f64) -> Result<StepStats, SimError> {
        let mut phases = PhaseTimes::default();
        let max_speed = self.max_speed();
        let dt = self.dt_for_speed(max_speed) * dt_scale;
        let s = self.settings;

        // 1. Explicit predictor: u* = u + Δt (ν ∇²u + g), r* = r + Δt u*; the
        // body moves with its velocity of the last step.
        let started = Instant::now();
        let body_dy = self.body.as_ref().map_or(0.0, |b| b.velocity * dt);
        let viscous = self.fluid.kinematic_viscosity > 0.0;
        if viscous {
            if !self.list_from_last_step {
                let t = Instant::now();
                self.rebuild_neighbours();
                phases.neighbours += t.elapsed();
            }
            let p = &self.particles;
            explicit::viscous_accelerations(
                &p.kind,
                &p.position,
                &p.velocity,
                &self.neighbours,
                &self.constants.laplacian,
                self.fluid.kinematic_viscosity,
                &mut self.viscous_acceleration,
            );
        }
        {
            let p = &mut self.particles;
            explicit::predict(
                &p.kind,
                &mut p.position,
                &mut p.velocity,
                self.fluid.gravity,
                viscous.then_some(self.viscous_acceleration.as_slice()),
                dt,
            );
        }
        self.place_body(body_dy);
        self.check_particles()?;
        phases.explicit += started.elapsed();

        let t = Instant::now();
        self.rebuild_neighbours();
        self.list_from_last_step = true;
        phases.neighbours += t.elapsed();
        let segments = Segments::new(&self.segment_along, &self.segment_body);

        // 2. Collision; 3. number density at r*, free surface, connectivity.
        // With a number-density radius under the Laplacian's, the pairs
        // within it are listed first, and the collision (whose distance is
        // under `l0`, so under that radius too) searches those instead of
        // the whole list: the same pairs in the same order. Only a step in
        // which a collision moved particles lists them again after it.
        let t = Instant::now();
        let p = &mut self.particles;
        let separate_near = self.constants.number_density.radius < self.constants.laplacian.radius;
        let extra = (!self.segment_reach.is_empty()).then_some(self.segment_reach.as_slice());
        let list_near = |positions: &[DVec2], near: &mut NeighbourList| {
            self.neighbours
                .within(positions, self.constants.number_density.radius, extra, near);
        };
        if separate_near {
            list_near(&p.position, &mut self.near_neighbours);
        }
        let moved = explicit::collide(
            &p.kind,
            &mut p.position,
            &mut p.velocity,
            if separate_near {
                &self.near_neighbours
            } else {
                &self.neighbours
            },
            s.collision_distance * s.l0,
            s.restitution,
            dt,
            &mut self.collision_velocity_change,
        );
        if separate_near && moved {
            list_near(&p.position, &mut self.near_neighbours);
        }
        let near = if separate_near {
            &self.near_neighbours
        } else {
            &self.neighbours
        };
        {
            let kinds = &p.kind;
            number_density(
                &p.position,
                near,
                self.constants.number_density.radius,
                segments,
                |i| kinds[i].in_pressure_equation(),
                &mut p.number_density,
            );
        }
        let free_surface_particles = surface::set_boundary_conditions(
            &p.kind,
            &p.position,
            &p.number_density,
            &self.neighbours,
            near,
            segments,
            &self.constants,
            &s,
            &mut p.condition,
        );
        phases.explicit += t.elapsed();

        // 4. Pressure Poisson equation.
        let t = Instant::now();
        // With an acoustic damping time the memory is the equation of
        // state's pressure, kept beside the one the particles move with
        // (copied from it where missing: at the first step, after a
        // removal or from an older checkpoint).
        let damped = s.acoustic_damping_time > 0.0;
        if damped && p.state_pressure.len() != p.pressure.len() {
            p.state_pressure.clone_from(&p.pressure);
        }
        let input = EquationInput {
            positions: &p.position,
            velocities: &p.velocity,
            kinds: &p.kind,
            conditions: &p.condition,
            number_density: &p.number_density,
            solved_pressure: extrapolated_warm_start(p, &mut self.warm_start),
            previous_pressure: if damped {
                &p.state_pressure
            } else {
                &p.pressure
            },
            neighbours: &self.neighbours,
            segments,
            cell_order: self.grid.sorted(),
            constants: &self.constants,
            settings: &s,
            density: self.fluid.density,
            dt,
        };
        pressure_equation::assemble(&input, s.ppe_blocks, &mut self.equation);
        phases.ppe_assembly += t.elapsed();
        let t = Instant::now();
        let limits = SolverLimits {
            tolerance: s.ppe_tolerance,
            min_iterations: s.ppe_min_iterations,
            max_iterations: s.ppe_max_iterations,
        };
        let eq = &mut self.equation;
        self.iccg.set_relaxation(s.ppe_mic_relaxation);
        let iccg = &mut self.iccg;
        let mut solve = || {
            iccg.solve(
                &eq.matrix,
                eq.order.starts(),
                &eq.rhs,
                &mut eq.solution,
                limits,
            )
        };
        let report = match &self.one_thread {
            Some(one) => {
                let all = self.solve_threading.choose_all();
                let t = Instant::now();
                let report = if all { solve() } else { one.install(solve) };
                self.solve_threading
                    .record(all, t.elapsed(), report.iterations);
                report
            }
            None => solve(),
        };
        phases.ppe_solve += t.elapsed();
        // A NaN residual fails too.
        if report.relative_residual.is_nan() || report.relative_residual > s.ppe_failure_residual {
            return Err(SimError::PressureSolve {
                iterations: report.iterations,
                residual: report.relative_residual,
                time: self.time,
            });
        }

        // 5. Pressure gradient and correction; body force and motion.
        let t = Instant::now();
        let p = &mut self.particles;
        // This solve's values become the previous ones: a swap, since the
        // scatter below overwrites every entry of `solved_pressure`.
        p.previous_solved_pressure
            .resize(p.solved_pressure.len(), 0.0);
        std::mem::swap(&mut p.previous_solved_pressure, &mut p.solved_pressure);
        projection::scatter_pressure(
            &eq.unknown_of,
            &eq.solution,
            s.clamp_negative_pressure,
            &mut p.solved_pressure,
            &mut p.pressure,
        );
        if damped {
            let tau = pressure_equation::bulk_viscosity_time(&s, dt);
            for ((state, &total), &u) in p
                .state_pressure
                .iter_mut()
                .zip(&p.pressure)
                .zip(&eq.unknown_of)
            {
                *state = if u == pressure_equation::NOT_UNKNOWN {
                    0.0
                } else {
                    pressure_equation::equation_of_state_pressure(*state, total, dt, tau)
                };
            }
        }
        projection::pressure_velocity_change(
            &p.kind,
            &p.condition,
            &p.position,
            &p.pressure,
            near,
            segments,
            &self.constants.number_density,
            s.gradient_correction
                .then_some(s.gradient_correction_min_fill),
            dt / self.fluid.density,
            &mut self.pressure_velocity_change,
        );
        if s.dynamic_stabilization {
            self.predicted_position.clone_from(&p.position);
        }
        explicit::apply_velocity_change(
            &mut p.position,
            &mut p.velocity,
            &self.pressure_velocity_change,
            dt,
        );
        if s.dynamic_stabilization {
            projection::dynamic_stabilization(
                &p.kind,
                &self.predicted_position,
                &p.position,
                &self.neighbours,
                (1.0 - s.courant).max(0.0) * s.l0,
                self.constants.number_density.n0,
                dt,
                &mut self.pressure_velocity_change,
            );
            explicit::apply_velocity_change(
                &mut p.position,
                &mut p.velocity,
                &self.pressure_velocity_change,
                dt,
            );
        }
        if s.particle_shifting > 0.0 {
            self.shift.resize(p.len(), DVec2::ZERO);
            projection::particle_shift(
                &p.kind,
                &p.condition,
                &p.position,
                &p.velocity,
                &self.neighbours,
                segments,
                &self.constants.number_density,
                s.particle_shifting,
                dt,
                &mut self.shift,
            );
            for (x, dr) in p.position.iter_mut().zip(&self.shift) {
                *x += *dr;
            }
        }
        self.move_body(dt);
        self.time += dt;
        self.steps += 1;
        // Before check_particles, which may delete escaped fluid and so
        // shift the indices the neighbour lists hold.
        self.check_body_clearance()?;
        self.check_particles()?;
        self.check_displacement()?;
        self.check_body_energy()?;
        phases.correction += t.elapsed();

        Ok(StepStats {
            step: self.steps,
            time: self.time,
            dt,
            ppe: report,
            ppe_unknowns: self.equation.matrix.rows(),
            free_surface_particles,
            max_speed,
            retries: 0,
            phases,
        })
    }

    /// Fluid force on the body from its surface particles' pressures, each
    /// carried out to the face (see [`RigidBody::fluid_force`]; the body's
    /// acceleration is the last step's), then its motion: for free fall
    /// `a = F_y/M - g`, `V^{n+1} = V^n + Δt a`,
    /// `y^{n+1} = y^n + Δt (V^n + V^{n+1})/2` (exact for constant force).
    fn move_body(&mut self, dt: f64) {
        let Some(body) = &mut self.body else { return };
        let pressures = &self.particles.pressure[body.particle_range()];
        let force = body.pressure_force(pressures, self.fluid.density, self.fluid.gravity);
        body.fluid_force = force;
        let old_velocity = body.velocity;
        match body.motion {
            BodyMotion::FreeFall { mass_per_metre } => {
                body.acceleration = force.y / mass_per_metre + self.fluid.gravity.y;
                body.velocity += body.acceleration * dt;
            }
            BodyMotion::ConstantVelocity | BodyMotion::Fixed => body.acceleration = 0.0,
        }
        body.keel.y += 0.5 * (old_velocity + body.velocity) * dt;
        self.place_body(0.0);
    }
}

/// Largest speed over fluid particles and the body, m/s.
fn max_speed(p: &Particles, body: Option<&RigidBody>) -> f64 {
    let fluid = p
        .velocity
        .iter()
        .zip(&p.kind)
        .filter(|(_, k)| **k == ParticleKind::Fluid)
        .map(|(v, _)| v.length_squared())
        .fold(0.0, f64::max)
        .sqrt();
    let body = body.map_or(0.0, |b| b.velocity.abs());
    fluid.max(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fluid_leaving_the_domain_names_the_setting_that_removes_it() {
        let left = |kind| {
            SimError::LeftDomain {
                index: 7,
                kind,
                x: 0.35,
                y: 0.17,
                time: 0.546,
            }
            .to_string()
        };
        let fluid = left(ParticleKind::Fluid);
        assert!(fluid.starts_with("Fluid particle 7 left the domain at (0.3500, 0.1700) m"));
        assert!(
            fluid.contains("`solver.remove_escaped_fluid = true`"),
            "{fluid}"
        );
        // The setting deletes fluid only: a wall or body particle leaving
        // is a failure it cannot help.
        let wall = left(ParticleKind::Wall);
        assert!(!wall.contains("remove_escaped_fluid"), "{wall}");
    }

    #[test]
    fn the_warm_start_extrapolates_where_both_solves_had_the_particle() {
        let mut p = Particles::default();
        for k in 0..3 {
            p.push(ParticleKind::Fluid, DVec2::new(k as f64, 0.0));
        }
        p.solved_pressure = vec![10.0, 0.0, 7.0];
        let mut out = Vec::new();
        // No earlier solve kept (a checkpoint from before the field): the
        // last solve's values.
        p.previous_solved_pressure.clear();
        assert_eq!(extrapolated_warm_start(&p, &mut out), [10.0, 0.0, 7.0]);
        // Particle 1 was no unknown now, particle 2 none before.
        p.previous_solved_pressure = vec![8.0, 5.0, 0.0];
        assert_eq!(extrapolated_warm_start(&p, &mut out), [12.0, 0.0, 7.0]);
    }

    #[test]
    fn the_solve_runs_the_faster_way_and_times_the_other_now_and_then() {
        use std::time::Duration;
        let mut t = SolveThreading::default();
        // One thread first, then all.
        assert!(!t.choose_all());
        t.record(false, Duration::from_micros(300), 9);
        assert!(t.choose_all());
        t.record(true, Duration::from_micros(500), 9);
        // `solves` solves at `one` and `all` µs per iteration: the choices.
        let run = |t: &mut SolveThreading, solves: u64, one: u64, all: u64| {
            (0..solves)
                .map(|_| {
                    let on_all = t.choose_all();
                    let per = if on_all { all } else { one };
                    t.record(on_all, Duration::from_micros(10 * per), 9);
                    on_all
                })
                .collect::<Vec<bool>>()
        };
        // One thread was faster per iteration (30 against 50 µs): it runs,
        // and all the threads are timed again every REPROBE solves.
        let choices = run(&mut t, 3 * SolveThreading::REPROBE, 30, 50);
        assert_eq!(choices.iter().filter(|&&a| a).count(), 3);
        // The machine changes: all threads become faster (10 µs). The
        // averaged figure reaches one thread's at the next reprobe and
        // passes it at the one after; from then on all threads solve, and
        // one thread is timed once per REPROBE solves.
        let choices = run(&mut t, 4 * SolveThreading::REPROBE, 30, 10);
        let last = &choices[choices.len() - SolveThreading::REPROBE as usize..];
        assert_eq!(last.iter().filter(|&&a| !a).count(), 1);
    }

    /// A 4×4 block of fluid at `l0` = 1 cm moving right at 1 m/s, no
    /// gravity, in a roomy domain.
    fn drifting_block(settings: SolverSettings) -> Simulation {
        let mut particles = fluid_square(4, settings.l0);
        for v in &mut particles.velocity {
            *v = DVec2::X;
        }
        weightless(settings, particles)
    }

    /// `side × side` fluid particles at rest on the lattice of spacing `l0`,
    /// the first at the origin.
    fn fluid_square(side: usize, l0: f64) -> Particles {
        let mut particles = Particles::default();
        for i in 0..side {
            for j in 0..side {
                particles.push(
                    ParticleKind::Fluid,
                    DVec2::new(i as f64 * l0, j as f64 * l0),
                );
            }
        }
        particles
    }

    /// `particles` of water (1000 kg/m³, no viscosity, no gravity) in the
    /// domain [-1, 1]² m.
    fn weightless(settings: SolverSettings, particles: Particles) -> Simulation {
        Simulation::new(SimulationSetup {
            fluid: FluidProperties {
                density: 1000.0,
                kinematic_viscosity: 0.0,
                gravity: DVec2::ZERO,
            },
            settings,
            particles,
            body: None,
            domain: Aabb {
                min: DVec2::splat(-1.0),
                max: DVec2::splat(1.0),
            },
        })
        .expect("simulation builds")
    }

    /// A 10×10 block of viscous water (ν = 1e-3 m²/s) at `l0` = 1 cm,
    /// swirling at up to 1 m/s, no gravity: its particles pass each other,
    /// so its neighbour lists change from step to step.
    fn swirling_viscous_block(settings: SolverSettings) -> Simulation {
        let l0 = settings.l0;
        let mut particles = fluid_square(10, l0);
        for (v, x) in particles.velocity.iter_mut().zip(&particles.position) {
            let (a, b) = (x.x / (10.0 * l0), x.y / (10.0 * l0));
            *v = DVec2::new(
                (std::f64::consts::PI * b).sin(),
                -(std::f64::consts::PI * a).cos(),
            );
        }
        let mut sim = weightless(settings, particles);
        sim.fluid.kinematic_viscosity = 1e-3;
        sim
    }

    fn viscous_settings() -> SolverSettings {
        SolverSettings {
            l0: 0.01,
            courant: 0.2,
            max_dt: 1e-3,
            threads: 1,
            ..SolverSettings::default()
        }
    }

    /// A viscous step takes its viscous term over the list the last step
    /// built (`list_from_last_step`), so that list is part of the state: a
    /// simulation restored from a state continues to the same bits, and
    /// one restored without the list (searching afresh at `r^n`) does not
    /// at every step.
    #[test]
    fn a_viscous_step_starts_from_the_last_steps_list_and_a_state_carries_it() {
        let mut sim = swirling_viscous_block(viscous_settings());
        let mut differed = 0;
        for _ in 0..40 {
            sim.step().expect("the block swirls");
            assert!(sim.list_from_last_step);
            let state = sim.state();
            assert!(state.neighbours.is_some());
            let mut with_list = swirling_viscous_block(viscous_settings());
            with_list.restore(state.clone());
            let mut without = swirling_viscous_block(viscous_settings());
            without.restore(SimulationState {
                neighbours: None,
                ..state
            });
            assert!(!without.list_from_last_step);
            sim.step().expect("steps");
            with_list.step().expect("steps");
            without.step().expect("steps");
            assert_eq!(sim.particles.position, with_list.particles.position);
            assert_eq!(sim.particles.velocity, with_list.particles.velocity);
            if without.particles.velocity != sim.particles.velocity {
                differed += 1;
            }
        }
        // The list a step starts from is not the one a fresh search finds.
        assert!(
            differed > 0,
            "a fresh search gave the same bits at every step"
        );
        // An inviscid simulation searches once a step and keeps no list.
        let mut inviscid = drifting_block(viscous_settings());
        inviscid.step().expect("drifts");
        assert!(inviscid.state().neighbours.is_none());
    }

    /// Fluid deleted for leaving the domain shifts the indices the list
    /// holds, so a deletion at the end of a step (after the step's search)
    /// makes the next viscous step search afresh.
    #[test]
    fn fluid_deleted_after_the_search_makes_the_next_viscous_step_search_again() {
        let settings = SolverSettings {
            remove_escaped_fluid: true,
            ..viscous_settings()
        };
        let mut sim = swirling_viscous_block(settings);
        sim.step().expect("the block swirls");
        assert!(sim.list_from_last_step);
        // As if the correction had carried particle 3 out of the domain.
        sim.particles.position[3] = DVec2::splat(2.0);
        sim.check_particles().expect("escaped fluid is deleted");
        assert_eq!(sim.removed_fluid(), 1);
        assert!(!sim.list_from_last_step);
        assert!(sim.state().neighbours.is_none());
        sim.step().expect("steps on with a fresh search");
        assert!(sim.list_from_last_step);
        let n = sim.particles.len();
        assert_eq!(sim.neighbours.len(), n);
        assert!(sim.neighbours.indices.iter().all(|&j| (j as usize) < n));
    }

    #[test]
    fn a_failed_step_is_redone_with_half_the_time_step() {
        // Δt = C l0 / u = 1 ms moves the block 0.1 l0: above the limit.
        let settings = SolverSettings {
            l0: 0.01,
            courant: 1.0,
            max_dt: 1e-3,
            max_step_displacement: 0.07,
            threads: 1,
            ..SolverSettings::default()
        };
        let mut sim = drifting_block(settings);
        let first = sim.step().expect("the retry succeeds");
        assert_eq!(first.retries, 1);
        assert!((first.dt - 0.5e-3).abs() < 1e-15, "{}", first.dt);
        assert!((sim.time() - 0.5e-3).abs() < 1e-15);
        assert_eq!(sim.steps(), 1);
        // The step grows back by a quarter: 0.625 ms (0.0625 l0) passes.
        let second = sim.step().expect("passes");
        assert_eq!(second.retries, 0);
        assert!((second.dt - 0.625e-3).abs() < 1e-15, "{}", second.dt);
        // 0.78 ms (0.078 l0) fails once more.
        let third = sim.step().expect("the retry succeeds");
        assert_eq!(third.retries, 1);
        assert_eq!(sim.retries(), 2);
    }

    #[test]
    fn spent_retries_leave_the_state_of_the_steps_start() {
        let settings = SolverSettings {
            l0: 0.01,
            courant: 1.0,
            max_dt: 1e-3,
            max_step_displacement: 0.001,
            max_retries: 2,
            threads: 1,
            ..SolverSettings::default()
        };
        let mut sim = drifting_block(settings);
        let before = sim.particles().position.clone();
        let error = sim.step().expect_err("no retry gets under 0.001 l0");
        match &error {
            SimError::Unrecovered {
                retries,
                last_dt,
                cause,
            } => {
                assert_eq!(*retries, 2);
                assert!((last_dt - 0.25e-3).abs() < 1e-15, "{last_dt}");
                assert!(matches!(**cause, SimError::Jump { .. }), "{cause}");
            }
            other => panic!("{other}"),
        }
        assert!(error.to_string().contains("after 2 retries"), "{error}");
        assert!(matches!(error.cause(), SimError::Jump { .. }));
        assert_eq!(sim.particles().position, before);
        assert_eq!(sim.time(), 0.0);
        assert_eq!(sim.steps(), 0);
    }

    #[test]
    fn without_retries_the_first_failure_is_returned_as_it_is() {
        let settings = SolverSettings {
            l0: 0.01,
            courant: 1.0,
            max_dt: 1e-3,
            max_step_displacement: 0.001,
            max_retries: 0,
            threads: 1,
            ..SolverSettings::default()
        };
        let mut sim = drifting_block(settings);
        assert!(matches!(sim.step(), Err(SimError::Jump { .. })));
    }

    /// Amplitude of the divergent test wave, m/s, and the block's spacing, m.
    const WAVE_AMPLITUDE: f64 = 1e-3;
    const BLOCK_L0: f64 = 0.01;

    /// Mean `|∇·u|` of `u_x = A sin(2πx/λ + 0.3)` over the middle of a
    /// 64 × 40 block of fluid (`l0` = 1 cm, no gravity, free surface all
    /// round) before and after one step of the wedge cases' divergence
    /// source (γ = 0, incompressible, Laplacian radius 2.1 `l0`).
    fn divergence_before_and_after_one_step(wavelength_in_l0: f64) -> (f64, f64) {
        use super::super::neighbours::grid_and_list_for_test;
        use super::super::settings::{PressureSource, SurfaceDetection};
        let l0 = BLOCK_L0;
        let settings = SolverSettings {
            l0,
            courant: 1.0,
            max_dt: 1e-3,
            radius_laplacian: 2.1,
            pressure_source: PressureSource::Mixed,
            mixed_source_weight: 0.0,
            sound_speed: 0.0,
            surface_detection: SurfaceDetection::NeighbourDistribution,
            ppe_tolerance: 1e-10,
            ppe_max_iterations: 1000,
            clamp_negative_pressure: false,
            collision_distance: 0.0,
            threads: 1,
            ..SolverSettings::default()
        };
        let mut particles = Particles::default();
        for i in 0..64 {
            for j in 0..40 {
                let x = DVec2::new(i as f64 - 32.0, j as f64 - 20.0) * l0;
                particles.push(ParticleKind::Fluid, x);
            }
        }
        let k = std::f64::consts::TAU / (wavelength_in_l0 * l0);
        for (v, x) in particles.velocity.iter_mut().zip(&particles.position) {
            *v = DVec2::new(WAVE_AMPLITUDE * (k * x.x + 0.3).sin(), 0.0);
        }
        let mut sim = weightless(settings, particles);
        let c = sim.constants().number_density;
        // Mean |∇·u| over the particles at least 11 l0 from the surface.
        let divergence = |p: &Particles| {
            let (_, list) = grid_and_list_for_test(&p.position, c.radius);
            let middle: Vec<f64> = (0..p.len())
                .filter(|&i| p.position[i].x.abs() < 0.2 && p.position[i].y.abs() < 0.08)
                .map(|i| {
                    let (_, d) = super::super::operators::density_rate_and_divergence(
                        i,
                        &p.position,
                        &p.velocity,
                        &list,
                        &c,
                        Segments::NONE,
                        |_| true,
                    );
                    d.abs()
                })
                .collect();
            middle.iter().sum::<f64>() / middle.len() as f64
        };
        let before = divergence(sim.particles());
        sim.step().expect("steps");
        (before, divergence(sim.particles()))
    }

    /// One step's correction takes a long-wave divergence out: what it
    /// leaves at 32 `l0` is 1 % on a lattice; at 8 `l0` 15 %, at 4 `l0`
    /// half, the approximate projection's limit (docs/pressure.md, "What
    /// one correction takes out").
    #[test]
    fn one_correction_removes_a_long_wave_divergence() {
        let (before, after) = divergence_before_and_after_one_step(32.0);
        // A/(λ/2π) · 2/π: the sine's mean |∂u/∂x|, which the operator reads.
        let exact =
            WAVE_AMPLITUDE * std::f64::consts::TAU / (32.0 * BLOCK_L0) * 2.0 / std::f64::consts::PI;
        assert!(
            (before / exact - 1.0).abs() < 0.1,
            "{before} against {exact}"
        );
        assert!(after < 0.03 * before, "{after} of {before} left");
        let (before, after) = divergence_before_and_after_one_step(8.0);
        assert!(after < 0.25 * before, "{after} of {before} left at 8 l0");
    }
}
