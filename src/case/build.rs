//! Particle generation: tank, fluid blocks and wedge on the `l0` lattice.

use glam::DVec2;

use super::{CaseError, CaseFile, InitialPressure, MotionType, ProbeType};
use crate::mps::probes::{Probe, ProbeKind};
use crate::mps::{
    Aabb, BodyMotion, FluidProperties, LatticeConstants, ParticleKind, Particles,
    PressureCondition, RigidBody, SimulationSetup, Wedge,
};

/// A case turned into particles and probes, ready to simulate.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The validated case it came from.
    pub case: CaseFile,
    /// Everything `Simulation::new` takes.
    pub setup: SimulationSetup,
    /// Probes in column order.
    pub probes: Vec<Probe>,
    /// Still-water level the wedge's drop height is measured from, m.
    pub water_level: f64,
}

/// Number of lattice cells of size `l0` in `length`, rounded.
fn cells(length: f64, l0: f64) -> i64 {
    (length / l0).round() as i64
}

/// Generates the scene of a validated case.
pub fn build_scene(case: &CaseFile, file: &str) -> Result<Scene, CaseError> {
    let s = &case.solver;
    let l0 = s.l0;
    let tank = &case.tank;
    let nx = cells(tank.width, l0);
    let ny = cells(tank.height, l0);
    let width = nx as f64 * l0;
    let height = ny as f64 * l0;
    let layers = (tank.wall_layers + tank.dummy_layers) as i64;
    let mut particles = Particles::default();

    // Fluid blocks, minus what the wedge occupies.
    let water_level = case
        .fluid_blocks
        .iter()
        .map(|b| b.y_max)
        .fold(0.0, f64::max);
    let wedge = case.wedge.as_ref().map(|w| {
        let geometry = Wedge::new(
            w.deadrise_deg.to_radians(),
            w.breadth,
            l0,
            w.interior_layers,
        );
        let keel = DVec2::new(w.keel_x, water_level + w.drop_height);
        (w, geometry, keel)
    });
    let mut occupied = vec![false; ((nx + 1) * (ny + 1)) as usize];
    for b in &case.fluid_blocks {
        let i0 = cells(b.x_min, l0);
        let i1 = cells(b.x_max, l0).min(nx);
        let j0 = cells(b.y_min, l0);
        let j1 = cells(b.y_max, l0).min(ny);
        for j in j0..j1 {
            for i in i0..i1 {
                let slot = (j * (nx + 1) + i) as usize;
                if occupied[slot] {
                    continue;
                }
                let p = DVec2::new((i as f64 + 0.5) * l0, (j as f64 + 0.5) * l0);
                if let Some((_, geometry, keel)) = &wedge
                    && depth_inside_wedge(geometry, p - *keel) > -0.5 * l0
                {
                    continue;
                }
                occupied[slot] = true;
                particles.push(ParticleKind::Fluid, p);
            }
        }
    }
    if particles.is_empty() {
        return Err(CaseError::Geometry {
            file: file.into(),
            key: "fluid_block".into(),
            message: format!("the blocks hold no particle at l0 = {l0} m"),
        });
    }

    // Tank: bottom, left and right walls; layer 0..wall_layers is wall, the rest dummy.
    let kind_of_layer = |layer: i64| {
        if layer < tank.wall_layers as i64 {
            ParticleKind::Wall
        } else {
            ParticleKind::DummyWall
        }
    };
    for k in 0..layers {
        for i in -layers..nx + layers {
            let horizontal = if i < 0 {
                -1 - i
            } else if i >= nx {
                i - nx
            } else {
                -1
            };
            let layer = k.max(horizontal);
            let p = DVec2::new((i as f64 + 0.5) * l0, -(k as f64 + 0.5) * l0);
            particles.push(kind_of_layer(layer), p);
        }
    }
    for k in 0..layers {
        for j in 0..ny {
            let y = (j as f64 + 0.5) * l0;
            particles.push(kind_of_layer(k), DVec2::new(-(k as f64 + 0.5) * l0, y));
            particles.push(
                kind_of_layer(k),
                DVec2::new(width + (k as f64 + 0.5) * l0, y),
            );
        }
    }

    if case.fluid.initial_pressure == InitialPressure::Hydrostatic {
        start_hydrostatic(
            &mut particles,
            l0,
            width,
            case.fluid.density * case.fluid.gravity,
            case.fluid.gravity,
            s.sound_speed,
            s.radius_number_density * l0,
        );
    }

    // The wedge.
    let mut top = height;
    let body = wedge.map(|(w, geometry, keel)| {
        let shape = geometry.particles(l0, w.interior_layers);
        let first_particle = particles.len();
        for (offset, kind) in shape.offsets.iter().zip(&shape.kinds) {
            particles.push(*kind, keel + *offset);
        }
        top = top.max(keel.y + geometry.total_height());
        let g = case.fluid.gravity;
        let (motion, velocity) = match w.motion {
            MotionType::FreeFall => {
                let speed = w.impact_velocity.map_or(0.0, |vi| {
                    (vi * vi - 2.0 * g * w.drop_height.max(0.0)).max(0.0).sqrt()
                });
                (
                    BodyMotion::FreeFall {
                        mass_per_metre: w.mass_per_metre.unwrap_or(1.0),
                    },
                    -speed,
                )
            }
            MotionType::ConstantVelocity => {
                (BodyMotion::ConstantVelocity, -w.velocity.unwrap_or(0.0))
            }
            MotionType::Fixed => (BodyMotion::Fixed, 0.0),
        };
        RigidBody {
            wedge: geometry,
            motion,
            shape,
            first_particle,
            keel,
            velocity,
            acceleration: 0.0,
            fluid_force: DVec2::ZERO,
        }
    });

    let margin = (layers + 1) as f64 * l0;
    let domain = Aabb {
        min: DVec2::new(-margin, -margin),
        max: DVec2::new(width + margin, top + height.max(top)),
    };

    let mut probes: Vec<Probe> = case
        .probes
        .iter()
        .map(|p| Probe {
            name: p.name.clone(),
            kind: match p.kind {
                ProbeType::Pressure => {
                    let [x, y] = p.position.unwrap_or_default();
                    ProbeKind::Pressure {
                        position: DVec2::new(x, y),
                    }
                }
                ProbeType::SurgeFront => ProbeKind::SurgeFront { wall_x: 0.0 },
                ProbeType::WaterHeight => ProbeKind::WaterHeight {
                    x: p.x.unwrap_or_default(),
                    floor_y: 0.0,
                },
                ProbeType::HydrostaticDeviation => ProbeKind::HydrostaticDeviation {
                    level: water_level,
                    density: case.fluid.density,
                    gravity: case.fluid.gravity,
                },
            },
        })
        .collect();
    if let Some(w) = &case.wedge {
        for (i, d) in w.probe_distances.iter().enumerate() {
            probes.push(Probe {
                name: format!("P{}", i + 1),
                kind: ProbeKind::BodyPressure { distance: *d },
            });
        }
        probes.push(Probe {
            name: "wedge".into(),
            kind: ProbeKind::BodyMotion,
        });
        probes.push(Probe {
            name: "wetted_half_width".into(),
            kind: ProbeKind::WettedHalfWidth,
        });
    }

    let settings = *s;
    let fluid = FluidProperties {
        density: case.fluid.density,
        kinematic_viscosity: case.fluid.kinematic_viscosity,
        gravity: DVec2::new(0.0, -case.fluid.gravity),
    };
    Ok(Scene {
        case: case.clone(),
        setup: SimulationSetup {
            fluid,
            settings,
            particles,
            body,
            domain,
        },
        probes,
        water_level,
    })
}

