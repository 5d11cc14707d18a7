//! Rigid bodies made of particles: the wedge's geometry and its motion.

use glam::DVec2;

use super::particles::ParticleKind;

/// How a rigid body moves (one vertical degree of freedom).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum BodyMotion {
    /// Gravity plus the vertical fluid force, with the whole falling mass per
    /// metre of span (kg/m): `M dV/dt = -M g + F_y`.
    FreeFall {
        /// Falling mass per metre of span, kg/m.
        mass_per_metre: f64,
    },
    /// Prescribed vertical velocity, m/s (negative: moving down).
    ConstantVelocity,
    /// Held in place.
    Fixed,
}

/// Particles of a body in its own frame (keel at the origin), with the face
/// each surface particle belongs to.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BodyShape {
    /// Offset of each particle from the body's reference point (the keel), m.
    pub offsets: Vec<DVec2>,
    /// Kind of each particle (surface or interior).
    pub kinds: Vec<ParticleKind>,
    /// Outward normal of the face a surface particle stands for: the face's
    /// unit normal, or for the keel particle, which stands for both sloping
    /// faces, the mean of theirs; zero for interior particles.
    pub normals: Vec<DVec2>,
    /// Face length a surface particle stands for, m: the stretch of its face
    /// between the midpoints to its neighbours along it, the end ones
    /// reaching the keel and the chines (the keel particle: a stretch of each
    /// sloping face); 0 for interior.
    pub face_lengths: Vec<f64>,
    /// From a surface particle to the centroid of the face stretches it
    /// stands for, m: about `l0/2` along its normal for most, but well
    /// below the particle for the keel particle of a steep wedge, whose
    /// stretches reach down the tip where the hull is too thin for any
    /// other particle; zero for interior ones. The fluid's pressure is
    /// carried over this offset with the body frame's hydrostatic gradient.
    pub face_offsets: Vec<DVec2>,
    /// Corners of the outline, body frame, m (for drawing).
    pub outline: Vec<DVec2>,
    /// Depth of the surface particles behind the face they stand for, m
    /// (`l0/2`): the fluid's pressure on the face is extrapolated over it.
    pub surface_depth: f64,
}

/// A symmetric wedge, keel down: deadrise angle `β` (rad) between each
/// sloping face and the horizontal, breadth `B` (m) across the chines, on a
/// rectangular superstructure: vertical sides at `x = ±B/2` rising from the
/// chines and a flat deck `deck` (m) above them, at
/// `y_top = (B/2) tan β + deck` over the keel. The superstructure is there
/// so that the hull is nowhere thinner than its particle layers (as a real
/// drop-test model's V-bottom sits on a box): a bare triangle tapers to zero
/// thickness at the chines, where no layer of particles fits, and water
/// flows through it.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wedge {
    /// Deadrise angle β, rad.
    pub deadrise: f64,
    /// Breadth across the chines (and the deck), m.
    pub breadth: f64,
    /// Height of the vertical sides from the chines to the deck, m; at least
    /// the depth of the particle layers, `(1 + interior_layers) l0` (see
    /// [`Wedge::new`]).
    pub deck: f64,
}

impl Wedge {
    /// A wedge of deadrise `deadrise` (rad) and breadth `breadth` (m) whose
    /// sides rise `deck = (1 + interior_layers) l0` (m) above the chines: the
    /// depth of its particle layers for spacing `l0` (m), so that the hull is
    /// at least that thick everywhere.
    pub fn new(deadrise: f64, breadth: f64, l0: f64, interior_layers: usize) -> Self {
        Self {
            deadrise,
            breadth,
            deck: (1 + interior_layers) as f64 * l0,
        }
    }

    /// Height from keel to chines, m: `(B/2) tan β`.
    pub fn height(&self) -> f64 {
        0.5 * self.breadth * self.deadrise.tan()
    }

    /// Height from keel to deck, m: `(B/2) tan β + deck`.
    pub fn total_height(&self) -> f64 {
        self.height() + self.deck
    }

    /// Length of one sloping face from keel to chine, m: `(B/2) / cos β`.
    pub fn face_length(&self) -> f64 {
        0.5 * self.breadth / self.deadrise.cos()
    }

    /// Unit vector along the right face from the keel.
    pub fn right_face_direction(&self) -> DVec2 {
        DVec2::new(self.deadrise.cos(), self.deadrise.sin())
    }

