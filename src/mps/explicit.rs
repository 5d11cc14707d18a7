//! The explicit phase of the step (the paper's steps 1 and 2): viscous
//! acceleration, the predictor and the collision model, each over slices.

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::LatticeConstants;
use super::neighbours::NeighbourList;
use super::operators::vector_laplacian_at;
use super::particles::ParticleKind;

/// `ν <∇²u>_i` (m/s², Eq. 10 on each velocity component) of every fluid
/// particle into `out`; other particles get 0. Every particle counts as a
/// neighbour: walls carry zero velocity, bodies their own.
pub fn viscous_accelerations(
    kinds: &[ParticleKind],
    positions: &[DVec2],
    velocities: &[DVec2],
    neighbours: &NeighbourList,
    laplacian: &LatticeConstants,
    kinematic_viscosity: f64,
    out: &mut [DVec2],
) {
    out.par_iter_mut().enumerate().for_each(|(i, a)| {
        *a = if kinds[i] == ParticleKind::Fluid {
            vector_laplacian_at(i, positions, velocities, neighbours, laplacian)
                * kinematic_viscosity
        } else {
            DVec2::ZERO
        };
    });
}

/// Predictor for fluid particles: `u* = u + Δt (g + a_ν)`, `r* = r + Δt u*`
/// (`a_ν` the viscous acceleration, `None` when inviscid).
pub fn predict(
    kinds: &[ParticleKind],
    positions: &mut [DVec2],
    velocities: &mut [DVec2],
    gravity: DVec2,
    viscous: Option<&[DVec2]>,
    dt: f64,
) {
    positions
        .par_iter_mut()
        .zip(velocities.par_iter_mut())
        .zip(kinds.par_iter())
        .enumerate()
        .with_min_len(super::CHEAP_MIN_LEN)
        .for_each(|(i, ((x, v), k))| {
            if *k == ParticleKind::Fluid {
                let a = viscous.map_or(gravity, |a| gravity + a[i]);
                *v += a * dt;
                *x += *v * dt;
            }
        });
}

/// Collision model: fluid particle pairs closer than `distance` (m) that
/// approach each other exchange momentum with restitution `e`; equal
/// masses between fluid particles, solids as infinitely heavy:
/// `Δv_i = -Σ_j m_j/(m_i+m_j) (1+e) (v_ij·e_ij) e_ij` (Jacobi-style, from
/// the velocities before the collision) into `velocity_change`; then
/// `v += Δv`, `r += Δv Δt`. Returns whether any pair collided (nothing
/// moves otherwise).
#[allow(clippy::too_many_arguments)]
pub fn collide(
    kinds: &[ParticleKind],
    positions: &mut [DVec2],
    velocities: &mut [DVec2],
    neighbours: &NeighbourList,
    distance: f64,
    restitution: f64,
    dt: f64,
    velocity_change: &mut [DVec2],
) -> bool {
    let d2 = distance * distance;
    let collided = {
        let (positions, velocities) = (&*positions, &*velocities);
        velocity_change
            .par_iter_mut()
            .enumerate()
            .map(|(i, dv)| {
                *dv = DVec2::ZERO;
                if kinds[i] != ParticleKind::Fluid {
                    return false;
                }
                let xi = positions[i];
                let vi = velocities[i];
                let mut hit = false;
                for &j in neighbours.of(i) {
                    let j = j as usize;
                    let r = positions[j] - xi;
                    let r2 = r.length_squared();
                    if r2 >= d2 || r2 == 0.0 {
                        continue;
                    }
                    let unit = r / r2.sqrt();
                    let approach = (vi - velocities[j]).dot(unit);
                    if approach > 0.0 {
                        let share = if kinds[j] == ParticleKind::Fluid {
                            0.5
                        } else {
                            1.0
                        };
                        *dv -= unit * (share * (1.0 + restitution) * approach);
                        hit = true;
                    }
                }
                hit
            })
            .reduce(|| false, |a, b| a | b)
    };
    if collided {
        apply_velocity_change(positions, velocities, velocity_change, dt);
    }
    collided
}

