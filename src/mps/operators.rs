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

/// Body surface particles seen as segments of their face
/// ([`BodyFace::Segments`](super::BodyFace::Segments)): each carries the
/// vector `l0 t` along the face it stands for (`t` the unit tangent; zero
/// for every other particle), and a pair of one body surface particle and
/// one particle not of the body interacts as the mean of the point pair's
/// interaction over that segment, centred on the body particle. A fluid
/// particle sliding along a straight row of such particles sees a smooth
/// line of uniform density instead of the row's bumps, whose period `l0`
/// and amplitude (in the number density, for `r_e = 2.1 l0`, 0.48 % of
/// `n0` at one spacing from the row, 1.1 % at one and a half) turn a
/// steady slide into a pressure noise of period `l0/u_t`.
///
/// The mean is 4-point Gauss–Legendre over the part of the segment within
/// the operator's radius ([`pair_mean`]). A segment pair
/// counts while any of its segment is within the operator's radius (its
/// centre within `r_e + l0/2`, [`Segments::reach`]); the parts beyond
/// add 0. Cut at the centre's distance instead, a segment pair would drop
/// out while half of it still weighs, and the number density beside a
/// face of segments would jump by about 1 % of `n0` at every such step,
/// more than the points' bumps.
#[derive(Clone, Copy, Debug, Default)]
pub struct Segments<'a> {
    along: &'a [DVec2],
    body: &'a [bool],
}

impl<'a> Segments<'a> {
    /// Every particle a point.
    pub const NONE: Segments<'static> = Segments {
        along: &[],
        body: &[],
    };

    /// `along[i]`: `l0 t` of a body surface particle, zero for the others;
    /// `body[i]`: whether particle `i` belongs to the body (pairs within
    /// the body are rigid and stay points). Empty slices: every particle a
    /// point.
    pub fn new(along: &'a [DVec2], body: &'a [bool]) -> Self {
        Self { along, body }
    }

    /// Whether any particle is a segment. The operators run their plain
    /// point-pair loops, unchanged to the bit and as fast as before, when
    /// none is.
    #[inline]
    pub fn is_active(&self) -> bool {
        !self.along.is_empty()
    }

    /// Whether the pair `(i, j)`, `r2` apart squared, counts for an
    /// operator of `radius`, and as what: a point pair within `radius`, a
    /// segment pair (see [`Self::between`]) while its segment reaches
    /// within it.
    #[inline]
    pub fn reach(&self, i: usize, j: usize, r2: f64, radius: f64) -> Reach {
        match self.between(i, j) {
            None if r2 < radius * radius => Reach::Point,
            None => Reach::Beyond,
            Some(a) => {
                let far = radius + 0.5 * a.length();
                if r2 < far * far {
                    Reach::Segment(a)
                } else {
                    Reach::Beyond
                }
            }
        }
    }

    /// The segment of the pair `(i, j)`, as seen along `r_ij = r_j - r_i`:
    /// `Some(l0 t_j)` when `j` is a body surface particle and `i` is not of
    /// the body, `Some(-l0 t_i)` the other way round, `None` for a point pair.
    #[inline]
    pub fn between(&self, i: usize, j: usize) -> Option<DVec2> {
        if self.along.is_empty() || self.body[i] == self.body[j] {
            return None;
        }
        let (a, b) = (self.along[i], self.along[j]);
        if b != DVec2::ZERO {
            Some(b)
        } else if a != DVec2::ZERO {
            Some(-a)
        } else {
            None
        }
    }
}

/// How a pair counts for an operator ([`Segments::reach`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reach {
    /// Out of the operator's reach.
    Beyond,
    /// A point pair within its radius.
    Point,
    /// A segment pair (the segment `a`) reaching within its radius.
    Segment(DVec2),
}

impl Reach {
    /// The segment, for [`pair_mean`]; `None` for a point pair.
    #[inline]
    pub fn segment(self) -> Option<DVec2> {
        match self {
            Reach::Segment(a) => Some(a),
            _ => None,
        }
    }
}

/// 4-point Gauss–Legendre on `[-1/2, 1/2]`: the nodes `±s` and their
/// weight (the four weights sum to 1).
const SEGMENT_NODES: [(f64, f64); 2] = [
    (0.169_990_521_792_428_1, 0.326_072_577_431_273_1),
    (0.430_568_155_797_026_3, 0.173_927_422_568_726_9),
];