    /// Corners of the hull, body frame (keel at the origin), m, anticlockwise:
    /// keel, right chine, right deck corner, left deck corner, left chine.
    pub fn corners(&self) -> [DVec2; 5] {
        let (half, h, top) = (0.5 * self.breadth, self.height(), self.total_height());
        [
            DVec2::ZERO,
            DVec2::new(half, h),
            DVec2::new(half, top),
            DVec2::new(-half, top),
            DVec2::new(-half, h),
        ]
    }

    /// Distances of a body-frame point `p` (m) inside each face of the hull,
    /// m (positive inside): right slope, left slope, right side, left side,
    /// deck. The point is inside the hull when all are positive.
    pub fn depths(&self, p: DVec2) -> [f64; 5] {
        let (sin_b, cos_b) = self.deadrise.sin_cos();
        let half = 0.5 * self.breadth;
        [
            p.y * cos_b - p.x * sin_b,
            p.y * cos_b + p.x * sin_b,
            half - p.x,
            half + p.x,
            self.total_height() - p.y,
        ]
    }

    /// Cross-section area of the hull below a height `depth` above the keel,
    /// m²: `depth² / tan β` up to the chines, then the V's `(B/2)² tan β`
    /// plus `B (depth - (B/2) tan β)` between the sides, up to the deck.
    pub fn area_below(&self, depth: f64) -> f64 {
        let h = self.height();
        let d = depth.clamp(0.0, self.total_height());
        if d <= h {
            d * d / self.deadrise.tan()
        } else {
            h * h / self.deadrise.tan() + self.breadth * (d - h)
        }
    }

