//! Rigid bodies made of particles: the wedge's geometry and its motion.

use glam::DVec2;

use super::particles::ParticleKind;

/// How a rigid body moves (one vertical degree of freedom).
#[derive(Clone, Copy, Debug, PartialEq)]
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
#[derive(Clone, Debug, Default)]
pub struct BodyShape {
    /// Offset of each particle from the body's reference point (the keel), m.
    pub offsets: Vec<DVec2>,
    /// Kind of each particle (surface or interior).
    pub kinds: Vec<ParticleKind>,
    /// Outward unit normal of the face a surface particle belongs to; zero for interior ones.
    pub normals: Vec<DVec2>,
    /// Face length a surface particle stands for, m (face length / its particle count); 0 for interior.
    pub face_lengths: Vec<f64>,
    /// Corners of the outline, body frame, m (for drawing).
    pub outline: Vec<DVec2>,
}

/// A symmetric wedge, keel down: deadrise angle `β` (rad) between each face
/// and the horizontal, breadth `B` (m) across the top.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wedge {
    /// Deadrise angle β, rad.
    pub deadrise: f64,
    /// Breadth across the top, m.
    pub breadth: f64,
}

impl Wedge {
    /// Height from keel to top, m: `(B/2) tan β`.
    pub fn height(&self) -> f64 {
        0.5 * self.breadth * self.deadrise.tan()
    }

    /// Length of one sloping face from keel to chine, m: `(B/2) / cos β`.
    pub fn face_length(&self) -> f64 {
        0.5 * self.breadth / self.deadrise.cos()
    }

    /// Unit vector along the right face from the keel.
    pub fn right_face_direction(&self) -> DVec2 {
        DVec2::new(self.deadrise.cos(), self.deadrise.sin())
    }

    /// Cross-section area below a height `depth` above the keel, m²
    /// (`depth² / tan β` while `depth` is below the top).
    pub fn area_below(&self, depth: f64) -> f64 {
        let d = depth.clamp(0.0, self.height());
        d * d / self.deadrise.tan()
    }

    /// Particles on the lattice of spacing `l0` (m) filling the wedge to a
    /// depth of `1 + interior_layers` spacings from its faces: lattice points
    /// `(i l0, (j + ½) l0)` inside the triangle; those closer than `l0` to a
    /// face are surface particles, the next `interior_layers` spacings are
    /// interior (number density only). The lattice is symmetric about the
    /// keel line, so the keel has one particle, no gap and no overlap.
    pub fn particles(&self, l0: f64, interior_layers: usize) -> BodyShape {
        let (sin_b, cos_b) = self.deadrise.sin_cos();
        let height = self.height();
        let half = 0.5 * self.breadth;
        let thickness = (1 + interior_layers) as f64 * l0;
        let right_normal = DVec2::new(sin_b, -cos_b);
        let left_normal = DVec2::new(-sin_b, -cos_b);
        let top_normal = DVec2::Y;
        let mut shape = BodyShape {
            outline: vec![
                DVec2::ZERO,
                DVec2::new(half, height),
                DVec2::new(-half, height),
            ],
            ..BodyShape::default()
        };
        let mut face_of = Vec::new();
        let columns = (half / l0).ceil() as i64 + 1;
        let rows = (height / l0).ceil() as i64 + 1;
        for j in 0..rows {
            for i in -columns..=columns {
                let p = DVec2::new(i as f64 * l0, (j as f64 + 0.5) * l0);
                let to_right = p.y * cos_b - p.x * sin_b;
                let to_left = p.y * cos_b + p.x * sin_b;
                let to_top = height - p.y;
                let depth = to_right.min(to_left).min(to_top);
                if depth <= 0.0 || depth >= thickness {
                    continue;
                }
                shape.offsets.push(p);
                if depth < l0 {
                    let face = if depth == to_top {
                        2
                    } else if to_right <= to_left {
                        0
                    } else {
                        1
                    };
                    face_of.push(Some(face));
                    shape.kinds.push(ParticleKind::BodySurface);
                    shape
                        .normals
                        .push([right_normal, left_normal, top_normal][face]);
                } else {
                    face_of.push(None);
                    shape.kinds.push(ParticleKind::BodyInterior);
                    shape.normals.push(DVec2::ZERO);
                }
            }
        }
        let lengths = [self.face_length(), self.face_length(), self.breadth];
        let mut counts = [0usize; 3];
        for f in face_of.iter().flatten() {
            counts[*f] += 1;
        }
        shape.face_lengths = face_of
            .iter()
            .map(|f| f.map_or(0.0, |f| lengths[f] / counts[f].max(1) as f64))
            .collect();
        shape
    }
}

/// A rigid body in the scene: its particles are the contiguous range
/// `first_particle..first_particle + shape.offsets.len()` of the particle arrays.
#[derive(Clone, Debug)]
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
    /// `F = Σ_k P_k s_k (-n_k)` over the surface particles `k`, with `s_k` the
    /// face length the particle stands for and `n_k` the face's outward normal.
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

    /// A point on the right face at `distance` (m) along it from the keel, world frame.
    pub fn right_face_point(&self, distance: f64) -> DVec2 {
        self.keel + self.wedge.right_face_direction() * distance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wedge_particles_have_no_duplicates_and_a_single_keel() {
        for deg in [5.0f64, 30.0, 45.0, 60.0, 85.0] {
            let w = Wedge {
                deadrise: deg.to_radians(),
                breadth: 0.3,
            };
            let shape = w.particles(0.01, 2);
            let mut keys: Vec<(i64, i64)> = shape
                .offsets
                .iter()
                .map(|p| ((p.x / 0.001).round() as i64, (p.y / 0.001).round() as i64))
                .collect();
            let n = keys.len();
            keys.sort_unstable();
            keys.dedup();
            assert_eq!(keys.len(), n, "{deg}°: overlapping particles");
            let lowest: Vec<_> = shape.offsets.iter().filter(|p| p.y < 0.01).collect();
            assert!(
                lowest.iter().any(|p| p.x == 0.0),
                "{deg}°: keel particle missing"
            );
            assert!(shape.kinds.contains(&ParticleKind::BodySurface));
        }
    }

    #[test]
    fn face_lengths_sum_to_the_perimeter() {
        let w = Wedge {
            deadrise: 30f64.to_radians(),
            breadth: 0.4,
        };
        let shape = w.particles(0.01, 2);
        let total: f64 = shape.face_lengths.iter().sum();
        let perimeter = 2.0 * w.face_length() + w.breadth;
        assert!((total - perimeter).abs() < 1e-9);
    }
}
