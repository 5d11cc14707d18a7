//! Probes: observables read from the particles every step.

use glam::DVec2;

use super::particles::{ParticleKind, PressureCondition};
use super::simulation::Simulation;

/// What a probe measures.
#[derive(Clone, Debug, PartialEq)]
pub enum ProbeKind {
    /// Pressure at a fixed point (m), Pa: the average of the pressures of the
    /// particles in the pressure equation (fluid, wall, body surface;
    /// free-surface ones count with their `P = 0`) within `2.1 l0` of the
    /// point, weighted by `(1 - r/r_e)²`; 0 when none is that close.
    Pressure {
        /// Probe position, m.
        position: DVec2,
    },
    /// Surge front, m: `max x` over fluid particles plus `l0/2` (the
    /// particle's half-width), measured from the wall at `wall_x`.
    SurgeFront {
        /// x of the wall the front is measured from, m.
        wall_x: f64,
    },
    /// Water height at `x`, m: `max y` plus `l0/2` over fluid particles within
    /// `l0` of `x`, measured from `floor_y`; 0 when the column is dry.
    WaterHeight {
        /// Horizontal position, m.
        x: f64,
        /// Floor level, m.
        floor_y: f64,
    },
    /// Pressure on the wedge's right face at `distance` (m) along the face
    /// from the keel, Pa, moving with the wedge: the `(1 - r/r_e)²`-weighted
    /// average of the body's surface particles within `2.1 l0` of that point.
    BodyPressure {
        /// Distance along the face from the keel, m.
        distance: f64,
    },
    /// The wedge's motion: keel height (m), vertical velocity (m/s),
    /// acceleration (m/s²) and vertical fluid force (N/m); four columns.
    BodyMotion,
    /// Wetted half-width, m: horizontal distance from the keel to the
    /// furthest fluid particle within `1.5 l0` of the right face (the root of
    /// the jet along the face included).
    WettedHalfWidth,
    /// RMS over the interior fluid particles (those with a pressure
    /// equation) of `P - ρ g (level - y)`, Pa: how far the pressure field
    /// lies from still water's.
    HydrostaticDeviation {
        /// Still-water level, m.
        level: f64,
        /// Fluid density, kg/m³.
        density: f64,
        /// Gravity, m/s² (downward, positive).
        gravity: f64,
    },
}

/// A named probe.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    /// Column name (for several columns, their prefix).
    pub name: String,
    /// What it measures.
    pub kind: ProbeKind,
}

impl Probe {
    /// Column names this probe writes, with SI units in brackets.
    pub fn columns(&self) -> Vec<String> {
        match self.kind {
            ProbeKind::Pressure { .. }
            | ProbeKind::BodyPressure { .. }
            | ProbeKind::HydrostaticDeviation { .. } => {
                vec![format!("{}[Pa]", self.name)]
            }
            ProbeKind::SurgeFront { .. }
            | ProbeKind::WaterHeight { .. }
            | ProbeKind::WettedHalfWidth => vec![format!("{}[m]", self.name)],
            ProbeKind::BodyMotion => vec![
                format!("{}_y[m]", self.name),
                format!("{}_v[m/s]", self.name),
                format!("{}_a[m/s2]", self.name),
                format!("{}_fy[N/m]", self.name),
            ],
        }
    }

    /// Appends this probe's values for the simulation's present state.
    pub fn sample(&self, sim: &Simulation, out: &mut Vec<f64>) {
        match self.kind {
            ProbeKind::Pressure { position } => {
                out.push(point_pressure(sim, position, |k| k.in_pressure_equation()))
            }
            ProbeKind::BodyPressure { distance } => {
                let value = sim.body().map_or(0.0, |b| {
                    point_pressure(sim, b.right_face_point(distance), |k| {
                        k == ParticleKind::BodySurface
                    })
                });
                out.push(value);
            }
            ProbeKind::SurgeFront { wall_x } => out.push(surge_front(sim) - wall_x),
            ProbeKind::WaterHeight { x, floor_y } => out.push(water_height(sim, x, floor_y)),
            ProbeKind::BodyMotion => match sim.body() {
                Some(b) => out.extend([b.keel.y, b.velocity, b.acceleration, b.fluid_force.y]),
                None => out.extend([0.0; 4]),
            },
            ProbeKind::WettedHalfWidth => out.push(wetted_half_width(sim)),
            ProbeKind::HydrostaticDeviation {
                level,
                density,
                gravity,
            } => out.push(hydrostatic_deviation(sim, level, density, gravity)),
        }
    }
}