    /// Particles of spacing `l0` (m) lining the hull to a depth of
    /// `1 + interior_layers` spacings, in layers that follow its five faces
    /// (the two sloping faces, the two vertical sides, the deck): layer `j`
    /// lies `(j + ½) l0` inside each face. On the sloping faces its particles
    /// are `l0` apart along the face, starting from one particle on the keel
    /// line (`x = 0`, at height `(j + ½) l0 / cos β`); on the sides and the
    /// deck they are spread evenly, about `l0` apart, between the corners
    /// where the layer meets its neighbouring faces' layers. Layer 0 holds
    /// the surface particles (in the pressure equation), the others are
    /// interior (number density only). A particle belongs to the face whose
    /// layer it was placed on; near the keel and the corners, where two
    /// faces' layers meet, and where the hull is thinner than two stacks of
    /// layers (the deck's and the bottom's), a particle closer than `0.7 l0`
    /// to one already placed is left out. The deck should be at least
    /// `(1 + interior_layers) l0` above the chines ([`Wedge::new`]), or the
    /// chines are left without particles.
    ///
    /// Why not the fluid's square lattice: cut by a sloping face, it leaves
    /// the surface particles at depths anywhere in `(0, l0)`, a staircase;
    /// wetted ones then see uneven neighbourhoods, many fall below the
    /// free-surface threshold `β n0` and get `P = 0` while the water on them
    /// is under pressure, and the integrated force comes out low.
    pub fn particles(&self, l0: f64, interior_layers: usize) -> BodyShape {
        let (sin_b, cos_b) = self.deadrise.sin_cos();
        let half = 0.5 * self.breadth;
        let top = self.total_height();
        let along_right = DVec2::new(cos_b, sin_b);
        let right_normal = DVec2::new(sin_b, -cos_b);
        let left_normal = DVec2::new(-sin_b, -cos_b);
        let keel_normal = 0.5 * (right_normal + left_normal);
        // Face of each particle: 0 right slope, 1 left slope, 2 right side,
        // 3 left side, 4 deck, 5 keel (both sloping faces).
        let normals = [
            right_normal,
            left_normal,
            DVec2::X,
            -DVec2::X,
            DVec2::Y,
            keel_normal,
        ];
        let tolerance = 1e-9 * l0;
        let min_spacing_sq = (0.7 * l0) * (0.7 * l0);
        let mut shape = BodyShape {
            outline: self.corners().to_vec(),
            surface_depth: 0.5 * l0,
            ..BodyShape::default()
        };
        let mut face_of = Vec::new();
        let mirror = |p: DVec2| DVec2::new(-p.x, p.y);
        // `n + 1` points spread evenly from `a` to `b`, about `l0` apart (one
        // at the midpoint when they are closer than `0.7 l0`).
        let spread = |a: DVec2, b: DVec2| -> Vec<DVec2> {
            let length = a.distance(b);
            if length < 0.7 * l0 {
                return vec![a.lerp(b, 0.5)];
            }
            let n = ((length / l0).round() as usize).max(1);
            (0..=n).map(|k| a.lerp(b, k as f64 / n as f64)).collect()
        };
        for layer in 0..=interior_layers {
            let offset = (layer as f64 + 0.5) * l0;
            let kind = if layer == 0 {
                ParticleKind::BodySurface
            } else {
                ParticleKind::BodyInterior
            };
            // Is `p` at least `offset` inside every face (within round-off)?
            let within = |p: DVec2| self.depths(p).iter().all(|&d| d > offset - tolerance);
            let mut candidates = Vec::new();
            let keel_point = DVec2::new(0.0, offset / cos_b);
            candidates.push((keel_point, 5));
            // Sloping faces, from the keel to the corner with the sides' (or
            // the deck's) layer, at `t` along the face from the keel point:
            // `l0` apart, with one more on the corner itself. Where the last
            // step falls short of the corner by less than `0.7 l0`, the
            // corner would be crowded out and leave a gap of up to `1.7 l0`
            // at the chine: by `0.4 l0` or more, the last one moves to
            // halfway between its predecessor and the corner; by less, it
            // stands for the corner.
            let to_side = (half - offset) / cos_b;
            let to_deck = (top - offset - offset / cos_b) / sin_b;
            let corner = to_side.min(to_deck);
            let mut along: Vec<f64> = (1..)
                .map(|k| k as f64 * l0)
                .take_while(|&t| t <= corner + tolerance)
                .collect();
            let last = along.last().copied().unwrap_or(0.0);
            if corner - last >= 0.7 * l0 {
                along.push(corner);
            } else if corner - last >= 0.4 * l0 && !along.is_empty() {
                let before = along.len().checked_sub(2).map_or(0.0, |m| along[m]);
                let n = along.len();
                along[n - 1] = 0.5 * (before + corner);
                along.push(corner);
            }
            for t in along {
                let p = keel_point + along_right * t;
                if !within(p) {
                    continue;
                }
                if 2.0 * p.x < 0.7 * l0 {
                    // Too close to its mirror image (steep wedges): the
                    // keel particle covers this stretch, on both sides alike.
                    continue;
                }
                candidates.push((p, 0));
                candidates.push((mirror(p), 1));
            }
            // Sides, from the corner with the slope's layer up to the deck's.
            let x = half - offset;
            let bottom = x * self.deadrise.tan() + offset / cos_b;
            let deck_y = top - offset;
            if x > 0.0 && bottom <= deck_y {
                for p in spread(DVec2::new(x, bottom), DVec2::new(x, deck_y)) {
                    candidates.push((p, 2));
                    candidates.push((mirror(p), 3));
                }
            }
            // Deck, between the corners with the sides' layers (or with the
            // slopes' layers where those meet it first), in mirror pairs.
            let reach = x.min((deck_y - offset / cos_b) / self.deadrise.tan());
            if reach >= 0.0 {
                let points = spread(DVec2::new(reach, deck_y), DVec2::new(-reach, deck_y));
                let pairs = points.len().div_ceil(2);
                for p in &points[..pairs] {
                    if p.x.abs() < 0.35 * l0 {
                        candidates.push((DVec2::new(0.0, deck_y), 4));
                    } else {
                        candidates.push((*p, 4));
                        candidates.push((mirror(*p), 4));
                    }
                }
            }
            for (p, face) in candidates {
                let inside = self.depths(p).iter().all(|&d| d > 0.0);
                let crowded = shape
                    .offsets
                    .iter()
                    .any(|q| q.distance_squared(p) < min_spacing_sq);
                if !inside || crowded {
                    continue;
                }
                shape.offsets.push(p);
                shape.kinds.push(kind);
                if layer == 0 {
                    face_of.push(Some(face));
                    shape.normals.push(normals[face]);
                } else {
                    face_of.push(None);
                    shape.normals.push(DVec2::ZERO);
                }
            }
        }
        // Each surface particle stands for the stretch of its face between
        // the midpoints to its neighbours along it, the end ones reaching the
        // face's corners; the keel particle for a stretch of each sloping
        // face.
        let mut lengths = vec![0.0; face_of.len()];
        let mut moments = vec![DVec2::ZERO; face_of.len()];
        let h = self.height();
        // (face, direction along it, its origin, extent along it).
        let faces = [
            (0, along_right, DVec2::ZERO, 0.0, self.face_length()),
            (1, mirror(along_right), DVec2::ZERO, 0.0, self.face_length()),
            (2, DVec2::Y, DVec2::new(half, 0.0), h, top),
            (3, DVec2::Y, DVec2::new(-half, 0.0), h, top),
            (4, DVec2::X, DVec2::new(0.0, top), -half, half),
        ];
        for (face, direction, origin, start, end) in faces {
            let mut members: Vec<(f64, usize)> = face_of
                .iter()
                .enumerate()
                .filter(|(_, f)| **f == Some(face) || (face < 2 && **f == Some(5)))
                .map(|(k, _)| (shape.offsets[k].dot(direction), k))
                .collect();
            members.sort_by(|a, b| a.0.total_cmp(&b.0));
            for (m, &(along, k)) in members.iter().enumerate() {
                let low = if m == 0 {
                    start
                } else {
                    0.5 * (members[m - 1].0 + along)
                };
                let high = members
                    .get(m + 1)
                    .map_or(end, |next| 0.5 * (along + next.0));
                let length = (high - low).max(0.0);
                lengths[k] += length;
                moments[k] += length * (origin + direction * (0.5 * (low + high)));
            }
        }
        shape.face_offsets = (0..face_of.len())
            .map(|k| {
                if lengths[k] > 0.0 {
                    moments[k] / lengths[k] - shape.offsets[k]
                } else {
                    DVec2::ZERO
                }
            })
            .collect();
        shape.face_lengths = lengths;
        shape
    }
}

