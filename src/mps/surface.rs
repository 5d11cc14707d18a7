//! Free-surface detection and the boundary conditions of the pressure
//! equation (the paper's step 3).

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::KernelConstants;
use super::neighbours::NeighbourList;
use super::operators::{Segments, centroid_offset};
use super::particles::{ParticleKind, PressureCondition};
use super::settings::{SolverSettings, SurfaceDetection};

/// Sets every particle's [`PressureCondition`] for the coming solve and
/// returns the number of free-surface particles:
/// 1. particles outside the equation (dummies, body interior) are excluded;
/// 2. a particle is free surface when `n*_i < β n0` (β the fluid's or the
///    solids' threshold) and, with [`SurfaceDetection::NeighbourDistribution`],
///    for fluid, also its weighted neighbour centroid lies at least
///    `surface_centroid_offset · l0` off the particle (Xu & Jin 2016; body
///    segments as [`Segments`] says): a
///    particle whose number density is low only because its neighbours are
///    disordered has them all round it and keeps its equation;
/// 3. every group of interior particles not connected, through Laplacian
///    neighbours, to a free-surface particle is excluded: its equations
///    would be singular (Koshizuka's sample code does the same).
///
/// `near` is the list within the number-density radius (a subset of
/// `neighbours`, or `neighbours` itself): the connectivity search walks it
/// first, which at the paper's radii (2.1 and 4.0 l0) holds a quarter of the
/// pairs, then takes in what only the longer pairs connect (see
/// [`connected_to_surface`]).
#[allow(clippy::too_many_arguments)]
pub fn set_boundary_conditions(
    kinds: &[ParticleKind],
    positions: &[DVec2],
    number_density: &[f64],
    neighbours: &NeighbourList,
    near: &NeighbourList,
    segments: Segments,
    constants: &KernelConstants,
    settings: &SolverSettings,
    conditions: &mut [PressureCondition],
) -> usize {
    let n0 = constants.number_density.n0;
    let centroid_limit = match settings.surface_detection {
        SurfaceDetection::NumberDensity => None,
        SurfaceDetection::NeighbourDistribution => {
            Some(settings.surface_centroid_offset * settings.l0)
        }
    };
    conditions.par_iter_mut().enumerate().for_each(|(i, c)| {
        let k = kinds[i];
        let threshold = settings.surface_threshold_for(k) * n0;
        *c = if !k.in_pressure_equation() {
            PressureCondition::Excluded
        } else if k.is_solid() {
            if number_density[i] < threshold {
                PressureCondition::FreeSurface
            } else {
                PressureCondition::Interior
            }
        } else if number_density[i] >= threshold {
            PressureCondition::Interior
        } else {
            let one_sided = centroid_limit.is_none_or(|limit| {
                let offset = centroid_offset(
                    i,
                    positions,
                    number_density[i],
                    neighbours,
                    &constants.number_density,
                    segments,
                );
                offset.length() >= limit
            });
            if one_sided {
                PressureCondition::FreeSurface
            } else {
                PressureCondition::Interior
            }
        };
    });
    let radius2 = constants.laplacian.radius * constants.laplacian.radius;
    let reached = connected_to_surface(positions, conditions, neighbours, near, radius2);
    let surface = conditions
        .iter()
        .filter(|c| **c == PressureCondition::FreeSurface)
        .count();
    for (c, r) in conditions.iter_mut().zip(&reached) {
        if *c == PressureCondition::Interior && !r {
            *c = PressureCondition::Excluded;
        }
    }
    surface
}