/// Starts the fluid of a freshly built tank in still-water equilibrium
/// (`[fluid] initial_pressure = "hydrostatic"`).
///
/// Each lattice column of fluid (particles sharing an `x`) from its lowest
/// particle's bottom `y_b` to its highest one's top `y_b + H` is given, at
/// the height `z` above `y_b` it was generated at, the weight of the water
/// above it, `P = ρg (H - z)`, and is squeezed to the compression that
/// pressure has under the equation of state the solver uses, so that the
/// density part of the pressure source (target `n0 (1 + P/(ρc²))`,
/// `pressure_equation::compressibility`) finds it at rest: the strain at
/// `z` is `ε = g (H - z)/(c² S)`, with `S` the lattice number density's
/// response to a vertical squeeze ([`LatticeConstants::squeeze_sensitivity`]), so
/// the particle moves to `y_b + z - g (H z - z²/2)/(c² S)`. Particles keep
/// the pressure of where they were generated: the mass above them is
/// unchanged. With water's sound speed the squeeze is about a micrometre
/// for a metre of water.
///
/// Wall particles in the pressure equation take `ρg` times their depth
/// below the top of the fluid column at their `x` (floor walls) or of the
/// column next to them (side walls, `x` outside `0..width`); 0 above it,
/// and 0 where that column is dry. A column's top is its own highest particle, so
/// fluid under a body that starts in the water gets the depth below the
/// hull, not below the open surface.
fn start_hydrostatic(
    particles: &mut Particles,
    l0: f64,
    width: f64,
    weight_density: f64,
    gravity: f64,
    sound_speed: f64,
    number_density_radius: f64,
) {
    use std::collections::BTreeMap;
    let column = |x: f64| (x / l0).floor() as i64;
    // Column -> (bottom, top) of its fluid, m.
    let mut columns: BTreeMap<i64, (f64, f64)> = BTreeMap::new();
    for (kind, p) in particles.kind.iter().zip(&particles.position) {
        if *kind == ParticleKind::Fluid {
            let e = columns
                .entry(column(p.x))
                .or_insert((f64::INFINITY, f64::NEG_INFINITY));
            e.0 = e.0.min(p.y - 0.5 * l0);
            e.1 = e.1.max(p.y + 0.5 * l0);
        }
    }
    let squeeze = if sound_speed > 0.0 {
        gravity
            / (sound_speed
                * sound_speed
                * LatticeConstants::for_lattice(l0, number_density_radius).squeeze_sensitivity)
    } else {
        0.0
    };
    // The water level a wall particle at `x` sees, m (None: dry): a side
    // wall's (x outside the tank) is that of the column next to it.
    let level_at = |x: f64| {
        let c = if x < 0.0 {
            column(0.5 * l0)
        } else if x > width {
            column(width - 0.5 * l0)
        } else {
            column(x)
        };
        columns.get(&c).map(|e| e.1)
    };
    for i in 0..particles.len() {
        let p = particles.position[i];
        let pressure = match particles.kind[i] {
            ParticleKind::Fluid => {
                let (bottom, top) = columns[&column(p.x)];
                let (depth, z) = (top - bottom, p.y - bottom);
                particles.position[i].y = bottom + z - squeeze * (depth * z - 0.5 * z * z);
                weight_density * (depth - z)
            }
            ParticleKind::Wall => {
                level_at(p.x).map_or(0.0, |level| weight_density * (level - p.y).max(0.0))
            }
            _ => continue,
        };
        particles.pressure[i] = pressure;
        particles.solved_pressure[i] = pressure;
        if pressure > 0.0 {
            // So that probes read the start (the first step re-detects).
            particles.condition[i] = PressureCondition::Interior;
        }
    }
}