/// A rigid body in the scene: its particles are the contiguous range
/// `first_particle..first_particle + shape.offsets.len()` of the particle arrays.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RigidBody {
    /// Geometry of the wedge.
    pub wedge: Wedge,
    /// How it moves.
    pub motion: BodyMotion,
    /// Particles in the body frame.
    pub shape: BodyShape,
    /// Index of its first particle.
    pub first_particle: usize,
    /// Position of the keel, m.
    pub keel: DVec2,
    /// Vertical velocity, m/s (y up).
    pub velocity: f64,
    /// Vertical acceleration of the last step, m/s².
    pub acceleration: f64,
    /// Fluid force of the last step, N per metre of span:
    /// `F = Σ_k P_k^face s_k (-n_k)` over the surface particles `k`, with `s_k`
    /// the face length the particle stands for and `n_k` the face's outward
    /// normal. `P_k^face` is the particle's pressure carried from its centre
    /// (about `l0/2` behind the face) to the centroid of its face stretches,
    /// `d_k` away ([`BodyShape::face_offsets`]), with the hydrostatic
    /// gradient of the body's frame: `P_k^face = P_k + ρ (g - a_body)·d_k`,
    /// on wetted particles (`P_k > 0`).
    pub fluid_force: DVec2,
}

impl RigidBody {
    /// Range of the body's particles in the particle arrays.
    pub fn particle_range(&self) -> std::ops::Range<usize> {
        self.first_particle..self.first_particle + self.shape.offsets.len()
    }

    /// Falling mass per metre of span, kg/m, for free fall.
    pub fn mass_per_metre(&self) -> Option<f64> {
        match self.motion {
            BodyMotion::FreeFall { mass_per_metre } => Some(mass_per_metre),
            _ => None,
        }
    }

