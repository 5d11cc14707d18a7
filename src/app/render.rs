//! Particle drawing: every particle of the scene in one dynamic [`Mesh`]
//! (a small hexagon per particle, vertex colours), rewritten from the latest
//! [`Frame`] the solver thread published (when a new one came or the colours
//! changed), so the whole scene is one draw call. Also the view:
//! fit to the tank, zoom with the wheel, pan by dragging.
//!
//! Thin glue: colours and geometry only, no physics.

use bevy::asset::RenderAssetUsages;
use bevy::camera::visibility::NoFrustumCulling;
use bevy::input::mouse::{AccumulatedMouseScroll, MouseScrollUnit};
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::window::{PrimaryWindow, WindowResized};
use bevy_egui::input::EguiWantsInput;

use super::worker::Frame;
use super::{SceneRebuilt, SimRun};
use crate::mps::{ParticleKind, PressureCondition};

/// What the fluid particles are coloured by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColourField {
    /// Pressure, Pa.
    #[default]
    Pressure,
    /// Speed |u|, m/s.
    Speed,
    /// Particle number density over its lattice value, n/n0.
    NumberDensity,
    /// Free-surface flag of the last pressure solve.
    FreeSurface,
}

impl ColourField {
    /// Every field, in panel order.
    pub const ALL: [ColourField; 4] = [
        ColourField::Pressure,
        ColourField::Speed,
        ColourField::NumberDensity,
        ColourField::FreeSurface,
    ];

    /// Name shown in the panel.
    pub fn label(self) -> &'static str {
        match self {
            ColourField::Pressure => "Pressure",
            ColourField::Speed => "Velocity magnitude",
            ColourField::NumberDensity => "Number density n/n0",
            ColourField::FreeSurface => "Free-surface flag",
        }
    }

    /// Unit shown on the colour bar.
    pub fn unit(self) -> &'static str {
        match self {
            ColourField::Pressure => "Pa",
            ColourField::Speed => "m/s",
            ColourField::NumberDensity => "-",
            ColourField::FreeSurface => "",
        }
    }

    /// The value of particle `i`.
    fn value(self, frame: &Frame, i: usize) -> f64 {
        let p = &frame.particles;
        match self {
            ColourField::Pressure => p.pressure[i],
            ColourField::Speed => p.velocity[i].length(),
            ColourField::NumberDensity => {
                let n0 = frame.n0;
                if n0 > 0.0 {
                    p.number_density[i] / n0
                } else {
                    0.0
                }
            }
            ColourField::FreeSurface => {
                if p.condition[i] == PressureCondition::FreeSurface {
                    1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// How the particles are coloured; the panel edits it, the renderer fills
/// in the range it used.
#[derive(Resource, Clone, Debug)]
pub struct ColourSettings {
    /// The field.
    pub field: ColourField,
    /// Automatic range (2nd to 98th percentile of the fluid values).
    pub auto_range: bool,
    /// Fixed range, used when `auto_range` is off.
    pub fixed_min: f64,
    /// Fixed range, used when `auto_range` is off.
    pub fixed_max: f64,
    /// The range used for the last frame (shown on the colour bar).
    pub shown_range: (f64, f64),
}

impl Default for ColourSettings {
    fn default() -> Self {
        Self {
            field: ColourField::Pressure,
            auto_range: true,
            fixed_min: 0.0,
            fixed_max: 5000.0,
            shown_range: (0.0, 1.0),
        }
    }
}

/// Layout shared between the panel and the scene.
#[derive(Resource, Clone, Debug, Default)]
pub struct SceneView {
    /// Width of the side panel, logical pixels (0 until the panel is drawn).
    pub panel_width: f32,
    /// Fit the view to the tank at the next frame where the panel is known.
    pub fit_requested: bool,
    /// The pointer is over the panel (or another egui area) this frame.
    pub pointer_over_ui: bool,
    /// Particles drawn in the last frame.
    pub drawn_particles: usize,
}

/// The mesh holding every particle.
#[derive(Resource)]
struct ParticleMesh {
    handle: Handle<Mesh>,
    indexed_particles: usize,
    indexed_outline: usize,
}

/// Marks the scene camera.
#[derive(Component)]
pub struct SceneCamera;

/// Drawing and view plugin (needs `MpsPlugin`, `EguiPlugin` and a window).
pub struct RenderPlugin;

impl Plugin for RenderPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<ColourSettings>()
            .insert_resource(SceneView {
                fit_requested: true,
                ..default()
            })
            .insert_resource(ClearColor(BACKGROUND))
            .add_systems(Startup, setup_scene)
            .add_systems(
                Update,
                (request_fit, fit_view, pan_zoom, update_particle_mesh)
                    .chain()
                    .after(super::SimSet::Step),
            )
            .add_systems(Update, choose_msaa);
    }
}

/// Multisampling on a GPU; off on a software renderer (Mesa's lavapipe
/// under Xvfb), where 4× MSAA costs about half the frame rate.
fn choose_msaa(
    mut commands: Commands,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    camera: Single<Entity, With<SceneCamera>>,
    mut done: Local<bool>,
) {
    let Some(adapter) = adapter else {
        return;
    };
    if *done {
        return;
    }
    *done = true;
    // wgpu's `DeviceType::Cpu`; the type itself is not re-exported by Bevy.
    if format!("{:?}", adapter.device_type) == "Cpu" {
        info!("software renderer ({}): MSAA off", adapter.name);
        commands.entity(*camera).insert(Msaa::Off);
    }
}

/// Scene background (sRGB).
pub const BACKGROUND: Color = Color::srgb(0.13, 0.14, 0.17);

/// Vertices of one particle's hexagon (centre plus six corners).
const HEX_VERTICES: usize = 7;

/// Viridis, sampled at nine points (sRGB, 0..255).
const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 45, 123],
    [59, 82, 139],
    [44, 114, 142],
    [33, 145, 140],
    [40, 174, 128],
    [94, 201, 98],
    [173, 220, 48],
    [253, 231, 37],
];

