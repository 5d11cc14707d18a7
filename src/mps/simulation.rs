//! The semi-implicit MPS step (the paper's Figure 2) over a scene.

use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec2;
use rayon::prelude::*;

use super::body::{BodyMotion, RigidBody};
use super::kernel::{KernelConstants, weight};
use super::neighbours::{Aabb, CellGrid, NeighbourList};
use super::operators::{
    DIMENSION, corrected_gradient_with_reference, number_density, vector_laplacian_at,
};
use super::particles::{ParticleKind, Particles, PressureCondition};
use super::ppe::{BlockOrder, Iccg, SolveReport, SolverLimits, SparseSymmetric};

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

/// Numerical settings of the method, with the paper's Table 1 as defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverSettings {
    /// Courant number `C`: `Δt ≤ C l0 / u_max`.
    pub courant: f64,
    /// Largest time step, s.
    pub max_dt: f64,
    /// Interaction radius for number density and gradient, in units of `l0`.
    pub radius_number_density: f64,
    /// Interaction radius for the Laplacian, in units of `l0`.
    pub radius_laplacian: f64,
    /// Free-surface (Dirichlet) threshold β: a fluid particle with `n* < β n0` has `P = 0`.
    pub surface_threshold: f64,
    /// The same threshold for wall and body-surface particles. Their solid
    /// side is always full, so water standing a little off the wall lowers
    /// their `n*` by a few percent without exposing them to air; with the
    /// fluid's β such wetted particles got `P = 0` (2.3 % of a fixed wedge's
    /// submerged surface particles).
    pub solid_surface_threshold: f64,
    /// Relative residual at which the pressure solve has converged.
    pub ppe_tolerance: f64,
    /// Pressure-solve iterations always done.
    pub ppe_min_iterations: usize,
    /// Pressure-solve iterations at most.
    pub ppe_max_iterations: usize,
    /// A step whose final relative residual is above this fails (the solve diverged).
    pub ppe_failure_residual: f64,
    /// Particles closer than this (units of `l0`) that approach each other collide.
    pub collision_distance: f64,
    /// Restitution coefficient of the collision model.
    pub restitution: f64,
    /// Artificial compressibility added to the pressure equation's diagonal, 1/Pa
    /// (Koshizuka's sample code: 0.45e-9; the paper: 0).
    pub compressibility: f64,
    /// Factor on the source term of the pressure equation (Koshizuka's sample code: 0.2; the paper: 1).
    pub source_relaxation: f64,
    /// Clamp negative pressures to zero after the solve.
    pub clamp_negative_pressure: bool,
    /// Fluid particles that leave the domain are deleted and counted
    /// ([`Simulation::removed_fluid`]) instead of failing the run; solid
    /// particles leaving it still fail.
    pub remove_escaped_fluid: bool,
    /// Pressure gradient with the first-order corrective matrix
    /// ([`corrected_gradient_with_reference`]) for interior fluid particles
    /// whose neighbourhood is nearly full; false: the paper's plain
    /// stabilised form everywhere.
    pub gradient_correction: bool,
    /// Fill (determinant of the neighbourhood matrix over the lattice's) from
    /// which the correction applies; below it the plain form is kept.
    pub gradient_correction_min_fill: f64,
    /// Solver threads (0: as many as the machine has).
    pub threads: usize,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            courant: 0.2,
            max_dt: 1e-3,
            radius_number_density: 2.1,
            radius_laplacian: 4.0,
            surface_threshold: 0.97,
            solid_surface_threshold: 0.90,
            ppe_tolerance: 1e-6,
            ppe_min_iterations: 10,
            ppe_max_iterations: 100,
            ppe_failure_residual: 1e-2,
            collision_distance: 0.5,
            restitution: 0.2,
            compressibility: 0.45e-9,
            source_relaxation: 0.2,
            clamp_negative_pressure: true,
            gradient_correction: true,
            gradient_correction_min_fill: 0.9,
            remove_escaped_fluid: false,
            threads: 0,
        }
    }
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
    /// Initial particle spacing `l0`, m.
    pub l0: f64,
    /// Fluid properties.
    pub fluid: FluidProperties,
    /// Numerical settings.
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
    l0: f64,
    fluid: FluidProperties,
    settings: SolverSettings,
    constants: KernelConstants,
    particles: Particles,
    body: Option<RigidBody>,
    domain: Aabb,
    grid: CellGrid,
    neighbours: NeighbourList,
    matrix: SparseSymmetric,
    rhs: Vec<f64>,
    solution: Vec<f64>,
    unknown_of: Vec<u32>,
    /// The unknowns' order for the parallel preconditioner.
    order: BlockOrder,
    iccg: Iccg,
    scratch_vectors: Vec<DVec2>,
    time: f64,
    steps: u64,
    removed_fluid: usize,
    pool: Arc<rayon::ThreadPool>,
}