    /// Fluid force on the body, N per metre of span (see
    /// [`RigidBody::fluid_force`]), from the pressures (Pa) of its particles,
    /// `pressures[k]` for body particle `k` (interior ones are ignored), the
    /// fluid's density ρ (kg/m³) and gravity g (m/s²), with the body's
    /// present acceleration: `F = Σ_k (P_k + ρ (g - a)·d_k) s_k (-n_k)`
    /// over wetted surface particles (`P_k > 0`), `d_k` the offset to the
    /// centroid of the face it stands for ([`BodyShape::face_offsets`]).
    pub fn pressure_force(&self, pressures: &[f64], density: f64, gravity: DVec2) -> DVec2 {
        let shape = &self.shape;
        let wall_gradient = (gravity - DVec2::new(0.0, self.acceleration)) * density;
        let mut force = DVec2::ZERO;
        for (k, &pressure) in pressures.iter().enumerate() {
            if shape.kinds[k] == ParticleKind::BodySurface && pressure > 0.0 {
                let normal = shape.normals[k];
                let face_pressure = pressure + wall_gradient.dot(shape.face_offsets[k]);
                force -= normal * (face_pressure * shape.face_lengths[k]);
            }
        }
        force
    }

    /// A point on the right face at `distance` (m) along it from the keel, world frame.
    pub fn right_face_point(&self, distance: f64) -> DVec2 {
        self.keel + self.wedge.right_face_direction() * distance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wedge_particles_are_spaced_and_have_a_single_keel() {
        for deg in [5.0f64, 30.0, 45.0, 60.0, 85.0] {
            let l0 = 0.01;
            let w = Wedge::new(deg.to_radians(), 0.3, l0, 2);
            let shape = w.particles(l0, 2);
            for (i, p) in shape.offsets.iter().enumerate() {
                for q in &shape.offsets[i + 1..] {
                    assert!(
                        p.distance(*q) >= 0.7 * l0 - 1e-12,
                        "{deg}°: {p} and {q} crowd"
                    );
                }
            }
            let lowest = shape
                .offsets
                .iter()
                .min_by(|a, b| a.y.total_cmp(&b.y))
                .expect("particles");
            assert_eq!(
                lowest.x, 0.0,
                "{deg}°: the lowest particle is off the keel line"
            );
            assert!(shape.kinds.contains(&ParticleKind::BodySurface));
        }
    }

    #[test]
    fn surface_particles_lie_half_a_spacing_inside_their_face() {
        let l0 = 0.01;
        let w = Wedge::new(30f64.to_radians(), 0.4, l0, 2);
        let shape = w.particles(l0, 2);
        let (sin_b, cos_b) = w.deadrise.sin_cos();
        let mut on_right_face = 0;
        for (k, p) in shape.offsets.iter().enumerate() {
            // The right sloping face's (the right side's normal is +x too).
            if shape.kinds[k] == ParticleKind::BodySurface
                && shape.normals[k].x > 0.0
                && shape.normals[k].y < 0.0
            {
                let depth = p.y * cos_b - p.x * sin_b;
                assert!((depth - 0.5 * l0).abs() < 1e-12, "depth {depth} at {p}");
                on_right_face += 1;
            }
        }
        // The face is 0.231 m long: about 23 particles l0 apart.
        assert!((20..=24).contains(&on_right_face), "{on_right_face}");
    }

    /// Hydrostatic pressure at the particles' centres, `ρ g (h - y_k)`,
    /// integrates to Archimedes' `ρ g A(h)` within 3 %: normals, face
    /// lengths, the keel particle and the extrapolation to the face together
    /// (without the extrapolation the force is about `(1 - δ cos β / d)²` of
    /// it, 7 % low at 45°). Steep wedges included: their tip, narrower than
    /// `l0` over a height of about `(l0/2) tan β`, holds no particle but the
    /// keel one, whose pressure is carried down to the centroid of the tip's
    /// faces (before that, the force read 8 % low at 80° and 30 % at 85°).
    /// Several depths, so the waterline cuts the faces' stretches at
    /// different places.
    #[test]
    fn hydrostatic_pressure_integrates_to_the_displaced_weight() {
        let (rho, g) = (1000.0, 9.81);
        for deg in [10.0f64, 20.0, 30.0, 45.0, 60.0, 70.0, 75.0, 80.0, 85.0] {
            let l0 = 0.01;
            let wedge = Wedge::new(deg.to_radians(), 0.4, l0, 2);
            let body = RigidBody {
                wedge,
                motion: BodyMotion::Fixed,
                shape: wedge.particles(l0, 2),
                first_particle: 0,
                keel: DVec2::ZERO,
                velocity: 0.0,
                acceleration: 0.0,
                fluid_force: DVec2::ZERO,
            };
            for depth in [0.1_f64.min(0.8 * wedge.height()), 0.095, 0.105, 0.15, 0.2] {
                // At 85° the keel particle stands for the lowest 8 cm of each
                // face; until the water is well above that, where the waterline
                // cuts the next stretch moves the sum by up to 5 %.
                let tolerance = if deg > 80.0 && depth < 0.15 {
                    0.05
                } else {
                    0.03
                };
                let pressures: Vec<f64> = body
                    .shape
                    .offsets
                    .iter()
                    .map(|p| (rho * g * (depth - p.y)).max(0.0))
                    .collect();
                let force = body.pressure_force(&pressures, rho, DVec2::new(0.0, -g));
                let expected = rho * g * wedge.area_below(depth);
                assert!(
                    (force.y / expected - 1.0).abs() < tolerance,
                    "{deg}°: F_y {} N/m, rho g A {expected} N/m",
                    force.y
                );
                assert!(force.x.abs() < 1e-9 * expected, "{deg}°: F_x {}", force.x);
            }
        }
    }

    /// The hull's perimeter now includes the two sides, `deck` each, above
    /// the chines, and the deck, `B`, in place of the bare triangle's top.
    #[test]
    fn face_lengths_sum_to_the_perimeter() {
        for deg in [5.0f64, 10.0, 30.0, 45.0, 85.0] {
            for l0 in [0.01, 0.02] {
                let w = Wedge::new(deg.to_radians(), 0.4, l0, 2);
                let shape = w.particles(l0, 2);
                let total: f64 = shape.face_lengths.iter().sum();
                let perimeter = 2.0 * w.face_length() + 2.0 * w.deck + w.breadth;
                assert!(
                    (total - perimeter).abs() < 1e-9,
                    "{deg}°, l0 = {l0}: {total} m against {perimeter} m"
                );
            }
        }
    }

    /// No holes: every point of the hull's boundary, the chines of flat
    /// wedges included, lies within about `l0` of a surface particle (the
    /// layer is `l0/2` inside its face and its particles about `l0` apart,
    /// so the nearest one is some `0.5..0.8 l0` away; 1.0 l0 allowed); and
    /// the particles are placed in mirror pairs.
    #[test]
    fn surface_particles_line_the_whole_hull() {
        for deg in [5.0f64, 10.0, 45.0] {
            for l0 in [0.01, 0.02] {
                let w = Wedge::new(deg.to_radians(), 0.4, l0, 2);
                let shape = w.particles(l0, 2);
                let surface: Vec<DVec2> = shape
                    .offsets
                    .iter()
                    .zip(&shape.kinds)
                    .filter(|(_, k)| **k == ParticleKind::BodySurface)
                    .map(|(p, _)| *p)
                    .collect();
                let corners = w.corners();
                for (c, &a) in corners.iter().enumerate() {
                    let b = corners[(c + 1) % corners.len()];
                    let steps = (a.distance(b) / (0.05 * l0)).ceil() as usize;
                    for s in 0..=steps {
                        let point = a.lerp(b, s as f64 / steps as f64);
                        let nearest = surface
                            .iter()
                            .map(|p| p.distance(point))
                            .fold(f64::INFINITY, f64::min);
                        assert!(
                            nearest <= 1.0 * l0,
                            "{deg}°, l0 = {l0}: hole at {point}, nearest particle {nearest} m"
                        );
                    }
                }
                for p in &shape.offsets {
                    assert!(
                        shape
                            .offsets
                            .iter()
                            .any(|q| (*q - DVec2::new(-p.x, p.y)).length() < 1e-12),
                        "{deg}°, l0 = {l0}: {p} has no mirror image"
                    );
                    assert!(w.depths(*p).iter().all(|&d| d > 0.0), "{p} outside");
                }
            }
        }
    }

    #[test]
    fn area_below_the_chines_is_the_v_and_above_adds_the_box() {
        let w = Wedge::new(45f64.to_radians(), 0.4, 0.01, 2);
        assert!((w.area_below(0.1) - 0.01).abs() < 1e-12);
        assert!((w.area_below(w.height()) - 0.04).abs() < 1e-12);
        assert!((w.area_below(0.22) - (0.04 + 0.4 * 0.02)).abs() < 1e-12);
        assert!((w.area_below(1.0) - (0.04 + 0.4 * w.deck)).abs() < 1e-12);
    }
}