/// Viridis at `t` in 0..1 (clamped), sRGB components 0..1.
pub fn viridis(t: f64) -> [f32; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let k = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = (x - k as f64) as f32;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    std::array::from_fn(|c| (a[c] as f32 + f * (b[c] as f32 - a[c] as f32)) / 255.0)
}

fn linear(srgb: [f32; 3]) -> [f32; 4] {
    Color::srgb(srgb[0], srgb[1], srgb[2])
        .to_linear()
        .to_f32_array()
}

fn kind_colour(kind: ParticleKind) -> [f32; 3] {
    match kind {
        ParticleKind::Wall => [0.62, 0.63, 0.66],
        ParticleKind::DummyWall => [0.40, 0.41, 0.44],
        ParticleKind::BodySurface => [0.96, 0.55, 0.16],
        ParticleKind::BodyInterior => [0.62, 0.36, 0.16],
        ParticleKind::Fluid => [0.5, 0.5, 0.5],
    }
}

/// The colour range of the fluid values: the 2nd and 98th percentiles
/// (robust against a few splashed particles), widened if flat.
pub fn robust_range(values: &mut [f64]) -> (f64, f64) {
    let mut finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() {
        return (0.0, 1.0);
    }
    let n = finite.len();
    let lo_k = (n as f64 * 0.02) as usize;
    let hi_k = ((n as f64 * 0.98) as usize).min(n - 1);
    let lo = *finite.select_nth_unstable_by(lo_k, f64::total_cmp).1;
    let hi = *finite.select_nth_unstable_by(hi_k, f64::total_cmp).1;
    if hi - lo > 1e-12 * hi.abs().max(1.0) {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    }
}

fn setup_scene(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    commands.spawn((Camera2d, SceneCamera));
    let mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, Vec::<[f32; 3]>::new())
    .with_inserted_attribute(Mesh::ATTRIBUTE_COLOR, Vec::<[f32; 4]>::new())
    .with_inserted_indices(Indices::U32(Vec::new()));
    let handle = meshes.add(mesh);
    commands.spawn((
        Mesh2d(handle.clone()),
        // White: the vertex colours are the colours.
        MeshMaterial2d(materials.add(ColorMaterial::from_color(Color::WHITE))),
        Transform::default(),
        // The mesh changes every frame; its bounds would go stale.
        NoFrustumCulling,
    ));
    commands.insert_resource(ParticleMesh {
        handle,
        indexed_particles: usize::MAX,
        indexed_outline: usize::MAX,
    });
}

fn request_fit(
    mut rebuilt: MessageReader<SceneRebuilt>,
    mut resized: MessageReader<WindowResized>,
    mut view: ResMut<SceneView>,
) {
    if rebuilt.read().count() > 0 || resized.read().count() > 0 {
        view.fit_requested = true;
    }
}

