//! The correction (the paper's step 5): the solved pressure written back to
//! the particles, and the velocity and position corrections from its
//! gradient.

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::LatticeConstants;
use super::neighbours::NeighbourList;
use super::operators::{Reach, Segments, corrected_gradient_with_reference, pair_mean};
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
        .with_min_len(super::CHEAP_MIN_LEN)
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

/// Tsuruta, Khayyer & Gotoh (2013), "A short note on Dynamic Stabilization
/// of Moving Particle Semi-implicit method", Comput. Fluids 82: the velocity
/// a fluid particle needs so that no pair ends a step closer than
/// `d = (1 - C) l0`, the spacing a pair can lose in one step at Courant
/// number `C`.
///
/// For each neighbour `j` (fluid, wall or body surface) with
/// `|r_ij| < d` after the pressure correction, the pair's separation is
/// split along `e`, the pair's direction before the correction
/// (`before`): `r∥ = r_ij·e`, `r⊥ = r_ij - r∥ e`. Moving `i` and `j` apart
/// along `e` by `√(d² - |r⊥|²) - r∥` in total restores the distance `d`;
/// each takes its share, spread over the number density:
/// `Δu_i = -(1/(2 n0 Δt)) Σ_j (√(d² - |r⊥|²) - r∥) e`.
/// (The normalisation by `n0` is the form OpenMPS implements; the source
/// paper itself was not at hand.) Solids are never moved. Fluid only;
/// the others get 0.
#[allow(clippy::too_many_arguments)]
pub fn dynamic_stabilization(
    kinds: &[ParticleKind],
    before: &[DVec2],
    after: &[DVec2],
    neighbours: &NeighbourList,
    distance: f64,
    n0: f64,
    dt: f64,
    velocity_change: &mut [DVec2],
) {
    let d2 = distance * distance;
    let factor = -1.0 / (2.0 * n0 * dt);
    velocity_change
        .par_iter_mut()
        .enumerate()
        .for_each(|(i, du)| {
            *du = DVec2::ZERO;
            if kinds[i] != ParticleKind::Fluid {
                return;
            }
            let mut sum = DVec2::ZERO;
            for &j in neighbours.of(i) {
                let j = j as usize;
                if !kinds[j].in_pressure_equation() {
                    continue;
                }
                let r = after[j] - after[i];
                if r.length_squared() >= d2 {
                    continue;
                }
                let Some(e) = (before[j] - before[i]).try_normalize() else {
                    continue;
                };
                let parallel = r.dot(e);
                let perpendicular2 = (r - parallel * e).length_squared();
                sum += ((d2 - perpendicular2).max(0.0).sqrt() - parallel) * e;
            }
            *du = factor * sum;
        });
}

/// Particle shifting after the correction, in the diffusion form of Lind,
/// Xu, Stansby & Rogers (2012, J. Comput. Phys. 231) with Skillen et al.'s
/// (2013, Comput. Methods Appl. Mech. Eng. 265) coefficient: each fluid
/// particle moves by `δr_i = -D ∇C_i`, `D = A h |u_i| Δt`, down the
/// gradient of the particle concentration, so that the arrangement does not
/// lock into rows or clusters. `A` is Skillen et al.'s dimensionless
/// constant (they give 1 to 6; `coefficient`), `h = r_e/2` (the kernel's
/// support is `2h`).
///
/// The MPS reading of the concentration: `C_i = n_i/n0` over every particle
/// (walls and bodies included, so water is pushed off a wall as it is off a
/// crowded neighbour), and its gradient the kernel's,
/// `∇C_i = (1/n0) Σ_j w'(r_ij) (r_i - r_j)/r_ij`, `w'(r) = -r_e/r²` (pairs
/// with a body segment take its mean, [`Segments`]).
/// A free-surface particle is not moved: Lind et al. remove the shift's
/// component along the surface normal there, and with the normal taken as
/// `∇C/|∇C|` (the missing neighbours' side) that is all of `-D ∇C`. The
/// shift is capped at `0.2 h` (our safeguard, see the body). Velocities are
/// not carried to the new positions: Lind et al. correct them by the Taylor
/// term `(δr·∇)u`, but with the MPS gradient that term fed back on itself
/// here (the paper's density scheme on the 45° drop reached NaN at 0.27 s),
/// and without it the wedge figures were the same (docs/pressure.md).
/// Writes `shift` (0 for all but fluid); the caller applies it.
#[allow(clippy::too_many_arguments)]
pub fn particle_shift(
    kinds: &[ParticleKind],
    conditions: &[PressureCondition],
    positions: &[DVec2],
    velocities: &[DVec2],
    neighbours: &NeighbourList,
    segments: Segments,
    constants: &LatticeConstants,
    coefficient: f64,
    dt: f64,
    shift: &mut [DVec2],
) {
    let re = constants.radius;
    let n0 = constants.n0;
    let h = 0.5 * re;
    shift.par_iter_mut().enumerate().for_each(|(i, dr)| {
        *dr = DVec2::ZERO;
        if kinds[i] != ParticleKind::Fluid {
            return;
        }
        let speed = velocities[i].length();
        if speed == 0.0 || conditions[i] == PressureCondition::FreeSurface {
            return;
        }
        let mut gradient = DVec2::ZERO;
        for &j in neighbours.of(i) {
            let j = j as usize;
            if segments.between(i, j).is_none() {
                let r = positions[i] - positions[j];
                let d = r.length();
                if d > 0.0 && d < re {
                    gradient += -re / (d * d) * (r / d);
                }
                continue;
            }
            let r_ij = positions[j] - positions[i];
            let r2 = r_ij.length_squared();
            let reach = segments.reach(i, j, r2, re);
            if r2 > 0.0 && reach != Reach::Beyond {
                // `w'(r) (r_i - r_j)/r`, over the body's segment if any.
                let [x, y] = pair_mean(r_ij, reach.segment(), re, |r| {
                    let d = r.length();
                    if d > 0.0 && d < re {
                        let g = re / (d * d * d);
                        [g * r.x, g * r.y]
                    } else {
                        [0.0; 2]
                    }
                });
                gradient += DVec2::new(x, y);
            }
        }
        gradient /= n0;
        let mut delta = -coefficient * h * speed * dt * gradient;
        // MPS's weight has a singular gradient (`-r_e/r²`), unlike the
        // smooth kernels the papers shift with: a close pair would be
        // thrown apart. The shift is capped at `0.2 h`.
        let cap = 0.2 * h;
        if delta.length_squared() > cap * cap {
            delta *= cap / delta.length();
        }
        *dr = delta;
    });
}