/// `v += Δv`, `r += Δv Δt` for every particle.
pub fn apply_velocity_change(
    positions: &mut [DVec2],
    velocities: &mut [DVec2],
    velocity_change: &[DVec2],
    dt: f64,
) {
    velocities
        .par_iter_mut()
        .zip(positions.par_iter_mut())
        .zip(velocity_change.par_iter())
        .with_min_len(super::CHEAP_MIN_LEN)
        .for_each(|((v, x), d)| {
            *v += *d;
            *x += *d * dt;
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::neighbours::grid_and_list_for_test;

    #[test]
    fn a_head_on_pair_keeps_its_momentum_and_loses_speed_by_e() {
        let positions0 = vec![DVec2::new(0.0, 0.0), DVec2::new(0.004, 0.0)];
        let mut positions = positions0.clone();
        let mut velocities = vec![DVec2::new(1.0, 0.0), DVec2::new(-1.0, 0.0)];
        let kinds = vec![ParticleKind::Fluid; 2];
        let (_, list) = grid_and_list_for_test(&positions, 0.01);
        let mut dv = vec![DVec2::ZERO; 2];
        let collided = collide(
            &kinds,
            &mut positions,
            &mut velocities,
            &list,
            0.005,
            0.2,
            1e-3,
            &mut dv,
        );
        assert!(collided);
        assert!((velocities[0] + velocities[1]).length() < 1e-12);
        // Relative speed 2 becomes -e·2: each now moves at -0.2 / +0.2.
        assert!((velocities[0].x + 0.2).abs() < 1e-12, "{}", velocities[0]);
        assert!((positions[0].x - (positions0[0].x - 1.2e-3)).abs() < 1e-12);
    }

    /// The step lists the number-density pairs before the collision and
    /// lets it search those: it must find what the whole list finds, and
    /// say when nothing collided (the step then keeps the pairs it listed).
    #[test]
    fn the_collision_finds_the_same_pairs_in_a_shorter_list_and_says_when_none_collide() {
        let l0 = 0.01;
        let mut positions: Vec<DVec2> = (0..8)
            .flat_map(|j| (0..8).map(move |i| DVec2::new(i as f64 * l0, j as f64 * l0)))
            .collect();
        let n = positions.len();
        // Two pairs closing in, closer than the collision distance.
        positions[9].x += 0.6 * l0;
        positions[36].y -= 0.6 * l0;
        let mut velocities: Vec<DVec2> = (0..n)
            .map(|i| 0.1 * DVec2::new((i as f64 * 0.7).sin(), (i as f64 * 1.3).cos()))
            .collect();
        (velocities[9], velocities[10]) = (DVec2::X, -DVec2::X);
        (velocities[36], velocities[28]) = (-DVec2::Y, DVec2::Y);
        let kinds = vec![ParticleKind::Fluid; n];
        let (_, wide) = grid_and_list_for_test(&positions, 4.0 * l0);
        let mut near = NeighbourList::default();
        wide.within(&positions, 2.1 * l0, None, &mut near);
        let run = |list: &NeighbourList, positions: &[DVec2]| {
            let (mut x, mut v) = (positions.to_vec(), velocities.clone());
            let mut dv = vec![DVec2::ZERO; n];
            let collided = collide(&kinds, &mut x, &mut v, list, 0.5 * l0, 0.2, 1e-3, &mut dv);
            (collided, x, v)
        };
        let (hit_wide, x_wide, v_wide) = run(&wide, &positions);
        let (hit_near, x_near, v_near) = run(&near, &positions);
        assert!(hit_wide && hit_near);
        assert_ne!(v_near, velocities);
        assert_eq!((x_wide, v_wide), (x_near, v_near));

        // On the lattice no pair is within half a spacing: nothing moves.
        let lattice: Vec<DVec2> = (0..8)
            .flat_map(|j| (0..8).map(move |i| DVec2::new(i as f64 * l0, j as f64 * l0)))
            .collect();
        let (_, list) = grid_and_list_for_test(&lattice, 4.0 * l0);
        let (hit, x, v) = run(&list, &lattice);
        assert!(!hit);
        assert_eq!((x, v), (lattice, velocities.clone()));
    }
}