/// Bounds of everything in the scene (tank walls and wedge), m.
fn scene_bounds(frame: &Frame) -> (Vec2, Vec2) {
    let mut lo = Vec2::splat(f32::INFINITY);
    let mut hi = Vec2::splat(f32::NEG_INFINITY);
    for p in &frame.particles.position {
        let p = p.as_vec2();
        lo = lo.min(p);
        hi = hi.max(p);
    }
    if let Some(body) = &frame.body {
        for c in &body.shape.outline {
            let p = (body.keel + *c).as_vec2();
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (Vec2::ZERO, Vec2::ONE);
    }
    (lo, hi)
}

/// Height kept free at the bottom of the scene for the colour bar, logical px.
pub const COLOUR_BAR_HEIGHT: f32 = 70.0;

fn fit_view(
    mut view: ResMut<SceneView>,
    run: Res<SimRun>,
    window: Single<&Window, With<PrimaryWindow>>,
    camera: Single<(&mut Transform, &mut Projection), With<SceneCamera>>,
) {
    if !view.fit_requested || view.panel_width <= 0.0 {
        return;
    }
    view.fit_requested = false;
    let (mut transform, mut projection) = camera.into_inner();
    let (lo, hi) = scene_bounds(run.frame());
    let size = (hi - lo).max(Vec2::splat(1e-3));
    let centre = 0.5 * (lo + hi);
    let area_w = (window.width() - view.panel_width).max(100.0);
    let area_h = (window.height() - COLOUR_BAR_HEIGHT).max(100.0);
    // World metres per logical pixel, with a margin.
    let scale = 1.08 * (size.x / area_w).max(size.y / area_h);
    if let Projection::Orthographic(ortho) = &mut *projection {
        ortho.scale = scale;
    }
    // Centre the scene in the area right of the panel, above the bar.
    transform.translation.x = centre.x - 0.5 * view.panel_width * scale;
    transform.translation.y = centre.y - 0.5 * COLOUR_BAR_HEIGHT * scale;
}

fn pan_zoom(
    mut view: ResMut<SceneView>,
    egui_input: Res<EguiWantsInput>,
    scroll: Res<AccumulatedMouseScroll>,
    buttons: Res<ButtonInput<MouseButton>>,
    window: Single<&Window, With<PrimaryWindow>>,
    camera: Single<(&mut Transform, &mut Projection), With<SceneCamera>>,
    mut drag: Local<Option<Vec2>>,
) {
    let cursor = window.cursor_position();
    let over_panel = cursor.is_some_and(|c| c.x <= view.panel_width);
    view.pointer_over_ui = over_panel || egui_input.wants_pointer_input();
    let (mut transform, mut projection) = camera.into_inner();
    let Projection::Orthographic(ortho) = &mut *projection else {
        return;
    };
    // Drag: starts only outside the panel, follows the cursor.
    if buttons.just_pressed(MouseButton::Left) {
        *drag = if view.pointer_over_ui { None } else { cursor };
    }
    if !buttons.pressed(MouseButton::Left) {
        *drag = None;
    }
    if let (Some(last), Some(now)) = (*drag, cursor) {
        let d = now - last;
        // Window y grows downwards, world y upwards.
        transform.translation.x -= d.x * ortho.scale;
        transform.translation.y += d.y * ortho.scale;
        *drag = Some(now);
    }
    // Wheel: zoom about the cursor.
    if scroll.delta.y != 0.0
        && !view.pointer_over_ui
        && let Some(c) = cursor
    {
        // About 10 % per wheel notch; touchpads report pixels.
        let notches = match scroll.unit {
            MouseScrollUnit::Line => scroll.delta.y,
            MouseScrollUnit::Pixel => scroll.delta.y / 50.0,
        };
        let factor = 0.9f32.powf(notches.clamp(-10.0, 10.0));
        let half = Vec2::new(window.width(), window.height()) * 0.5;
        let offset = Vec2::new(c.x - half.x, half.y - c.y);
        let world = transform.translation.truncate() + offset * ortho.scale;
        ortho.scale = (ortho.scale * factor).clamp(1e-6, 1.0);
        let new = world - offset * ortho.scale;
        transform.translation.x = new.x;
        transform.translation.y = new.y;
    }
}

fn push_hexagon(
    positions: &mut Vec<[f32; 3]>,
    colours: &mut Vec<[f32; 4]>,
    centre: Vec2,
    radius: f32,
    z: f32,
    colour: [f32; 4],
) {
    positions.push([centre.x, centre.y, z]);
    for k in 0..6 {
        let a = std::f32::consts::FRAC_PI_3 * k as f32 + std::f32::consts::FRAC_PI_6;
        positions.push([centre.x + radius * a.cos(), centre.y + radius * a.sin(), z]);
    }
    colours.extend(std::iter::repeat_n(colour, HEX_VERTICES));
}

fn push_segment(
    positions: &mut Vec<[f32; 3]>,
    colours: &mut Vec<[f32; 4]>,
    a: Vec2,
    b: Vec2,
    width: f32,
    colour: [f32; 4],
) {
    let dir = (b - a).normalize_or_zero();
    let n = Vec2::new(-dir.y, dir.x) * 0.5 * width;
    // Extend past the corners so segments join without notches.
    let (a, b) = (a - dir * 0.5 * width, b + dir * 0.5 * width);
    for p in [a - n, a + n, b + n, b - n] {
        positions.push([p.x, p.y, 0.5]);
    }
    colours.extend(std::iter::repeat_n(colour, 4));
}

/// The particle mesh's contents for one frame.
#[derive(Clone, Debug, Default)]
pub struct ParticleVertices {
    /// Vertex positions, m (z orders body over fluid).
    pub positions: Vec<[f32; 3]>,
    /// Linear RGBA vertex colours.
    pub colours: Vec<[f32; 4]>,
    /// Triangle indices.
    pub indices: Vec<u32>,
    /// The colour range used (field units).
    pub range: (f64, f64),
    /// Particles drawn.
    pub particles: usize,
    /// Outline segments drawn.
    pub outline_segments: usize,
}

/// Builds every particle's hexagon (and the wedge outline) for `settings`.
pub fn particle_vertices(frame: &Frame, settings: &ColourSettings) -> ParticleVertices {
    let p = &frame.particles;
    let n = p.len();
    let field = settings.field;
    // Colour range from the fluid values.
    let range = if field == ColourField::FreeSurface {
        (0.0, 1.0)
    } else if settings.auto_range {
        let mut values: Vec<f64> = (0..n)
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| field.value(frame, i))
            .collect();
        robust_range(&mut values)
    } else if settings.fixed_max > settings.fixed_min {
        (settings.fixed_min, settings.fixed_max)
    } else {
        (settings.fixed_min, settings.fixed_min + 1.0)
    };
    let span = range.1 - range.0;

    // Circumradius 0.6 l0: neighbours on the lattice overlap a little, no gaps.
    let radius = 0.6 * frame.l0 as f32;
    let outline: Vec<Vec2> = frame
        .body
        .as_ref()
        .map(|b| {
            b.shape
                .outline
                .iter()
                .map(|c| (b.keel + *c).as_vec2())
                .collect()
        })
        .unwrap_or_default();
    let mut positions = Vec::with_capacity(n * HEX_VERTICES + outline.len() * 4);
    let mut colours = Vec::with_capacity(positions.capacity());
    for i in 0..n {
        let kind = p.kind[i];
        let colour = if kind == ParticleKind::Fluid {
            let t = match field {
                ColourField::FreeSurface => {
                    if field.value(frame, i) > 0.5 {
                        1.0
                    } else {
                        0.25
                    }
                }
                _ => (field.value(frame, i) - range.0) / span,
            };
            viridis(t)
        } else {
            kind_colour(kind)
        };
        let z = if kind.is_body() { 0.2 } else { 0.0 };
        push_hexagon(
            &mut positions,
            &mut colours,
            p.position[i].as_vec2(),
            radius,
            z,
            linear(colour),
        );
    }
    let line_colour = linear([0.10, 0.05, 0.02]);
    for k in 0..outline.len() {
        let (a, b) = (outline[k], outline[(k + 1) % outline.len()]);
        push_segment(
            &mut positions,
            &mut colours,
            a,
            b,
            0.35 * frame.l0 as f32,
            line_colour,
        );
    }
    ParticleVertices {
        positions,
        colours,
        indices: triangle_indices(n, outline.len()),
        range,
        particles: n,
        outline_segments: outline.len(),
    }
}