/// Which particles a free-surface particle reaches through interior ones,
/// each step between two particles closer than `√radius2` that `neighbours`
/// pairs (the free-surface ones included). `neighbours` must be symmetric
/// (`j` in `i`'s row exactly when `i` is in `j`'s, as the cell search over
/// one reach makes it); `near` a subset of it, or the same list.
///
/// A serial flood fill, so its cost is the pairs it walks: it walks `near`
/// first, then each particle it left unreached looks for a reached
/// neighbour in `neighbours`, and the flood goes on from any it finds. That
/// reaches what a flood over `neighbours` alone reaches: a particle joined
/// to the reached set by a longer pair is found by the second pass, and
/// the flood from it finds the rest.
fn connected_to_surface(
    positions: &[DVec2],
    conditions: &[PressureCondition],
    neighbours: &NeighbourList,
    near: &NeighbourList,
    radius2: f64,
) -> Vec<bool> {
    let mut reached: Vec<bool> = conditions
        .iter()
        .map(|c| *c == PressureCondition::FreeSurface)
        .collect();
    let mut stack: Vec<u32> = (0..conditions.len() as u32)
        .filter(|&i| reached[i as usize])
        .collect();
    let close = |i: usize, j: usize| (positions[j] - positions[i]).length_squared() < radius2;
    let flood = |list: &NeighbourList, stack: &mut Vec<u32>, reached: &mut [bool]| {
        while let Some(i) = stack.pop() {
            let i = i as usize;
            for &j in list.of(i) {
                let j = j as usize;
                if !reached[j] && conditions[j] == PressureCondition::Interior && close(i, j) {
                    reached[j] = true;
                    stack.push(j as u32);
                }
            }
        }
    };
    flood(near, &mut stack, &mut reached);
    if std::ptr::eq(near, neighbours) {
        return reached;
    }
    for u in 0..conditions.len() {
        if !reached[u]
            && conditions[u] == PressureCondition::Interior
            && neighbours
                .of(u)
                .iter()
                .any(|&j| reached[j as usize] && close(u, j as usize))
        {
            reached[u] = true;
            stack.push(u as u32);
            flood(neighbours, &mut stack, &mut reached);
        }
    }
    reached
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::neighbours::grid_and_list_for_test;
    use crate::mps::operators::number_density as number_density_of;

    /// Three 6×6 blocks in a row, one surface particle in the first: the
    /// second lies 3 l0 beyond it (joined only by pairs longer than the
    /// short list's 2.1 l0), the third 5 l0 beyond the second (joined by no
    /// pair under the Laplacian's 4 l0).
    #[test]
    fn the_short_pairs_first_reach_what_the_long_pairs_reach() {
        let l0 = 0.01;
        let positions: Vec<DVec2> = [0.0, 8.0, 18.0]
            .iter()
            .flat_map(|&x0| {
                (0..36).map(move |k| DVec2::new((x0 + (k % 6) as f64) * l0, (k / 6) as f64 * l0))
            })
            .collect();
        let mut conditions = vec![PressureCondition::Interior; positions.len()];
        conditions[0] = PressureCondition::FreeSurface;
        let radius = 4.0 * l0;
        let (_, list) = grid_and_list_for_test(&positions, radius);
        let mut near = NeighbourList::default();
        list.within(&positions, 2.1 * l0, None, &mut near);
        let radius2 = radius * radius;
        let both = connected_to_surface(&positions, &conditions, &list, &near, radius2);
        let long_only = connected_to_surface(&positions, &conditions, &list, &list, radius2);
        let short_only = connected_to_surface(&positions, &conditions, &near, &near, radius2);
        assert_eq!(both, long_only);
        assert!(both[..72].iter().all(|&r| r), "the first two blocks");
        assert!(!both[72..].iter().any(|&r| r), "not the third");
        assert!(
            !short_only[36..72].iter().any(|&r| r),
            "the short pairs alone leave the second block out"
        );
    }

    /// A 30×20 block of fluid, disordered by up to ±0.15 l0 below its top
    /// rows: with number density alone, some interior particles fall under
    /// β n0 and are taken for surface; the centroid test keeps them.
    #[test]
    fn the_centroid_test_keeps_disordered_interior_particles() {
        let l0 = 0.01;
        let (nx, ny) = (30usize, 20usize);
        let positions: Vec<DVec2> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| (i, j)))
            .enumerate()
            .map(|(k, (i, j))| {
                let p = DVec2::new(i as f64 * l0, j as f64 * l0);
                if j + 2 < ny {
                    let a = ((k * 7919) % 1000) as f64 / 1000.0 - 0.5;
                    let b = ((k * 104_729) % 1000) as f64 / 1000.0 - 0.5;
                    p + DVec2::new(a, b) * (0.3 * l0)
                } else {
                    p
                }
            })
            .collect();
        let constants = KernelConstants::new(l0, 2.1 * l0, 4.0 * l0);
        let (_, list) = grid_and_list_for_test(&positions, constants.max_radius());
        let kinds = vec![ParticleKind::Fluid; positions.len()];
        let mut n = vec![0.0; positions.len()];
        number_density_of(
            &positions,
            &list,
            constants.number_density.radius,
            Segments::NONE,
            |_| true,
            &mut n,
        );
        let deep = |i: usize| {
            let p = positions[i] / l0;
            p.x > 3.5 && p.x < nx as f64 - 4.5 && p.y > 3.5 && p.y < ny as f64 - 5.5
        };
        let flagged = |detection| {
            let settings = SolverSettings {
                l0,
                surface_detection: detection,
                ..SolverSettings::default()
            };
            let mut conditions = vec![PressureCondition::Excluded; positions.len()];
            set_boundary_conditions(
                &kinds,
                &positions,
                &n,
                &list,
                &list,
                Segments::NONE,
                &constants,
                &settings,
                &mut conditions,
            );
            let deep_surface = (0..positions.len())
                .filter(|&i| deep(i) && conditions[i] == PressureCondition::FreeSurface)
                .count();
            let top_surface = (0..positions.len())
                .filter(|&i| {
                    let p = positions[i] / l0;
                    p.y > ny as f64 - 1.5 && p.x > 2.5 && p.x < nx as f64 - 3.5
                })
                .all(|i| conditions[i] == PressureCondition::FreeSurface);
            (deep_surface, top_surface)
        };
        let (plain_deep, plain_top) = flagged(SurfaceDetection::NumberDensity);
        let (centroid_deep, centroid_top) = flagged(SurfaceDetection::NeighbourDistribution);
        assert!(
            plain_top && centroid_top,
            "the top row is surface either way"
        );
        assert!(
            plain_deep > 10,
            "number density alone flags {plain_deep} deep particles"
        );
        assert_eq!(centroid_deep, 0, "the centroid test flags {centroid_deep}");
    }
}