const NOT_UNKNOWN: u32 = u32::MAX;

impl Simulation {
    /// Builds a simulation, computing `n0` and `λ` for both radii.
    pub fn new(setup: SimulationSetup) -> Result<Self, SimError> {
        let l0 = setup.l0;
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
            l0,
            fluid: setup.fluid,
            settings: setup.settings,
            constants,
            particles: setup.particles,
            body: setup.body,
            domain: setup.domain,
            grid,
            neighbours: NeighbourList::default(),
            matrix: SparseSymmetric::default(),
            rhs: Vec::new(),
            solution: Vec::new(),
            unknown_of: vec![NOT_UNKNOWN; n],
            order: BlockOrder::default(),
            iccg: Iccg::default(),
            scratch_vectors: vec![DVec2::ZERO; n],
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
        self.l0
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
                .min(self.settings.courant * self.l0 / speed)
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
            self.scratch_vectors.truncate(n);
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

        // 1. Explicit predictor: u* = u + Δt (ν ∇²u + g), r* = r + Δt u*; the
        // body moves with its velocity of the last step.
        let started = Instant::now();
        let body_dy = self.body.as_ref().map_or(0.0, |b| b.velocity * dt);
        if self.fluid.kinematic_viscosity > 0.0 {
            let t = Instant::now();
            self.rebuild_neighbours();
            phases.neighbours += t.elapsed();
            self.viscous_accelerations();
        }
        self.predict(dt);
        self.place_body(body_dy);
        self.check_particles()?;
        phases.explicit += started.elapsed();

        let t = Instant::now();
        self.rebuild_neighbours();
        phases.neighbours += t.elapsed();

        // 2. Collision; 3. number density at r*, free surface, connectivity.
        let t = Instant::now();
        self.collide(dt);
        let radius_nd = self.constants.number_density.radius;
        {
            let kinds = &self.particles.kind;
            number_density(
                &self.particles.position,
                &self.neighbours,
                radius_nd,
                |i| kinds[i].in_pressure_equation(),
                &mut self.particles.number_density,
            );
        }
        let free_surface_particles = self.set_boundary_conditions();
        phases.explicit += t.elapsed();

        // 4. Pressure Poisson equation.
        let t = Instant::now();
        self.assemble_pressure_equation(dt);
        phases.ppe_assembly += t.elapsed();
        let t = Instant::now();
        let limits = SolverLimits {
            tolerance: self.settings.ppe_tolerance,
            min_iterations: self.settings.ppe_min_iterations,
            max_iterations: self.settings.ppe_max_iterations,
        };
        let report = self.iccg.solve(
            &self.matrix,
            self.order.starts(),
            &self.rhs,
            &mut self.solution,
            limits,
        );
        phases.ppe_solve += t.elapsed();
        // A NaN residual fails too.
        if report.relative_residual.is_nan()
            || report.relative_residual > self.settings.ppe_failure_residual
        {
            return Err(SimError::PressureSolve {
                iterations: report.iterations,
                residual: report.relative_residual,
                time: self.time,
            });
        }

        // 5. Pressure gradient and correction; body force and motion.
        let t = Instant::now();
        self.scatter_pressure();
        self.correct(dt);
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
            ppe_unknowns: self.matrix.rows(),
            free_surface_particles,
            max_speed,
            phases,
        })
    }

    /// `ν ∇²u` of every fluid particle into `scratch_vectors` (all particles
    /// count as neighbours; walls carry zero velocity, bodies their own).
    fn viscous_accelerations(&mut self) {
        let nu = self.fluid.kinematic_viscosity;
        let p = &self.particles;
        let list = &self.neighbours;
        let c = &self.constants.laplacian;
        self.scratch_vectors
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, a)| {
                *a = if p.kind[i] == ParticleKind::Fluid {
                    vector_laplacian_at(i, &p.position, &p.velocity, list, c) * nu
                } else {
                    DVec2::ZERO
                };
            });
    }

    fn predict(&mut self, dt: f64) {
        let g = self.fluid.gravity;
        let viscous = self.fluid.kinematic_viscosity > 0.0;
        let scratch = &self.scratch_vectors;
        let p = &mut self.particles;
        p.position
            .par_iter_mut()
            .zip(p.velocity.par_iter_mut())
            .zip(p.kind.par_iter())
            .enumerate()
            .for_each(|(i, ((x, v), k))| {
                if *k == ParticleKind::Fluid {
                    let a = if viscous { g + scratch[i] } else { g };
                    *v += a * dt;
                    *x += *v * dt;
                }
            });
    }

    /// Collision model: fluid particle pairs closer than the collision
    /// distance that approach each other exchange momentum with restitution
    /// `e`; equal masses between fluid particles, solids as infinitely heavy.
    /// Velocities change by `Δv_i = -Σ_j m_j/(m_i+m_j) (1+e) (v_ij·e_ij) e_ij`
    /// (Jacobi-style, from the velocities before the collision), positions by `Δv_i Δt`.
    fn collide(&mut self, dt: f64) {
        let distance = self.settings.collision_distance * self.l0;
        let d2 = distance * distance;
        let e = self.settings.restitution;
        let p = &self.particles;
        let list = &self.neighbours;
        self.scratch_vectors
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, dv)| {
                *dv = DVec2::ZERO;
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let xi = p.position[i];
                let vi = p.velocity[i];
                for &j in list.of(i) {
                    let j = j as usize;
                    let r = p.position[j] - xi;
                    let r2 = r.length_squared();
                    if r2 >= d2 || r2 == 0.0 {
                        continue;
                    }
                    let unit = r / r2.sqrt();
                    let approach = (vi - p.velocity[j]).dot(unit);
                    if approach > 0.0 {
                        let share = if p.kind[j] == ParticleKind::Fluid {
                            0.5
                        } else {
                            1.0
                        };
                        *dv -= unit * (share * (1.0 + e) * approach);
                    }
                }
            });
        let dv = &self.scratch_vectors;
        let p = &mut self.particles;
        p.velocity
            .par_iter_mut()
            .zip(p.position.par_iter_mut())
            .zip(dv.par_iter())
            .for_each(|((v, x), d)| {
                *v += *d;
                *x += *d * dt;
            });
    }

    /// Free surface by `n* < β n0`, then excludes every group of interior
    /// particles not connected (through Laplacian neighbours) to a
    /// free-surface particle, whose equations would be singular.
    /// Returns the number of free-surface particles.
    fn set_boundary_conditions(&mut self) -> usize {
        let n0 = self.constants.number_density.n0;
        let fluid_threshold = self.settings.surface_threshold * n0;
        let solid_threshold = self.settings.solid_surface_threshold * n0;
        let p = &mut self.particles;
        p.condition
            .par_iter_mut()
            .zip(p.kind.par_iter().zip(p.number_density.par_iter()))
            .for_each(|(c, (k, n))| {
                *c = if !k.in_pressure_equation() {
                    PressureCondition::Excluded
                } else if *n
                    < if k.is_solid() {
                        solid_threshold
                    } else {
                        fluid_threshold
                    }
                {
                    PressureCondition::FreeSurface
                } else {
                    PressureCondition::Interior
                };
            });
        let n = p.len();
        let radius2 = self.constants.laplacian.radius * self.constants.laplacian.radius;
        let mut reached: Vec<bool> = p
            .condition
            .iter()
            .map(|c| *c == PressureCondition::FreeSurface)
            .collect();
        let mut stack: Vec<u32> = (0..n as u32).filter(|&i| reached[i as usize]).collect();
        let surface = stack.len();
        while let Some(i) = stack.pop() {
            let i = i as usize;
            let xi = p.position[i];
            for &j in self.neighbours.of(i) {
                let j = j as usize;
                if !reached[j]
                    && p.condition[j] == PressureCondition::Interior
                    && (p.position[j] - xi).length_squared() < radius2
                {
                    reached[j] = true;
                    stack.push(j as u32);
                }
            }
        }
        for (c, r) in p.condition.iter_mut().zip(&reached) {
            if *c == PressureCondition::Interior && !r {
                *c = PressureCondition::Excluded;
            }
        }
        surface
    }

    /// Assembles `Σ_j a_ij (P_i - P_j) + (ρ κ/Δt²) P_i = r ρ/Δt² (n*_i - n0)/n0`
    /// for every interior particle, with `a_ij = (2d/(λ n0)) w(r_ij)` over
    /// neighbours in the equation (Eqs. 10 and 12; `κ` the compressibility,
    /// `r` the source relaxation). Free-surface neighbours enter with `P_j = 0`.
    fn assemble_pressure_equation(&mut self, dt: f64) {
        let p = &self.particles;
        let n = p.len();
        self.unknown_of.clear();
        self.unknown_of.resize(n, NOT_UNKNOWN);
        // Unknowns first numbered in the grid's cell order, the order of
        // every neighbour row (so each row's columns come out ascending, and
        // the preconditioner's blocks are spatial slabs), then put in the
        // preconditioner's block order, in which the matrix is assembled.
        let mut rows = 0u32;
        for &i in self.grid.sorted() {
            let i = i as usize;
            if p.condition[i] == PressureCondition::Interior {
                self.unknown_of[i] = rows;
                rows += 1;
            }
        }
        let rows = rows as usize;
        let lap = self.constants.laplacian;
        let coefficient = 2.0 * DIMENSION / (lap.lambda * lap.n0);
        let rho = self.fluid.density;
        let diagonal_shift = rho * self.settings.compressibility / (dt * dt);
        let source = self.settings.source_relaxation * rho / (dt * dt);
        let n0 = self.constants.number_density.n0;
        let list = &self.neighbours;
        let cell_rows: Vec<u32> = {
            let unknown_of = &self.unknown_of;
            self.grid
                .sorted()
                .iter()
                .copied()
                .filter(|&i| unknown_of[i as usize] != NOT_UNKNOWN)
                .collect()
        };

        // Entries per row: its unknown neighbours at `0 < r < r_e` plus the
        // diagonal, and its last column in cell order. The fill applies
        // exactly this test (no square root), and keeps an entry whose weight
        // rounds to 0 at `r` within an ulp of `r_e`: a row counted longer
        // than it is filled would leave column-0 entries behind (out of
        // bounds in the sweeps).
        let radius2 = lap.radius * lap.radius;
        let in_reach = |r2: f64| r2 > 0.0 && r2 < radius2;
        let (counts, last_column): (Vec<usize>, Vec<u32>) = {
            let unknown_of = &self.unknown_of;
            cell_rows
                .par_iter()
                .map(|&i| {
                    let i = i as usize;
                    let xi = p.position[i];
                    let mut count = 1;
                    let mut last = unknown_of[i];
                    for &j in list.of(i) {
                        let col = unknown_of[j as usize];
                        if col != NOT_UNKNOWN
                            && in_reach((p.position[j as usize] - xi).length_squared())
                        {
                            count += 1;
                            last = last.max(col);
                        }
                    }
                    (count, last)
                })
                .unzip()
        };
        self.order
            .compute(&last_column, self.pool.current_num_threads());
        let order = &self.order;
        let new_of = order.new_of();
        self.unknown_of.par_iter_mut().for_each(|u| {
            if *u != NOT_UNKNOWN {
                *u = new_of[*u as usize];
            }
        });
        let unknown_of = &self.unknown_of;
        // Particle of each row, in block order.
        let row_particles: Vec<u32> = order
            .order()
            .iter()
            .map(|&old| cell_rows[old as usize])
            .collect();

        let m = &mut self.matrix;
        m.row_offsets.clear();
        m.row_offsets.push(0);
        let mut total = 0;
        for &old in order.order() {
            total += counts[old as usize];
            m.row_offsets.push(total);
        }
        m.columns.clear();
        m.columns.resize(total, 0);
        m.values.clear();
        m.values.resize(total, 0.0);
        m.diagonal.clear();
        m.diagonal.resize(rows, 0);
        self.rhs.clear();
        self.rhs.resize(rows, 0.0);

        let mut row_slices: Vec<(&mut [u32], &mut [f64])> = Vec::with_capacity(rows);
        let mut cols_rest = m.columns.as_mut_slice();
        let mut vals_rest = m.values.as_mut_slice();
        for w in m.row_offsets.windows(2) {
            let (ch, ct) = cols_rest.split_at_mut(w[1] - w[0]);
            let (vh, vt) = vals_rest.split_at_mut(w[1] - w[0]);
            row_slices.push((ch, vh));
            cols_rest = ct;
            vals_rest = vt;
        }
        row_slices
            .into_par_iter()
            .zip(m.diagonal.par_iter_mut())
            .zip(self.rhs.par_iter_mut())
            .zip(row_particles.par_iter())
            .for_each(|((((cols, vals), diag_pos), b), &i)| {
                let i = i as usize;
                let row = unknown_of[i];
                let xi = p.position[i];
                let mut diag = diagonal_shift;
                let mut k = 0;
                let mut diag_placed = false;
                let mut place = |col: u32, value: f64, k: &mut usize| {
                    if !diag_placed && col > row {
                        *diag_pos = *k;
                        cols[*k] = row;
                        *k += 1;
                        diag_placed = true;
                    }
                    cols[*k] = col;
                    vals[*k] = value;
                    *k += 1;
                };
                // Columns ascend in block order when the block-interior
                // ones (in cell order) come before the separator ones.
                let mut separators = false;
                for &j in list.of(i) {
                    let ju = j as usize;
                    if !p.kind[ju].in_pressure_equation() {
                        continue;
                    }
                    let r2 = (p.position[ju] - xi).length_squared();
                    if !in_reach(r2) {
                        continue;
                    }
                    let a = coefficient * weight(r2.sqrt(), lap.radius);
                    diag += a;
                    let col = unknown_of[ju];
                    if col != NOT_UNKNOWN {
                        if order.is_separator(col) {
                            separators = true;
                        } else {
                            place(col, -a, &mut k);
                        }
                    }
                }
                if separators {
                    for &j in list.of(i) {
                        let col = unknown_of[j as usize];
                        if col == NOT_UNKNOWN || !order.is_separator(col) {
                            continue;
                        }
                        let r2 = (p.position[j as usize] - xi).length_squared();
                        if in_reach(r2) {
                            place(col, -coefficient * weight(r2.sqrt(), lap.radius), &mut k);
                        }
                    }
                }
                if !diag_placed {
                    *diag_pos = k;
                    cols[k] = row;
                }
                vals[*diag_pos] = diag;
                *b = source * (p.number_density[i] - n0) / n0;
            });
        // Convert each row's local diagonal position into a global one.
        for (r, d) in m.diagonal.iter_mut().enumerate() {
            *d += m.row_offsets[r];
        }
        // Warm start from the last solve's own solution: the clamped
        // pressure would put back the negative values it cut (24% more
        // iterations while a still tank settles).
        self.solution.clear();
        self.solution
            .extend(row_particles.iter().map(|&i| p.solved_pressure[i as usize]));
    }

    /// Writes the solution back: unknowns get theirs, every other particle 0;
    /// negative pressures are clamped to 0 when the settings say so (the
    /// solve's own value is kept as the next warm start).
    fn scatter_pressure(&mut self) {
        let clamp = self.settings.clamp_negative_pressure;
        let unknown_of = &self.unknown_of;
        let solution = &self.solution;
        let p = &mut self.particles;
        p.pressure
            .par_iter_mut()
            .zip(p.solved_pressure.par_iter_mut())
            .enumerate()
            .for_each(|(i, (pr, solved))| {
                let u = unknown_of[i];
                *solved = if u == NOT_UNKNOWN {
                    0.0
                } else {
                    solution[u as usize]
                };
                *pr = if clamp { solved.max(0.0) } else { *solved };
            });
    }

    /// `u^{n+1} = u* - (Δt/ρ) <∇P>`, `r^{n+1} = r* + Δt (u^{n+1} - u*)`, with
    /// Koshizuka's stabilised gradient (`P_j - P̂_i`, `P̂_i` the minimum over
    /// the particle and its neighbours in the pressure equation), corrected
    /// for interior particles when the settings say so.
    fn correct(&mut self, dt: f64) {
        let correction = self
            .settings
            .gradient_correction
            .then_some(self.settings.gradient_correction_min_fill);
        let factor = dt / self.fluid.density;
        let c = self.constants.number_density;
        let r2 = c.radius * c.radius;
        let p = &self.particles;
        let list = &self.neighbours;
        let counts = |j: usize| p.kind[j].in_pressure_equation();
        self.scratch_vectors
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, du)| {
                *du = DVec2::ZERO;
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                // P̂_i: the minimum pressure over i and its neighbours in the equation.
                let xi = p.position[i];
                let minimum = list
                    .of(i)
                    .iter()
                    .map(|&j| j as usize)
                    .filter(|&j| counts(j) && (p.position[j] - xi).length_squared() < r2)
                    .fold(p.pressure[i], |m, j| m.min(p.pressure[j]));
                // The plain stabilised form where no correction applies.
                let min_fill = match correction {
                    Some(fill) if p.condition[i] == PressureCondition::Interior => fill,
                    _ => f64::INFINITY,
                };
                let (grad, _) = corrected_gradient_with_reference(
                    i,
                    minimum,
                    &p.position,
                    &p.pressure,
                    list,
                    &c,
                    counts,
                    min_fill,
                );
                *du = -grad * factor;
            });
        let du = &self.scratch_vectors;
        let p = &mut self.particles;
        p.velocity
            .par_iter_mut()
            .zip(p.position.par_iter_mut())
            .zip(du.par_iter())
            .for_each(|((v, x), d)| {
                *v += *d;
                *x += *d * dt;
            });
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