/// `f(r_ij)` for a point pair, or for a pair with segment `a`
/// ([`Segments::between`]) its mean over `r_ij + s a`, `s ∈ [-1/2, 1/2]`,
/// where `f` is 0 beyond `radius`: the quadrature runs over the part of the
/// segment within `radius` only, where `f` is smooth (over the whole
/// segment, the kink at the radius left a tangential swing of 0.14 % of
/// `n0` in the number density beside a face, against the points' 0.48 %).
/// The same pair seen from its other particle (`-r_ij`, `-a`) gives the
/// same nodes to the bit, so a function of `|r|` is symmetric exactly.
#[inline]
pub fn pair_mean<const N: usize>(
    r_ij: DVec2,
    segment: Option<DVec2>,
    radius: f64,
    f: impl Fn(DVec2) -> [f64; N],
) -> [f64; N] {
    let Some(a) = segment else {
        return f(r_ij);
    };
    // |r + s a|² < radius²  ⇔  aa s² + 2 ra s + (rr - radius²) < 0.
    let (aa, ra) = (a.length_squared(), r_ij.dot(a));
    let disc = ra * ra - aa * (r_ij.length_squared() - radius * radius);
    let mut sum = [0.0; N];
    if disc <= 0.0 {
        return sum;
    }
    let root = disc.sqrt();
    let low = ((-ra - root) / aa).max(-0.5);
    let high = ((-ra + root) / aa).min(0.5);
    if high <= low {
        return sum;
    }
    let (mid, span) = (0.5 * (low + high), high - low);
    for (s, w) in SEGMENT_NODES {
        let (below, above) = (
            f(r_ij + a * (mid - span * s)),
            f(r_ij + a * (mid + span * s)),
        );
        for ((acc, b), c) in sum.iter_mut().zip(below).zip(above) {
            *acc += span * w * (b + c);
        }
    }
    sum
}

