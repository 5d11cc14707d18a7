//! The MPS particle interaction models, each a small function over slices.
//!
//! `d = 2` throughout. Every function reads the neighbours of particle `i`
//! from a [`NeighbourList`] built at a radius at least the operator's and
//! skips those beyond the operator's own radius.

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::{LatticeConstants, weight};
use super::neighbours::NeighbourList;

/// Space dimension.
pub const DIMENSION: f64 = 2.0;

/// Particle number density `n_i = Σ_{j≠i} w(|r_j - r_i|)` (Eq. 9 evaluated at
/// the current positions) for the particles where `wanted(i)`; others get 0.
pub fn number_density(
    positions: &[DVec2],
    neighbours: &NeighbourList,
    radius: f64,
    wanted: impl Fn(usize) -> bool + Sync,
    out: &mut [f64],
) {
    out.par_iter_mut().enumerate().for_each(|(i, n)| {
        *n = if wanted(i) {
            // The list may be built at a larger radius: the square test
            // skips the square root of the neighbours beyond this one.
            let p = positions[i];
            let radius2 = radius * radius;
            neighbours
                .of(i)
                .iter()
                .map(|&j| {
                    let r2 = (positions[j as usize] - p).length_squared();
                    if r2 < radius2 {
                        weight(r2.sqrt(), radius)
                    } else {
                        0.0
                    }
                })
                .sum()
        } else {
            0.0
        };
    });
}

/// Gradient model `<∇φ>_i = (d/n0) Σ_{j≠i} (φ_j - φ_i)/|r_ij|² · r_ij · w(|r_ij|)`
/// (Eq. 8) for one particle, over the neighbours where `counts(j)`.
pub fn gradient_at(
    i: usize,
    positions: &[DVec2],
    values: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    counts: impl Fn(usize) -> bool,
) -> DVec2 {
    gradient_with_reference(
        i, values[i], positions, values, neighbours, constants, counts,
    )
}

/// Eq. 8 with `φ_i` replaced by `reference` (Koshizuka's stabilised form
/// passes the neighbourhood minimum `P̂_i`, so that pressure forces stay
/// repulsive). The plain form of [`corrected_gradient_with_reference`].
pub fn gradient_with_reference(
    i: usize,
    reference: f64,
    positions: &[DVec2],
    values: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    counts: impl Fn(usize) -> bool,
) -> DVec2 {
    corrected_gradient_with_reference(
        i,
        reference,
        positions,
        values,
        neighbours,
        constants,
        counts,
        f64::INFINITY,
    )
    .0
}

/// Eq. 8 with reference `P̂_i` and a first-order corrective matrix
/// (Randles & Libersky 1996; Khayyer & Gotoh 2011 for MPS):
/// `<∇φ>_i = C_i (1/n0) Σ_{j≠i} (φ_j - P̂_i)/|r_ij|² · r_ij · w(|r_ij|)` with
/// `C_i = [(1/n0) Σ_j w(|r_ij|) r_ij ⊗ r_ij / |r_ij|²]⁻¹`, which is `d I` on
/// the initial lattice (so there it equals [`gradient_with_reference`]) and
/// makes the gradient of a linear field exact for any arrangement of a full
/// neighbourhood. Where the neighbourhood is truncated (near a free surface)
/// `C_i` amplifies the stabilising repulsion, so it is used only where
/// `det(C_i⁻¹) ≥ min_fill · det` of the lattice's (`1/d²`); elsewhere the
/// result is the plain stabilised form. Returns the gradient and whether it
/// was corrected.
#[allow(clippy::too_many_arguments)]
pub fn corrected_gradient_with_reference(
    i: usize,
    reference: f64,
    positions: &[DVec2],
    values: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    counts: impl Fn(usize) -> bool,
    min_fill: f64,
) -> (DVec2, bool) {
    let p = positions[i];
    let radius2 = constants.radius * constants.radius;
    let mut sum = DVec2::ZERO;
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for &j in neighbours.of(i) {
        let j = j as usize;
        if !counts(j) {
            continue;
        }
        let r_ij = positions[j] - p;
        let r2 = r_ij.length_squared();
        if r2 >= radius2 {
            continue;
        }
        let w = weight(r2.sqrt(), constants.radius);
        if w > 0.0 {
            sum += r_ij * ((values[j] - reference) * w / r2);
            let f = w / r2;
            xx += f * r_ij.x * r_ij.x;
            xy += f * r_ij.x * r_ij.y;
            yy += f * r_ij.y * r_ij.y;
        }
    }
    let inv_n0 = 1.0 / constants.n0;
    let (xx, xy, yy) = (xx * inv_n0, xy * inv_n0, yy * inv_n0);
    let det = xx * yy - xy * xy;
    let lattice_det = 1.0 / (DIMENSION * DIMENSION);
    if det >= min_fill * lattice_det {
        let b = sum * inv_n0;
        (
            DVec2::new(yy * b.x - xy * b.y, xx * b.y - xy * b.x) / det,
            true,
        )
    } else {
        (sum * (DIMENSION / constants.n0), false)
    }
}

