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
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PressureCondition {
    /// An unknown of the pressure equation.
    Interior,
    /// Free surface (`n* < β n0`): Dirichlet `P = 0`, or with the soft
    /// surface condition an unknown whose missing neighbours are air.
    FreeSurface,
    /// Not in the equation: dummy particles, and groups cut off from every
    /// free-surface particle (their equation would be singular), `P = 0`.
    Excluded,
}

/// All particles of a scene, struct-of-arrays. Index `i` is the same particle
/// in every array. Particles are never reordered; the only deletion is of
/// fluid particles that leave a domain whose settings remove them
/// ([`Self::remove`]), which shifts the indices after them down.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Particles {
    /// Particle kind.
    pub kind: Vec<ParticleKind>,
    /// Position, m.
    pub position: Vec<DVec2>,
    /// Velocity, m/s.
    pub velocity: Vec<DVec2>,
    /// Pressure, Pa (gauge).
    pub pressure: Vec<f64>,
    /// The last pressure solve's own value, Pa, before negative pressures
    /// are clamped (0 for particles that were not unknowns): the next
    /// solve's warm start.
    pub solved_pressure: Vec<f64>,
    /// The solve's value one step before `solved_pressure`, Pa (0 where
    /// it was not an unknown): with it the warm start is extrapolated.
    /// Empty in checkpoints written before it existed.
    #[serde(default)]
    pub previous_solved_pressure: Vec<f64>,
    /// The equation of state's pressure, Pa: `pressure` less its
    /// bulk-viscous part, the memory of the next pressure equation, kept
    /// only with `solver.acoustic_damping_time` (empty otherwise, and in
    /// checkpoints written before it existed: then it starts as `pressure`).
    #[serde(default)]
    pub state_pressure: Vec<f64>,
    /// Particle number density at the last predicted positions, dimensionless.
    pub number_density: Vec<f64>,
    /// Boundary condition in the last pressure solve.
    pub condition: Vec<PressureCondition>,
}

impl Particles {
    /// Becomes a copy of `other`, reusing this one's arrays (no allocation
    /// once they are large enough, unlike the derived `clone_from`).
    pub fn copy_from(&mut self, other: &Particles) {
        // Destructured, so that a new array cannot be forgotten here.
        let Particles {
            kind,
            position,
            velocity,
            pressure,
            solved_pressure,
            previous_solved_pressure,
            state_pressure,
            number_density,
            condition,
        } = other;
        self.kind.clone_from(kind);
        self.position.clone_from(position);
        self.velocity.clone_from(velocity);
        self.pressure.clone_from(pressure);
        self.solved_pressure.clone_from(solved_pressure);
        self.previous_solved_pressure
            .clone_from(previous_solved_pressure);
        self.state_pressure.clone_from(state_pressure);
        self.number_density.clone_from(number_density);
        self.condition.clone_from(condition);
    }

    /// Appends one particle at rest.
    pub fn push(&mut self, kind: ParticleKind, position: DVec2) {
        self.kind.push(kind);
        self.position.push(position);
        self.velocity.push(DVec2::ZERO);
        self.pressure.push(0.0);
        self.solved_pressure.push(0.0);
        self.previous_solved_pressure.push(0.0);
        if !self.state_pressure.is_empty() {
            self.state_pressure.push(0.0);
        }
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

    /// Deletes the particles at `indices` (ascending, no repeats) from every
    /// array, keeping the order of the others.
    pub fn remove(&mut self, indices: &[usize]) {
        if indices.is_empty() {
            return;
        }
        debug_assert!(indices.windows(2).all(|w| w[0] < w[1]));
        let mut keep = vec![true; self.len()];
        for &i in indices {
            keep[i] = false;
        }
        fn retain<T>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap_or(&true));
        }
        retain(&mut self.kind, &keep);
        retain(&mut self.position, &keep);
        retain(&mut self.velocity, &keep);
        retain(&mut self.pressure, &keep);
        retain(&mut self.solved_pressure, &keep);
        if self.previous_solved_pressure.len() == keep.len() {
            retain(&mut self.previous_solved_pressure, &keep);
        } else {
            self.previous_solved_pressure.clear();
        }
        if self.state_pressure.len() == keep.len() {
            retain(&mut self.state_pressure, &keep);
        } else {
            self.state_pressure.clear();
        }
        retain(&mut self.number_density, &keep);
        retain(&mut self.condition, &keep);
    }

    /// Number of particles of one kind.
    pub fn count(&self, kind: ParticleKind) -> usize {
        self.kind.iter().filter(|k| **k == kind).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn remove_keeps_the_others_in_order() {
        let mut p = Particles::default();
        for k in 0..6 {
            let kind = if k < 4 {
                ParticleKind::Fluid
            } else {
                ParticleKind::Wall
            };
            p.push(kind, DVec2::new(k as f64, 0.0));
            p.pressure[k] = k as f64 * 10.0;
        }
        p.state_pressure = p.pressure.iter().map(|x| x + 1.0).collect();
        p.remove(&[1, 3]);
        assert_eq!(p.len(), 4);
        let xs: Vec<f64> = p.position.iter().map(|x| x.x).collect();
        assert_eq!(xs, [0.0, 2.0, 4.0, 5.0]);
        assert_eq!(p.pressure, [0.0, 20.0, 40.0, 50.0]);
        assert_eq!(p.state_pressure, [1.0, 21.0, 41.0, 51.0]);
        assert_eq!(p.count(ParticleKind::Fluid), 2);
        assert_eq!(p.velocity.len(), 4);
        assert_eq!(p.condition.len(), 4);
        assert_eq!(p.number_density.len(), 4);
        assert_eq!(p.solved_pressure.len(), 4);
        assert_eq!(p.previous_solved_pressure.len(), 4);
    }
}
