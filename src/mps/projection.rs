//! The correction (the paper's step 5): the solved pressure written back to
//! the particles, and the velocity and position corrections from its
//! gradient.

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::LatticeConstants;
use super::neighbours::NeighbourList;
use super::operators::corrected_gradient_with_reference;
use super::particles::{ParticleKind, PressureCondition};
use super::pressure_equation::NOT_UNKNOWN;

/// Writes the solution back: unknowns get theirs, every other particle 0,
/// into `solved` (kept as the next warm start) and `pressure` (negative
/// values clamped to 0 when `clamp`).
pub fn scatter_pressure(
    unknown_of: &[u32],
    solution: &[f64],
    clamp: bool,
    solved: &mut [f64],
    pressure: &mut [f64],
) {
    pressure
        .par_iter_mut()
        .zip(solved.par_iter_mut())
        .enumerate()
        .for_each(|(i, (pr, s))| {
            let u = unknown_of[i];
            *s = if u == NOT_UNKNOWN {
                0.0
            } else {
                solution[u as usize]
            };
            *pr = if clamp { s.max(0.0) } else { *s };
        });
}

/// `Δu_i = -(Δt/ρ) <∇P>_i` of every fluid particle into `velocity_change`
/// (0 for the others), with Koshizuka's stabilised gradient (`P_j - P̂_i`,
/// `P̂_i` the minimum over the particle and its neighbours in the pressure
/// equation), corrected by the first-order matrix (GC) for interior
/// particles whose neighbourhood fill reaches `correction_min_fill`
/// (`None`: never).
#[allow(clippy::too_many_arguments)]
pub fn pressure_velocity_change(
    kinds: &[ParticleKind],
    conditions: &[PressureCondition],
    positions: &[DVec2],
    pressure: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    correction_min_fill: Option<f64>,
    dt_over_density: f64,
    velocity_change: &mut [DVec2],
) {
    let r2 = constants.radius * constants.radius;
    let counts = |j: usize| kinds[j].in_pressure_equation();
    velocity_change
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, du)| {
            *du = DVec2::ZERO;
            if kinds[i] != ParticleKind::Fluid {
                return;
            }
            let xi = positions[i];
            let minimum = neighbours
                .of(i)
                .iter()
                .map(|&j| j as usize)
                .filter(|&j| counts(j) && (positions[j] - xi).length_squared() < r2)
                .fold(pressure[i], |m, j| m.min(pressure[j]));
            let min_fill = match correction_min_fill {
                Some(fill) if conditions[i] == PressureCondition::Interior => fill,
                _ => f64::INFINITY,
            };
            let (grad, _) = corrected_gradient_with_reference(
                i, minimum, positions, pressure, neighbours, constants, counts, min_fill,
            );
            *du = -grad * dt_over_density;
        });
}