/// Laplacian model `<∇²φ>_i = (2d/(λ n0)) Σ_{j≠i} (φ_j - φ_i) w(|r_ij|)`
/// (Eq. 10, bracket as intended) for one particle, over neighbours where `counts(j)`.
pub fn laplacian_at(
    i: usize,
    positions: &[DVec2],
    values: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    counts: impl Fn(usize) -> bool,
) -> f64 {
    let p = positions[i];
    let mut sum = 0.0;
    for &j in neighbours.of(i) {
        let j = j as usize;
        if counts(j) {
            sum += (values[j] - values[i]) * weight((positions[j] - p).length(), constants.radius);
        }
    }
    sum * (2.0 * DIMENSION / (constants.lambda * constants.n0))
}

/// Coefficient `a_ij` of `(φ_j - φ_i)` in the higher-order Laplacian (HL,
/// Khayyer & Gotoh 2010, 2D): `(1/n0) (∂²w/∂r² - (1/r) ∂w/∂r)` for
/// `w = r_e/r - 1`, that is `3 r_e/(n0 r³)`, for `0 < r < r_e` (m⁻²).
#[inline]
pub fn higher_order_laplacian_coefficient(distance: f64, constants: &LatticeConstants) -> f64 {
    if distance > 0.0 && distance < constants.radius {
        3.0 * constants.radius / (constants.n0 * distance * distance * distance)
    } else {
        0.0
    }
}

/// Coefficient `a_ij` of `(φ_j - φ_i)` in the standard Laplacian (Eq. 10):
/// `(2d/(λ n0)) w(r)` (m⁻²).
#[inline]
pub fn standard_laplacian_coefficient(distance: f64, constants: &LatticeConstants) -> f64 {
    2.0 * DIMENSION / (constants.lambda * constants.n0) * weight(distance, constants.radius)
}

/// Rate of change of the number density and the velocity divergence of one
/// particle, over the neighbours where `counts(j)`, with `r_ij = r_j - r_i`
/// and `u_ij = u_j - u_i`:
/// - `Dn_i/Dt = Σ_j (∂w/∂r) (r_ij·u_ij)/|r_ij| = -Σ_j r_e (r_ij·u_ij)/|r_ij|³`
///   (Khayyer & Gotoh 2009, the analytic time derivative of Eq. 9), 1/s;
/// - `<∇·u>_i = (d/n0) Σ_j (u_ij·r_ij) w(|r_ij|)/|r_ij|²` (the MPS
///   divergence model, Eq. 8's form), 1/s.
pub fn density_rate_and_divergence(
    i: usize,
    positions: &[DVec2],
    velocities: &[DVec2],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    counts: impl Fn(usize) -> bool,
) -> (f64, f64) {
    let (xi, vi) = (positions[i], velocities[i]);
    let radius2 = constants.radius * constants.radius;
    let (mut rate, mut divergence) = (0.0, 0.0);
    for &j in neighbours.of(i) {
        let j = j as usize;
        if !counts(j) {
            continue;
        }
        let r = positions[j] - xi;
        let r2 = r.length_squared();
        if r2 >= radius2 || r2 == 0.0 {
            continue;
        }
        let distance = r2.sqrt();
        let approach = r.dot(velocities[j] - vi);
        rate -= constants.radius * approach / (r2 * distance);
        divergence += approach * weight(distance, constants.radius) / r2;
    }
    (rate, divergence * DIMENSION / constants.n0)
}