/// `Δu_i = -(Δt/ρ) <∇P>_i` of every fluid particle into `velocity_change`
/// (0 for the others), with Koshizuka's stabilised gradient (`P_j - P̂_i`,
/// `P̂_i` the minimum over the particle and its neighbours in the pressure
/// equation), corrected by the first-order matrix (GC) for interior
/// particles whose neighbourhood fill reaches `correction_min_fill`
/// (`None`: never); pairs with a body segment take its mean ([`Segments`]).
#[allow(clippy::too_many_arguments)]
pub fn pressure_velocity_change(
    kinds: &[ParticleKind],
    conditions: &[PressureCondition],
    positions: &[DVec2],
    pressure: &[f64],
    neighbours: &NeighbourList,
    segments: Segments,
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
                i, minimum, positions, pressure, neighbours, constants, segments, counts, min_fill,
            );
            *du = -grad * dt_over_density;
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::neighbours::grid_and_list_for_test;

    /// Runs the stabilisation on `positions` (unchanged by a correction).
    fn ds(kinds: &[ParticleKind], positions: &[DVec2], distance: f64, dt: f64) -> Vec<DVec2> {
        let (_, list) = grid_and_list_for_test(positions, 0.03);
        let mut du = vec![DVec2::ONE; positions.len()];
        dynamic_stabilization(
            kinds, positions, positions, &list, distance, 6.0, dt, &mut du,
        );
        du
    }

    /// A square lattice of `half` particles each side of the origin, the
    /// centre one moved by `offset`, all moving at `velocity`; returns the
    /// centre particle's shift.
    fn shift_of_centre(
        offset: DVec2,
        condition: PressureCondition,
        velocity: impl Fn(DVec2) -> DVec2,
    ) -> DVec2 {
        let l0 = 0.01;
        let half = 4;
        let mut positions = Vec::new();
        for y in -half..=half {
            for x in -half..=half {
                positions.push(DVec2::new(x as f64, y as f64) * l0);
            }
        }
        let centre = positions.len() / 2;
        positions[centre] += offset;
        let n = positions.len();
        let constants = LatticeConstants::for_lattice(l0, 2.1 * l0);
        let (_, list) = grid_and_list_for_test(&positions, constants.radius);
        let kinds = vec![ParticleKind::Fluid; n];
        let mut conditions = vec![PressureCondition::Interior; n];
        conditions[centre] = condition;
        let velocities: Vec<DVec2> = positions.iter().map(|&x| velocity(x)).collect();
        let mut dr = vec![DVec2::ONE; n];
        particle_shift(
            &kinds,
            &conditions,
            &positions,
            &velocities,
            &list,
            Segments::NONE,
            &constants,
            2.0,
            1e-3,
            &mut dr,
        );
        // Every other particle of this all-fluid lattice is shifted too.
        assert!(dr.iter().all(|d| *d != DVec2::ONE));
        dr[centre]
    }

    #[test]
    fn shifting_moves_a_displaced_particle_back_towards_its_site() {
        let l0 = 0.01;
        let uniform = |_: DVec2| DVec2::new(1.0, 0.0);
        // On its site: no shift (the lattice's gradient cancels).
        let dr = shift_of_centre(DVec2::ZERO, PressureCondition::Interior, uniform);
        assert!(dr.length() < 1e-12 * l0, "{dr:?}");
        // Moved by 0.1 l0 along x and 0.05 l0 along y: pushed back against
        // the offset, by a fraction of it (D = A h |u| Δt against l0²).
        let offset = DVec2::new(0.1, 0.05) * l0;
        let dr = shift_of_centre(offset, PressureCondition::Interior, uniform);
        assert!(dr.dot(offset) < 0.0, "{dr:?}");
        assert!(dr.length() < offset.length(), "{dr:?}");
        // D ∝ |u|: twice the speed, twice the shift.
        let fast = shift_of_centre(offset, PressureCondition::Interior, |_| {
            DVec2::new(0.0, 2.0)
        });
        assert!((fast - 2.0 * dr).length() < 1e-12 * l0, "{fast:?} {dr:?}");
        // A still particle, or one on the free surface, stays.
        let still = shift_of_centre(offset, PressureCondition::Interior, |_| DVec2::ZERO);
        assert_eq!(still, DVec2::ZERO);
        let surface = shift_of_centre(offset, PressureCondition::FreeSurface, uniform);
        assert_eq!(surface, DVec2::ZERO);
    }

    #[test]
    fn shifting_is_capped_at_a_fifth_of_h() {
        // A particle almost on top of its neighbour: the singular weight
        // gradient would throw it far; the cap holds it to 0.2 h = 0.21 l0.
        let l0 = 0.01;
        let dr = shift_of_centre(
            DVec2::new(0.9, 0.0) * l0,
            PressureCondition::Interior,
            |_| DVec2::new(100.0, 0.0),
        );
        assert!(dr.x < 0.0, "{dr:?}");
        assert!((dr.length() - 0.2 * 1.05 * l0).abs() < 1e-12, "{dr:?}");
    }

    #[test]
    fn stabilization_restores_the_distance_of_a_close_pair_over_n0() {
        let l0 = 0.01;
        let (d, dt, n0) = (0.8 * l0, 1e-3, 6.0);
        let positions = [DVec2::ZERO, DVec2::new(0.5 * l0, 0.0)];
        let du = ds(&[ParticleKind::Fluid; 2], &positions, d, dt);
        // Shortfall 0.3 l0 along x; each moves its half, spread over n0.
        let expected = 0.3 * l0 / (2.0 * n0 * dt);
        assert!((du[0].x + expected).abs() < 1e-12, "{:?}", du[0]);
        assert!((du[1].x - expected).abs() < 1e-12, "{:?}", du[1]);
        assert_eq!(du[0].y, 0.0);
        // Momentum: equal and opposite.
        assert!((du[0] + du[1]).length() < 1e-12);
    }

    #[test]
    fn stabilization_leaves_spaced_pairs_and_solids_alone() {
        let l0 = 0.01;
        let positions = [
            DVec2::ZERO,
            DVec2::new(0.9 * l0, 0.0),
            DVec2::new(0.0, 0.5 * l0),
        ];
        let kinds = [ParticleKind::Fluid, ParticleKind::Fluid, ParticleKind::Wall];
        let du = ds(&kinds, &positions, 0.8 * l0, 1e-3);
        // Particle 1 is 0.9 l0 from 0 (beyond d) and 1.03 l0 from the wall.
        assert_eq!(du[1], DVec2::ZERO);
        // The wall is never moved; particle 0 is pushed off it (down).
        assert_eq!(du[2], DVec2::ZERO);
        assert!(du[0].y < 0.0 && du[0].x == 0.0, "{:?}", du[0]);
    }

    #[test]
    fn stabilization_pushes_along_the_direction_before_the_correction() {
        let l0 = 0.01;
        let d = 0.8 * l0;
        let before = [DVec2::ZERO, DVec2::new(l0, 0.0)];
        // After the correction the pair is 0.5 l0 apart, diagonally.
        let after = [DVec2::ZERO, DVec2::new(0.3 * l0, 0.4 * l0)];
        let (_, list) = grid_and_list_for_test(&after, 0.03);
        let mut du = vec![DVec2::ZERO; 2];
        let kinds = [ParticleKind::Fluid; 2];
        dynamic_stabilization(&kinds, &before, &after, &list, d, 6.0, 1e-3, &mut du);
        // Along x only: √(d² - r⊥²) - r∥ = √(0.64 - 0.16) l0 - 0.3 l0.
        let shortfall = (0.48f64.sqrt() - 0.3) * l0;
        assert!(
            (du[1].x - shortfall / (12.0 * 1e-3)).abs() < 1e-9,
            "{:?}",
            du[1]
        );
        assert!(du[1].y.abs() < 1e-15);
    }
}