/// A pressure probe's weight for a particle `r` (m) from its point: `(1 -
/// r/radius)²` within `radius`, 0 beyond.
pub fn probe_weight(r: f64, radius: f64) -> f64 {
    if r < radius {
        (1.0 - r / radius).powi(2)
    } else {
        0.0
    }
}

/// Weighted pressure around `point` over the particles whose kind passes `counts`.
pub fn point_pressure(
    sim: &Simulation,
    point: DVec2,
    counts: impl Fn(ParticleKind) -> bool,
) -> f64 {
    let p = sim.particles();
    let radius = sim.constants().number_density.radius;
    let mut weight_sum = 0.0;
    let mut sum = 0.0;
    for i in 0..p.len() {
        if !counts(p.kind[i]) {
            continue;
        }
        let r = (p.position[i] - point).length();
        if r < radius {
            let w = probe_weight(r, radius);
            weight_sum += w;
            // A Dirichlet surface particle's pressure is 0; a soft one's is
            // its own.
            sum += w * p.pressure[i];
        }
    }
    if weight_sum > 0.0 {
        sum / weight_sum
    } else {
        0.0
    }
}

/// `max x + l0/2` over fluid particles, m.
pub fn surge_front(sim: &Simulation) -> f64 {
    let p = sim.particles();
    p.position
        .iter()
        .zip(&p.kind)
        .filter(|(_, k)| **k == ParticleKind::Fluid)
        .map(|(x, _)| x.x)
        .fold(f64::NEG_INFINITY, f64::max)
        + 0.5 * sim.l0()
}

/// Water height at `x` above `floor_y`, m (see [`ProbeKind::WaterHeight`]).
pub fn water_height(sim: &Simulation, x: f64, floor_y: f64) -> f64 {
    let p = sim.particles();
    let l0 = sim.l0();
    p.position
        .iter()
        .zip(&p.kind)
        .filter(|(pos, k)| **k == ParticleKind::Fluid && (pos.x - x).abs() < l0)
        .map(|(pos, _)| pos.y + 0.5 * l0 - floor_y)
        .fold(0.0, f64::max)
}

/// Wetted half-width of the body's right face, m (see [`ProbeKind::WettedHalfWidth`]).
pub fn wetted_half_width(sim: &Simulation) -> f64 {
    let Some(body) = sim.body() else { return 0.0 };
    let p = sim.particles();
    let along = body.wedge.right_face_direction();
    let normal = DVec2::new(along.y, -along.x);
    let reach = 1.5 * sim.l0();
    let face_length = body.wedge.face_length();
    let mut furthest: f64 = 0.0;
    for i in 0..p.len() {
        if p.kind[i] != ParticleKind::Fluid {
            continue;
        }
        let rel = p.position[i] - body.keel;
        let s = rel.dot(along);
        let off = rel.dot(normal);
        if s >= 0.0 && s <= face_length && off >= 0.0 && off < reach {
            furthest = furthest.max(s);
        }
    }
    furthest * body.wedge.deadrise.cos()
}

/// RMS of `P - ρ g (level - y)` over the fluid particles with a pressure
/// equation, Pa (see [`ProbeKind::HydrostaticDeviation`]); 0 when there are none.
pub fn hydrostatic_deviation(sim: &Simulation, level: f64, density: f64, gravity: f64) -> f64 {
    let p = sim.particles();
    let (mut sum, mut count) = (0.0, 0usize);
    for i in 0..p.len() {
        if p.kind[i] == ParticleKind::Fluid && p.condition[i] == PressureCondition::Interior {
            let expected = density * gravity * (level - p.position[i].y);
            sum += (p.pressure[i] - expected).powi(2);
            count += 1;
        }
    }
    if count == 0 {
        0.0
    } else {
        (sum / count as f64).sqrt()
    }
}