/// Indices of `particles` hexagons followed by `segments` outline quads.
fn triangle_indices(particles: usize, segments: usize) -> Vec<u32> {
    let mut indices = Vec::with_capacity(particles * 18 + segments * 6);
    for i in 0..particles as u32 {
        let c = i * HEX_VERTICES as u32;
        for k in 0..6u32 {
            indices.extend([c, c + 1 + k, c + 1 + (k + 1) % 6]);
        }
    }
    let base = (particles * HEX_VERTICES) as u32;
    for s in 0..segments as u32 {
        let v = base + 4 * s;
        indices.extend([v, v + 1, v + 2, v, v + 2, v + 3]);
    }
    indices
}

/// What the particle mesh shows: the frame's serial (new after every step
/// and rebuild) and the colour settings.
type MeshKey = (u64, ColourField, bool, f64, f64);

fn update_particle_mesh(
    run: Res<SimRun>,
    mut settings: ResMut<ColourSettings>,
    mut view: ResMut<SceneView>,
    mut particle_mesh: ResMut<ParticleMesh>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut drawn: Local<Option<MeshKey>>,
) {
    // Paused, or between two steps: the mesh already shows this frame.
    let frame = run.frame();
    let key = (
        frame.serial,
        settings.field,
        settings.auto_range,
        settings.fixed_min,
        settings.fixed_max,
    );
    if *drawn == Some(key) {
        return;
    }
    *drawn = Some(key);
    let v = particle_vertices(frame, &settings);
    settings.shown_range = v.range;
    view.drawn_particles = v.particles;
    let needs_indices = particle_mesh.indexed_particles != v.particles
        || particle_mesh.indexed_outline != v.outline_segments;
    let Some(mut mesh) = meshes.get_mut(&particle_mesh.handle) else {
        return;
    };
    mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, v.positions);
    mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, v.colours);
    // Indices only change with the particle count (a rebuild).
    if needs_indices {
        mesh.insert_indices(Indices::U32(v.indices));
        particle_mesh.indexed_particles = v.particles;
        particle_mesh.indexed_outline = v.outline_segments;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viridis_ends_and_clamps() {
        assert_eq!(viridis(0.0), viridis(-3.0));
        assert_eq!(viridis(1.0), viridis(7.0));
        assert!(viridis(1.0)[0] > 0.9 && viridis(0.0)[2] > 0.3);
        assert_eq!(viridis(f64::NAN), viridis(0.0));
    }

    #[test]
    fn one_mesh_holds_every_particle_and_the_outline() {
        let case = crate::case::CaseFile::parse(
            crate::case::DEFAULT_CASE,
            "default",
            &["solver.l0=0.02".into()],
        )
        .expect("valid");
        let run = crate::run::Run::new(case, "default").expect("builds");
        let frame = Frame::of(&run);
        let sim = run.sim();
        let n = sim.particles().len();
        let v = particle_vertices(&frame, &ColourSettings::default());
        assert_eq!(v.particles, n);
        // The hull's five corners: keel, chines, deck corners.
        assert_eq!(v.outline_segments, 5);
        assert_eq!(v.positions.len(), n * HEX_VERTICES + 5 * 4);
        assert_eq!(v.colours.len(), v.positions.len());
        assert_eq!(v.indices.len(), n * 18 + 5 * 6);
        assert!(v.indices.iter().all(|&i| (i as usize) < v.positions.len()));
        // Walls are grey (equal channels), the wedge is orange (red > blue).
        let p = sim.particles();
        let first = |kind| p.kind.iter().position(|k| *k == kind).expect("present");
        let wall = v.colours[first(ParticleKind::Wall) * HEX_VERTICES];
        assert!((wall[0] - wall[2]).abs() < 0.1, "{wall:?}");
        let body = v.colours[first(ParticleKind::BodySurface) * HEX_VERTICES];
        assert!(body[0] > 2.0 * body[2]);
        let fixed = ColourSettings {
            auto_range: false,
            fixed_min: 10.0,
            fixed_max: 20.0,
            ..ColourSettings::default()
        };
        assert_eq!(particle_vertices(&frame, &fixed).range, (10.0, 20.0));
    }

    #[test]
    fn robust_range_ignores_outliers() {
        let mut v: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        v.push(1e9);
        let (lo, hi) = robust_range(&mut v);
        assert!((19.0..=21.0).contains(&lo), "{lo}");
        assert!((979.0..=981.0).contains(&hi), "{hi}");
        assert_eq!(robust_range(&mut []), (0.0, 1.0));
        let (lo, hi) = robust_range(&mut [3.0, 3.0]);
        assert!(hi > lo);
    }
}