/// Signed distance of a body-frame point (m) inside the wedge's hull, m
/// (positive inside, negative outside; exact near the faces): the V-bottom,
/// the vertical sides and the deck ([`Wedge::depths`]).
fn depth_inside_wedge(wedge: &Wedge, p: DVec2) -> f64 {
    wedge.depths(p).into_iter().fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::{
        CellGrid, KernelConstants, NeighbourList,
        operators::{Segments, number_density},
    };

    /// Every fluid particle away from the free surface, the ones next to the
    /// walls and in the corners included, has the full lattice number density
    /// at the Laplacian radius: the wall and dummy layers leave no hole in
    /// any neighbourhood (METHOD.md: check it with a test, not by counting).
    #[test]
    fn wall_layers_complete_every_neighbourhood_at_the_largest_radius() {
        let text = include_str!("../../cases/hydrostatic.toml");
        let case = CaseFile::parse(text, "hydrostatic", &[]).expect("case");
        let scene = build_scene(&case, "hydrostatic").expect("scene");
        let setup = &scene.setup;
        let l0 = setup.settings.l0;
        let constants = KernelConstants::new(l0, 2.1 * l0, 4.0 * l0);
        let radius = constants.laplacian.radius;
        let positions = &setup.particles.position;
        let mut grid = CellGrid::new(setup.domain, radius);
        grid.rebuild(positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list(radius, &mut list);
        let mut n = vec![0.0; positions.len()];
        number_density(positions, &list, radius, Segments::NONE, |_| true, &mut n);
        let depth = case.fluid_blocks[0].y_max;
        let mut checked = 0;
        for (i, kind) in setup.particles.kind.iter().enumerate() {
            if *kind == ParticleKind::Fluid && positions[i].y < depth - radius {
                assert!(
                    (n[i] - constants.laplacian.n0).abs() < 1e-9,
                    "fluid particle at {} has n = {} < n0 = {}",
                    positions[i],
                    n[i],
                    constants.laplacian.n0
                );
                checked += 1;
            }
        }
        assert!(checked > 500);
        // One dummy layer fewer leaves holes next to the walls.
        let thin =
            CaseFile::parse(text, "hydrostatic", &["tank.dummy_layers=1".into()]).expect("case");
        let thin = build_scene(&thin, "thin").expect("scene");
        let positions = &thin.setup.particles.position;
        grid.rebuild(positions);
        grid.neighbour_list(radius, &mut list);
        let mut n = vec![0.0; positions.len()];
        number_density(positions, &list, radius, Segments::NONE, |_| true, &mut n);
        let holes = thin
            .setup
            .particles
            .kind
            .iter()
            .enumerate()
            .filter(|(i, k)| **k == ParticleKind::Fluid && positions[*i].y < depth - radius)
            .filter(|(i, _)| n[*i] < constants.laplacian.n0 - 1e-9)
            .count();
        assert!(holes > 0, "the check must see a missing layer");
    }

    /// The hydrostatic start: every fluid particle carries the weight of
    /// the water above it, and the column is squeezed so that the number
    /// density the pressure source sees is the equation of state's,
    /// `n = n0 (1 + P/(ρc²))`, at every interior particle.
    #[test]
    #[allow(clippy::needless_range_loop)] // one index into four arrays
    fn hydrostatic_start_matches_the_equation_of_state() {
        let text = include_str!("../../cases/hydrostatic.toml");
        let c = 20.0;
        let overrides = [
            "fluid.initial_pressure=\"hydrostatic\"".to_string(),
            format!("solver.sound_speed={c}"),
        ];
        let case = CaseFile::parse(text, "hydrostatic", &overrides).expect("case");
        let zero = CaseFile::parse(text, "hydrostatic", &[]).expect("case");
        let scene = build_scene(&case, "hydrostatic").expect("scene");
        let flat = build_scene(&zero, "hydrostatic").expect("scene");
        let p = &scene.setup.particles;
        let (rho, g) = (case.fluid.density, case.fluid.gravity);
        let depth = case.fluid_blocks[0].y_max;
        let l0 = case.solver.l0;
        let radius = case.solver.radius_number_density * l0;
        let constants = KernelConstants::new(l0, radius, case.solver.radius_laplacian * l0);
        let positions = &p.position;
        let mut grid = CellGrid::new(scene.setup.domain, constants.max_radius());
        grid.rebuild(positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list(constants.max_radius(), &mut list);
        let mut n = vec![0.0; positions.len()];
        number_density(positions, &list, radius, Segments::NONE, |_| true, &mut n);
        let n0 = constants.number_density.n0;
        let mut checked = 0;
        for i in 0..p.len() {
            let generated = flat.setup.particles.position[i];
            if p.kind[i] != ParticleKind::Fluid {
                assert_eq!(p.position[i], generated, "solids stay where they were");
                if p.kind[i] == ParticleKind::Wall {
                    let expected = rho * g * (depth - generated.y).max(0.0);
                    assert!(
                        (p.pressure[i] - expected).abs() < 1e-9,
                        "wall at {generated}"
                    );
                }
                continue;
            }
            assert_eq!(p.position[i].x, generated.x);
            // The weight of the water above the particle where it was generated.
            let expected = rho * g * (depth - generated.y);
            assert!((p.pressure[i] - expected).abs() < 1e-9 * expected.max(1.0));
            assert_eq!(p.solved_pressure[i], p.pressure[i]);
            assert!(p.position[i].y <= generated.y);
            // Interior: away from the floor, the walls and the surface.
            let x = p.position[i].x;
            if generated.y > 3.0 * l0
                && generated.y < depth - 3.0 * l0
                && x > 3.0 * l0
                && x < 0.4 - 3.0 * l0
            {
                let want = p.pressure[i] / (rho * c * c);
                let got = n[i] / n0 - 1.0;
                assert!(
                    (got - want).abs() < 0.03 * want,
                    "at y = {:.3}: n/n0 - 1 = {got:.3e}, the equation of state's {want:.3e}",
                    generated.y
                );
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked} interior particles");
        // The squeeze at the top particle: g (H z - z²/2)/(c² S), 0.8 mm here.
        let top = |s: &Scene| {
            s.setup
                .particles
                .position
                .iter()
                .zip(&s.setup.particles.kind)
                .filter(|(_, k)| **k == ParticleKind::Fluid)
                .map(|(x, _)| x.y)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let sink = top(&flat) - top(&scene);
        let s = constants.number_density.squeeze_sensitivity;
        let z = depth - 0.5 * l0;
        let expected = g / (c * c * s) * (depth * z - 0.5 * z * z);
        assert!((sink - expected).abs() < 1e-12, "{sink} against {expected}");
        assert!(sink > 0.05 * l0);
    }

    /// A dam break's floor is wet under the column only: the walls under
    /// the dry floor and the far wall start at 0, the near wall at the
    /// column's depth.
    #[test]
    fn hydrostatic_start_leaves_a_dry_floor_at_zero() {
        let text = include_str!("../../cases/dam_break.toml");
        let overrides = ["fluid.initial_pressure=\"hydrostatic\"".to_string()];
        let case = CaseFile::parse(text, "dam_break", &overrides).expect("case");
        let scene = build_scene(&case, "dam_break").expect("scene");
        let p = &scene.setup.particles;
        let block = &case.fluid_blocks[0];
        let weight = case.fluid.density * case.fluid.gravity;
        let (mut wet, mut dry) = (0, 0);
        for (i, kind) in p.kind.iter().enumerate() {
            let x = p.position[i];
            // The floor, and the walls below the column's top.
            if *kind != ParticleKind::Wall || x.y > block.y_max {
                continue;
            }
            if x.x < block.x_max {
                assert!((p.pressure[i] - weight * (block.y_max - x.y)).abs() < 1e-6);
                wet += 1;
            } else if x.x > block.x_max + case.solver.l0 {
                assert_eq!(p.pressure[i], 0.0, "dry floor or far wall at {x}");
                dry += 1;
            }
        }
        assert!(
            wet > 5 && dry > 5,
            "{wet} wet and {dry} dry floor particles"
        );
    }
}
