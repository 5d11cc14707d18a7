//! The semi-implicit MPS step (the paper's Figure 2) over a scene.

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec2;

use super::body::{BodyMotion, RigidBody};
use super::kernel::KernelConstants;
use super::neighbours::{Aabb, CellGrid, NeighbourList};
use super::operators::number_density;
use super::particles::{ParticleKind, Particles};
use super::ppe::{Iccg, SolveReport, SolverLimits};
use super::pressure_equation::{self, EquationInput, PressureEquation};
use super::settings::SolverSettings;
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
    /// Wall time per phase.
    pub phases: PhaseTimes,
}

/// Why a step failed. The simulation keeps its state from before the
/// failing step's end; it should not be stepped again.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A particle left the domain.
    #[error("{kind:?} particle {index} left the domain at ({x:.4}, {y:.4}) m at t = {time:.5} s")]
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
    /// The solver's thread pool could not be made.
    #[error("cannot start the solver's thread pool: {0}")]
    ThreadPool(String),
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
    equation: PressureEquation,
    iccg: Iccg,
    /// `ν ∇²u` of the fluid particles, m/s².
    viscous_acceleration: Vec<DVec2>,
    /// Velocity change of the collision model, m/s.
    collision_velocity_change: Vec<DVec2>,
    /// Velocity change of the pressure gradient, m/s.
    pressure_velocity_change: Vec<DVec2>,
    time: f64,
    steps: u64,
    removed_fluid: usize,
    pool: Arc<rayon::ThreadPool>,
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
        let grid = CellGrid::new(setup.domain, constants.max_radius())
            .with_column_order(extent.x > extent.y);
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
            equation: PressureEquation::default(),
            iccg: Iccg::default(),
            viscous_acceleration: vec![DVec2::ZERO; n],
            collision_velocity_change: vec![DVec2::ZERO; n],
            pressure_velocity_change: vec![DVec2::ZERO; n],
            time: 0.0,
            steps: 0,
            removed_fluid: 0,
            pool: Arc::new(pool),
        };
        sim.place_body(0.0);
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
        }
    }

    /// Changes the settings that can change between two steps without a reset.
    pub fn set_live_settings(&mut self, live: LiveSettings) {
        self.settings.courant = live.courant;
        self.settings.ppe_tolerance = live.ppe_tolerance;
        self.settings.surface_threshold = live.surface_threshold;
        self.settings.gradient_correction = live.gradient_correction;
        self.settings.remove_escaped_fluid = live.remove_escaped_fluid;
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
        let p = &self.particles;
        let fluid = p
            .velocity
            .iter()
            .zip(&p.kind)
            .filter(|(_, k)| **k == ParticleKind::Fluid)
            .map(|(v, _)| v.length_squared())
            .fold(0.0, f64::max)
            .sqrt();
        let body = self.body.as_ref().map_or(0.0, |b| b.velocity.abs());
        fluid.max(body)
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

    fn rebuild_neighbours(&mut self) {
        self.grid.rebuild(&self.particles.position);
        // Only particles in the pressure equation need their own neighbours:
        // dummies are read as neighbours (number density, viscosity) only.
        let kinds = &self.particles.kind;
        self.grid.neighbour_list_of(
            &self.particles.position,
            self.constants.max_radius(),
            |i| kinds[i].in_pressure_equation(),
            &mut self.neighbours,
        );
    }

    /// Advances the simulation by one time step.
    pub fn step(&mut self) -> Result<StepStats, SimError> {
        let pool = Arc::clone(&self.pool);
        pool.install(|| self.step_inner())
    }

    fn step_inner(&mut self) -> Result<StepStats, SimError> {
        let mut phases = PhaseTimes::default();
        let max_speed = self.max_speed();
        let dt = self.dt_for_speed(max_speed);
        let s = self.settings;

        // 1. Explicit predictor: u* = u + Δt (ν ∇²u + g), r* = r + Δt u*; the
        // body moves with its velocity of the last step.
        let started = Instant::now();
        let body_dy = self.body.as_ref().map_or(0.0, |b| b.velocity * dt);
        let viscous = self.fluid.kinematic_viscosity > 0.0;
        if viscous {
            let t = Instant::now();
            self.rebuild_neighbours();
            phases.neighbours += t.elapsed();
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
        phases.neighbours += t.elapsed();

        // 2. Collision; 3. number density at r*, free surface, connectivity.
        let t = Instant::now();
        let p = &mut self.particles;
        explicit::collide(
            &p.kind,
            &mut p.position,
            &mut p.velocity,
            &self.neighbours,
            s.collision_distance * s.l0,
            s.restitution,
            dt,
            &mut self.collision_velocity_change,
        );
        {
            let kinds = &p.kind;
            number_density(
                &p.position,
                &self.neighbours,
                self.constants.number_density.radius,
                |i| kinds[i].in_pressure_equation(),
                &mut p.number_density,
            );
        }
        let free_surface_particles = surface::set_boundary_conditions(
            &p.kind,
            &p.position,
            &p.number_density,
            &self.neighbours,
            &self.constants,
            &s,
            &mut p.condition,
        );
        phases.explicit += t.elapsed();

        // 4. Pressure Poisson equation.
        let t = Instant::now();
        let input = EquationInput {
            positions: &p.position,
            velocities: &p.velocity,
            kinds: &p.kind,
            conditions: &p.condition,
            number_density: &p.number_density,
            solved_pressure: &p.solved_pressure,
            neighbours: &self.neighbours,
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
        let report = self.iccg.solve(
            &eq.matrix,
            eq.order.starts(),
            &eq.rhs,
            &mut eq.solution,
            limits,
        );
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
        projection::scatter_pressure(
            &eq.unknown_of,
            &eq.solution,
            s.clamp_negative_pressure,
            &mut p.solved_pressure,
            &mut p.pressure,
        );
        projection::pressure_velocity_change(
            &p.kind,
            &p.condition,
            &p.position,
            &p.pressure,
            &self.neighbours,
            &self.constants.number_density,
            s.gradient_correction
                .then_some(s.gradient_correction_min_fill),
            dt / self.fluid.density,
            &mut self.pressure_velocity_change,
        );
        explicit::apply_velocity_change(
            &mut p.position,
            &mut p.velocity,
            &self.pressure_velocity_change,
            dt,
        );
        self.move_body(dt);
        self.time += dt;
        self.steps += 1;
        self.check_particles()?;
        phases.correction += t.elapsed();

        Ok(StepStats {
            step: self.steps,
            time: self.time,
            dt,
            ppe: report,
            ppe_unknowns: self.equation.matrix.rows(),
            free_surface_particles,
            max_speed,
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