/// Offset of the weighted neighbour centroid from particle `i`,
/// `Σ_j w(|r_ij|) r_ij / n_i` (m), over the neighbours within the radius of
/// `constants` (Xu & Jin 2016's particle-centroid deviation; `n_i` the
/// particle's number density at that radius). Near zero inside the fluid
/// however disordered; about `0.3-0.5 l0` on a free surface.
pub fn centroid_offset(
    i: usize,
    positions: &[DVec2],
    number_density: f64,
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
) -> DVec2 {
    let xi = positions[i];
    let radius2 = constants.radius * constants.radius;
    let mut sum = DVec2::ZERO;
    for &j in neighbours.of(i) {
        let r = positions[j as usize] - xi;
        let r2 = r.length_squared();
        if r2 < radius2 {
            sum += r * weight(r2.sqrt(), constants.radius);
        }
    }
    if number_density > 0.0 {
        sum / number_density
    } else {
        DVec2::ZERO
    }
}

/// Eq. 10 applied to a vector field (each component), for the viscous term.
pub fn vector_laplacian_at(
    i: usize,
    positions: &[DVec2],
    values: &[DVec2],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
) -> DVec2 {
    let p = positions[i];
    let mut sum = DVec2::ZERO;
    for &j in neighbours.of(i) {
        let j = j as usize;
        sum += (values[j] - values[i]) * weight((positions[j] - p).length(), constants.radius);
    }
    sum * (2.0 * DIMENSION / (constants.lambda * constants.n0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::neighbours::{Aabb, CellGrid};

    fn lattice(l0: f64, nx: usize, ny: usize) -> Vec<DVec2> {
        (0..nx)
            .flat_map(|i| (0..ny).map(move |j| DVec2::new(i as f64 * l0, j as f64 * l0)))
            .collect()
    }

    fn neighbours_of(positions: &[DVec2], radius: f64) -> NeighbourList {
        let domain = Aabb {
            min: DVec2::splat(-0.1),
            max: DVec2::splat(1.0),
        };
        let mut grid = CellGrid::new(domain, radius);
        grid.rebuild(positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list(positions, radius, &mut list);
        list
    }

    fn interior(positions: &[DVec2], margin: f64, size: f64) -> Vec<usize> {
        (0..positions.len())
            .filter(|&i| {
                let p = positions[i];
                p.x > margin && p.y > margin && p.x < size - margin && p.y < size - margin
            })
            .collect()
    }

    #[test]
    fn number_density_of_interior_equals_n0() {
        let l0 = 0.01;
        let positions = lattice(l0, 30, 30);
        let c = LatticeConstants::for_lattice(l0, 2.1 * l0);
        let list = neighbours_of(&positions, c.radius);
        let mut n = vec![0.0; positions.len()];
        number_density(&positions, &list, c.radius, |_| true, &mut n);
        for i in interior(&positions, 3.0 * l0, 0.29) {
            assert!((n[i] - c.n0).abs() < 1e-12);
        }
    }

    #[test]
    fn gradient_of_linear_field_is_exact_in_interior() {
        let l0 = 0.01;
        let positions = lattice(l0, 30, 30);
        let c = LatticeConstants::for_lattice(l0, 2.1 * l0);
        let list = neighbours_of(&positions, c.radius);
        let slope = DVec2::new(3.0, -7.5);
        let values: Vec<f64> = positions.iter().map(|p| 2.0 + slope.dot(*p)).collect();
        for i in interior(&positions, 3.0 * l0, 0.29) {
            let g = gradient_at(i, &positions, &values, &list, &c, |_| true);
            assert!(
                (g - slope).length() < 1e-9 * slope.length(),
                "{g} vs {slope}"
            );
        }
    }

    #[test]
    fn corrected_gradient_is_exact_on_a_disordered_lattice() {
        let l0 = 0.01;
        // Lattice points displaced by up to ±0.2 l0 (a fixed pseudo-random pattern).
        let positions: Vec<DVec2> = lattice(l0, 30, 30)
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let a = ((k * 7919) % 1000) as f64 / 1000.0 - 0.5;
                let b = ((k * 104_729) % 1000) as f64 / 1000.0 - 0.5;
                *p + DVec2::new(a, b) * (0.4 * l0)
            })
            .collect();
        let c = LatticeConstants::for_lattice(l0, 2.1 * l0);
        let list = neighbours_of(&positions, c.radius);
        let slope = DVec2::new(3.0, -7.5);
        let values: Vec<f64> = positions.iter().map(|p| 2.0 + slope.dot(*p)).collect();
        let (mut plain_worst, mut corrected_worst) = (0.0f64, 0.0f64);
        for i in interior(&positions, 4.0 * l0, 0.26) {
            let plain = gradient_at(i, &positions, &values, &list, &c, |_| true);
            let (g, corrected) = corrected_gradient_with_reference(
                i,
                values[i],
                &positions,
                &values,
                &list,
                &c,
                |_| true,
                0.5,
            );
            assert!(corrected, "particle {i}: full neighbourhood not corrected");
            plain_worst = plain_worst.max((plain - slope).length() / slope.length());
            corrected_worst = corrected_worst.max((g - slope).length() / slope.length());
        }
        assert!(corrected_worst < 1e-9, "corrected: {corrected_worst}");
        // The plain form is off by several percent on such an arrangement.
        assert!(plain_worst > 0.02, "plain: {plain_worst}");
    }

    #[test]
    fn corrected_gradient_equals_the_plain_form_on_the_lattice_and_at_a_surface() {
        let l0 = 0.01;
        let positions = lattice(l0, 30, 30);
        let c = LatticeConstants::for_lattice(l0, 2.1 * l0);
        let list = neighbours_of(&positions, c.radius);
        let values: Vec<f64> = positions.iter().map(|p| (40.0 * p.x).sin() + p.y).collect();
        for i in 0..positions.len() {
            let reference = values[i] - 0.3;
            let plain =
                gradient_with_reference(i, reference, &positions, &values, &list, &c, |_| true);
            let (g, corrected) = corrected_gradient_with_reference(
                i,
                reference,
                &positions,
                &values,
                &list,
                &c,
                |_| true,
                0.9,
            );
            // A full neighbourhood is corrected by C = d I exactly; a
            // particle on the lattice's edge (half its neighbourhood
            // missing) is left to the plain form.
            let cell = (positions[i] / l0).round();
            let (low, high) = (cell.min_element(), cell.max_element());
            let full = low >= 2.0 && high <= 27.0;
            let edge = low == 0.0 || high == 29.0;
            if full || edge {
                assert_eq!(corrected, full, "particle at {}", positions[i]);
                assert!((g - plain).length() <= 1e-9 * plain.length().max(1.0));
            }
        }
    }

    #[test]
    fn laplacian_of_quadratic_field_is_exact_in_interior() {
        let l0 = 0.01;
        let positions = lattice(l0, 40, 40);
        for radius in [2.1 * l0, 4.0 * l0] {
            let c = LatticeConstants::for_lattice(l0, radius);
            let list = neighbours_of(&positions, c.radius);
            // φ = 3x² + 5y² + 2xy + x: ∇²φ = 16.
            let values: Vec<f64> = positions
                .iter()
                .map(|p| 3.0 * p.x * p.x + 5.0 * p.y * p.y + 2.0 * p.x * p.y + p.x)
                .collect();
            for i in interior(&positions, 5.0 * l0, 0.39) {
                let lap = laplacian_at(i, &positions, &values, &list, &c, |_| true);
                assert!((lap - 16.0).abs() < 1e-6, "radius {radius}: {lap}");
                let vectors: Vec<DVec2> = values.iter().map(|v| DVec2::new(*v, -*v)).collect();
                let vl = vector_laplacian_at(i, &positions, &vectors, &list, &c);
                assert!((vl - DVec2::new(16.0, -16.0)).length() < 1e-5);
            }
        }
    }
}
