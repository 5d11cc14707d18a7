//! Particle storage in struct-of-arrays form.

use glam::DVec2;

/// What a particle is and which equations it takes part in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ParticleKind {
    /// Fluid: moves, carries a pressure equation.
    Fluid,
    /// Fixed wall layer: zero velocity, carries a pressure equation.
    Wall,
    /// Fixed dummy wall: counts in the number density only.
    DummyWall,
    /// Surface layer of a rigid body: moves with the body, carries a pressure equation.
    BodySurface,
    /// Interior layer of a rigid body: moves with the body, number density only.
    BodyInterior,
}

impl ParticleKind {
    /// Takes part in the pressure Poisson equation (fluid, wall, body surface).
    #[inline]
    pub fn in_pressure_equation(self) -> bool {
        matches!(self, Self::Fluid | Self::Wall | Self::BodySurface)
    }

    /// Is a solid (wall, dummy wall or body particle).
    #[inline]
    pub fn is_solid(self) -> bool {
        !matches!(self, Self::Fluid)
    }

    /// Belongs to a rigid body.
    #[inline]
    pub fn is_body(self) -> bool {
        matches!(self, Self::BodySurface | Self::BodyInterior)
    }

    /// Small integer code used in VTK output (0 fluid, 1 wall, 2 dummy wall,
    /// 3 body surface, 4 body interior).
    pub fn code(self) -> u8 {
        match self {
            Self::Fluid => 0,
            Self::Wall => 1,
            Self::DummyWall => 2,
            Self::BodySurface => 3,
            Self::BodyInterior => 4,
        }
    }
}

/// Boundary condition of a particle in the last pressure solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PressureCondition {
    /// An unknown of the pressure equation.
    Interior,
    /// Free surface (`n* < β n0`): Dirichlet `P = 0`.
    FreeSurface,
    /// Not in the equation: dummy particles, and groups cut off from every
    /// free-surface particle (their equation would be singular), `P = 0`.
    Excluded,
}

/// All particles of a scene, struct-of-arrays. Index `i` is the same particle
/// in every array for the whole run: particles are never deleted or reordered.
#[derive(Clone, Debug, Default)]
pub struct Particles {
    /// Particle kind.
    pub kind: Vec<ParticleKind>,
    /// Position, m.
    pub position: Vec<DVec2>,
    /// Velocity, m/s.
    pub velocity: Vec<DVec2>,
    /// Pressure, Pa (gauge).
    pub pressure: Vec<f64>,
    /// Particle number density at the last predicted positions, dimensionless.
    pub number_density: Vec<f64>,
    /// Boundary condition in the last pressure solve.
    pub condition: Vec<PressureCondition>,
}

impl Particles {
    /// Appends one particle at rest.
    pub fn push(&mut self, kind: ParticleKind, position: DVec2) {
        self.kind.push(kind);
        self.position.push(position);
        self.velocity.push(DVec2::ZERO);
        self.pressure.push(0.0);
        self.number_density.push(0.0);
        self.condition.push(PressureCondition::Excluded);
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    /// Number of particles of one kind.
    pub fn count(&self, kind: ParticleKind) -> usize {
        self.kind.iter().filter(|k| **k == kind).count()
    }
}