/// Particle number density `n_i = Σ_{j≠i} w(|r_j - r_i|)` (Eq. 9 evaluated at
/// the current positions) for the particles where `wanted(i)`; others get 0.
/// Pairs with a body segment take its mean ([`Segments`]).
pub fn number_density(
    positions: &[DVec2],
    neighbours: &NeighbourList,
    radius: f64,
    segments: Segments,
    wanted: impl Fn(usize) -> bool + Sync,
    out: &mut [f64],
) {
    out.par_iter_mut().enumerate().for_each(|(i, n)| {
        // The list may be built at a larger radius: the square test
        // skips the square root of the neighbours beyond this one.
        let p = positions[i];
        *n = if !wanted(i) {
            0.0
        } else if segments.is_active() {
            neighbours
                .of(i)
                .iter()
                .map(|&j| {
                    let r = positions[j as usize] - p;
                    let r2 = r.length_squared();
                    match segments.reach(i, j as usize, r2, radius) {
                        Reach::Beyond => 0.0,
                        Reach::Point => weight(r2.sqrt(), radius),
                        Reach::Segment(a) => {
                            pair_mean(r, Some(a), radius, |r| [weight(r.length(), radius)])[0]
                        }
                    }
                })
                .sum::<f64>()
                + 0.0
        } else {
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
                .sum::<f64>()
                // An empty sum is -0.0; `+ 0.0` makes it +0.0, as a sum of
                // zeros over a longer list reads, and changes no other value.
                + 0.0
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
        Segments::NONE,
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
/// result is the plain stabilised form. Pairs with a body segment take its
/// mean of `r_ij w/|r_ij|²` and of the matrix's terms ([`Segments`]).
/// Returns the gradient and whether it was corrected.
#[allow(clippy::too_many_arguments)]
pub fn corrected_gradient_with_reference(
    i: usize,
    reference: f64,
    positions: &[DVec2],
    values: &[f64],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    segments: Segments,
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
        let segment = segments.between(i, j);
        if segment.is_none() {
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
            continue;
        }
        let reach = segments.reach(i, j, r2, constants.radius);
        if reach == Reach::Beyond {
            continue;
        }
        let [gx, gy, mxx, mxy, myy] = pair_mean(r_ij, reach.segment(), constants.radius, |r| {
            let r2 = r.length_squared();
            if r2 == 0.0 {
                return [0.0; 5];
            }
            let f = weight(r2.sqrt(), constants.radius) / r2;
            [
                f * r.x,
                f * r.y,
                f * r.x * r.x,
                f * r.x * r.y,
                f * r.y * r.y,
            ]
        });
        sum += DVec2::new(gx, gy) * (values[j] - reference);
        xx += mxx;
        xy += mxy;
        yy += myy;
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
    HigherOrderCoefficient::new(constants).at(distance)
}

/// Coefficient `a_ij` of `(φ_j - φ_i)` in the standard Laplacian (Eq. 10):
/// `(2d/(λ n0)) w(r)` (m⁻²).
#[inline]
pub fn standard_laplacian_coefficient(distance: f64, constants: &LatticeConstants) -> f64 {
    StandardCoefficient::new(constants).at(distance)
}

/// [`standard_laplacian_coefficient`] with its constant factor worked out
/// once, for a loop over many pairs (the same arithmetic, so the same bits).
#[derive(Clone, Copy, Debug)]
pub struct StandardCoefficient {
    /// `2d/(λ n0)`, m⁻².
    scale: f64,
    /// `r_e`, m.
    radius: f64,
}

impl StandardCoefficient {
    /// The factors of one radius.
    pub fn new(constants: &LatticeConstants) -> Self {
        Self {
            scale: 2.0 * DIMENSION / (constants.lambda * constants.n0),
            radius: constants.radius,
        }
    }

    /// `a_ij` at `distance` (m), m⁻².
    #[inline(always)]
    pub fn at(&self, distance: f64) -> f64 {
        self.scale * weight(distance, self.radius)
    }
}

/// [`higher_order_laplacian_coefficient`] with its constant factor worked
/// out once (the same arithmetic, so the same bits).
#[derive(Clone, Copy, Debug)]
pub struct HigherOrderCoefficient {
    /// `3 r_e`, m.
    numerator: f64,
    /// `n0`.
    n0: f64,
    /// `r_e`, m.
    radius: f64,
}

impl HigherOrderCoefficient {
    /// The factors of one radius.
    pub fn new(constants: &LatticeConstants) -> Self {
        Self {
            numerator: 3.0 * constants.radius,
            n0: constants.n0,
            radius: constants.radius,
        }
    }

    /// `a_ij` at `distance` (m), m⁻².
    #[inline(always)]
    pub fn at(&self, distance: f64) -> f64 {
        if distance > 0.0 && distance < self.radius {
            self.numerator / (self.n0 * distance * distance * distance)
        } else {
            0.0
        }
    }
}

/// Rate of change of the number density and the velocity divergence of one
/// particle, over the neighbours where `counts(j)`, with `r_ij = r_j - r_i`
/// and `u_ij = u_j - u_i`:
/// - `Dn_i/Dt = Σ_j (∂w/∂r) (r_ij·u_ij)/|r_ij| = -Σ_j r_e (r_ij·u_ij)/|r_ij|³`
///   (Khayyer & Gotoh 2009, the analytic time derivative of Eq. 9), 1/s;
/// - `<∇·u>_i = (d/n0) Σ_j (u_ij·r_ij) w(|r_ij|)/|r_ij|²` (the MPS
///   divergence model, Eq. 8's form), 1/s.
///
/// Pairs with a body segment take its mean of both terms ([`Segments`]).
/// Inlined, so that a caller that takes one of the two (each source takes
/// one) does not pay the other's division per pair.
#[inline(always)]
pub fn density_rate_and_divergence(
    i: usize,
    positions: &[DVec2],
    velocities: &[DVec2],
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    segments: Segments,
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
        let segment = segments.between(i, j);
        if segment.is_none() {
            if r2 >= radius2 || r2 == 0.0 {
                continue;
            }
            let distance = r2.sqrt();
            let approach = r.dot(velocities[j] - vi);
            rate -= constants.radius * approach / (r2 * distance);
            divergence += approach * weight(distance, constants.radius) / r2;
            continue;
        }
        let reach = segments.reach(i, j, r2, constants.radius);
        if reach == Reach::Beyond {
            continue;
        }
        let u = velocities[j] - vi;
        let [dr, dd] = pair_mean(r, reach.segment(), constants.radius, |r| {
            let r2 = r.length_squared();
            if r2 == 0.0 {
                return [0.0; 2];
            }
            let distance = r2.sqrt();
            let approach = r.dot(u);
            [
                -constants.radius * approach / (r2 * distance),
                approach * weight(distance, constants.radius) / r2,
            ]
        });
        rate += dr;
        divergence += dd;
    }
    (rate, divergence * DIMENSION / constants.n0)
}

/// Offset of the weighted neighbour centroid from particle `i`,
/// `Σ_j w(|r_ij|) r_ij / n_i` (m), over the neighbours within the radius of
/// `constants` (Xu & Jin 2016's particle-centroid deviation; `n_i` the
/// particle's number density at that radius; pairs with a body segment
/// take its mean). Near zero inside the fluid however disordered; about
/// `0.3-0.5 l0` on a free surface.
pub fn centroid_offset(
    i: usize,
    positions: &[DVec2],
    number_density: f64,
    neighbours: &NeighbourList,
    constants: &LatticeConstants,
    segments: Segments,
) -> DVec2 {
    let xi = positions[i];
    let radius2 = constants.radius * constants.radius;
    let mut sum = DVec2::ZERO;
    for &j in neighbours.of(i) {
        let r = positions[j as usize] - xi;
        let r2 = r.length_squared();
        if !segments.is_active() {
            if r2 < radius2 {
                sum += r * weight(r2.sqrt(), constants.radius);
            }
            continue;
        }
        let reach = segments.reach(i, j as usize, r2, constants.radius);
        if reach != Reach::Beyond {
            let [x, y] = pair_mean(r, reach.segment(), constants.radius, |r| {
                let w = weight(r.length(), constants.radius);
                [r.x * w, r.y * w]
            });
            sum += DVec2::new(x, y);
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

    /// A straight face of body surface particles `l0` apart along `y =
    /// 0`, 41 of them centred on the origin, and one fluid particle at
    /// `(x, d)`: its number density at `r_e = 2.1 l0`, the body's
    /// particles as points or as segments.
    fn density_beside_face(l0: f64, x: f64, d: f64, segments: bool) -> f64 {
        let mut positions: Vec<DVec2> =
            (-20..=20).map(|k| DVec2::new(k as f64 * l0, 0.0)).collect();
        positions.push(DVec2::new(x, d));
        let n = positions.len();
        let mut along = vec![DVec2::new(l0, 0.0); n];
        along[n - 1] = DVec2::ZERO;
        let mut body = vec![true; n];
        body[n - 1] = false;
        let radius = 2.1 * l0;
        // The list reaches half a segment further for the face's pairs.
        let extra: Vec<f64> = body
            .iter()
            .map(|&b| if b { 0.5 * l0 } else { 0.0 })
            .collect();
        let list = neighbours_of_shifted(&positions, radius, &extra);
        let seg = if segments {
            Segments::new(&along, &body)
        } else {
            Segments::NONE
        };
        let mut out = vec![0.0; n];
        number_density(&positions, &list, radius, seg, |i| i == n - 1, &mut out);
        out[n - 1]
    }

    /// Neighbours of points that may lie at negative coordinates, each
    /// reaching `extra` further.
    fn neighbours_of_shifted(positions: &[DVec2], radius: f64, extra: &[f64]) -> NeighbourList {
        let domain = Aabb {
            min: DVec2::splat(-1.0),
            max: DVec2::splat(1.0),
        };
        let most = extra.iter().cloned().fold(0.0, f64::max);
        let mut grid = CellGrid::new(domain, radius + most);
        grid.rebuild(positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list_of(radius, Some(extra), |_| true, &mut list);
        list
    }

    /// Water sliding along a face of points feels its bumps; along the same
    /// face as segments it does not, and the mean over a spacing stays.
    #[test]
    fn a_face_of_segments_reads_smooth_to_water_sliding_along_it() {
        let l0 = 0.01;
        let n0 = LatticeConstants::for_lattice(l0, 2.1 * l0).n0;
        for d in [1.0, 1.5] {
            let slide = |segments: bool| -> Vec<f64> {
                (0..20)
                    .map(|k| density_beside_face(l0, k as f64 * l0 / 20.0, d * l0, segments))
                    .collect()
            };
            let swing = |v: &[f64]| {
                v.iter().cloned().fold(f64::MIN, f64::max)
                    - v.iter().cloned().fold(f64::MAX, f64::min)
            };
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let (points, segments) = (slide(false), slide(true));
            assert!(
                swing(&points) > 4e-3 * n0,
                "d = {d} l0: points swing {}",
                swing(&points) / n0
            );
            assert!(
                swing(&segments) < 0.01 * swing(&points),
                "d = {d} l0: segments swing {} against the points' {}",
                swing(&segments) / n0,
                swing(&points) / n0
            );
            assert!(
                (mean(&segments) / mean(&points) - 1.0).abs() < 5e-4,
                "d = {d} l0: mean {} against {}",
                mean(&segments),
                mean(&points)
            );
        }
    }

    #[test]
    fn only_pairs_of_a_body_surface_particle_and_a_non_body_one_are_segments() {
        let t = DVec2::new(0.0, 0.01);
        // 0 fluid, 1 fluid, 2 body surface, 3 body surface, 4 body interior.
        let along = [DVec2::ZERO, DVec2::ZERO, t, t, DVec2::ZERO];
        let body = [false, false, true, true, true];
        let s = Segments::new(&along, &body);
        assert_eq!(s.between(0, 2), Some(t));
        assert_eq!(s.between(2, 0), Some(-t));
        assert_eq!(s.between(0, 1), None);
        assert_eq!(s.between(2, 3), None);
        assert_eq!(s.between(3, 4), None);
        assert_eq!(s.between(0, 4), None);
        assert_eq!(Segments::NONE.between(0, 2), None);
        // A linear function's mean over a segment is its centre value.
        let [m] = pair_mean(DVec2::new(0.3, 0.2), Some(t), 1.0, |r| {
            [2.0 * r.x - 5.0 * r.y]
        });
        assert!((m - (0.6 - 1.0)).abs() < 1e-15);
    }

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
        grid.neighbour_list(radius, &mut list);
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
        number_density(
            &positions,
            &list,
            c.radius,
            Segments::NONE,
            |_| true,
            &mut n,
        );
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
                Segments::NONE,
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
                Segments::NONE,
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
