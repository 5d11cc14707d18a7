//! Particle drawing: every particle of the scene drawn into one image at the
//! window's pixel size ([`super::raster`]), shown as one sprite over the
//! scene area, and the wedge outline as a small [`Mesh`]. Both are redrawn
//! from the latest [`Frame`] the solver thread published, and only when a
//! new one came, the colours changed or the view moved. Also the view:
//! fit to the tank, zoom with the wheel, pan by dragging.
//!
//! Thin glue: colours and geometry only, no physics.

use bevy::asset::RenderAssetUsages;
use bevy::camera::visibility::NoFrustumCulling;
use bevy::image::ImageSampler;
use bevy::input::mouse::{AccumulatedMouseScroll, MouseScrollUnit};
use bevy::mesh::{Indices, PrimitiveTopology};
use bevy::prelude::*;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};
use bevy::window::{PrimaryWindow, WindowResized};
use bevy_egui::input::EguiWantsInput;

use super::raster;
use super::worker::Frame;
use super::{SceneRebuilt, SimRun};
use crate::mps::{ParticleKind, PressureCondition};

/// What the fluid particles are coloured by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ColourField {
    /// Pressure, Pa.
    #[default]
    Pressure,
    /// Pressure less the still water's `ρ g (h0 - y)`, Pa: what the motion
    /// adds (the slamming load under a wedge), without the depth gradient.
    DynamicPressure,
    /// Speed |u|, m/s.
    Speed,
    /// Particle number density over its lattice value, n/n0.
    NumberDensity,
    /// Free-surface flag of the last pressure solve.
    FreeSurface,
}

impl ColourField {
    /// Every field, in panel order.
    pub const ALL: [ColourField; 5] = [
        ColourField::Pressure,
        ColourField::DynamicPressure,
        ColourField::Speed,
        ColourField::NumberDensity,
        ColourField::FreeSurface,
    ];

    /// Name shown in the panel.
    pub fn label(self) -> &'static str {
        match self {
            ColourField::Pressure => "Pressure",
            ColourField::DynamicPressure => "Pressure - ρg(h0 - y)",
            ColourField::Speed => "Velocity magnitude",
            ColourField::NumberDensity => "Number density n/n0",
            ColourField::FreeSurface => "Free-surface flag",
        }
    }

    /// Unit shown on the colour bar.
    pub fn unit(self) -> &'static str {
        match self {
            ColourField::Pressure | ColourField::DynamicPressure => "Pa",
            ColourField::Speed => "m/s",
            ColourField::NumberDensity => "-",
            ColourField::FreeSurface => "",
        }
    }

    /// The value of particle `i`.
    pub(super) fn value(self, frame: &Frame, i: usize) -> f64 {
        let p = &frame.particles;
        match self {
            ColourField::Pressure => p.pressure[i],
            ColourField::DynamicPressure => {
                p.pressure[i] - frame.weight_density * (frame.water_level - p.position[i].y)
            }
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
    /// Particles drawn in the last frame (inside the view).
    pub drawn_particles: usize,
    /// Size of the particle image, pixels.
    pub image_size: (usize, usize),
}

/// The particle image and its sprite, and the wedge outline's mesh.
#[derive(Resource)]
struct SceneDrawing {
    image: Handle<Image>,
    sprite: Entity,
    outline: Handle<Mesh>,
}

/// Marks the scene camera.
#[derive(Component)]
pub struct SceneCamera;

/// Present once the adapter turned out to be a CPU (software) renderer, such
/// as Mesa's lavapipe under Xvfb: the panel then draws its lines without
/// anti-aliasing ([`super::ui`]).
#[derive(Resource, Debug)]
pub struct SoftwareRenderer;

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
                (request_fit, fit_view, pan_zoom, update_scene_drawing)
                    .chain()
                    .after(super::SimSet::Step),
            )
            .add_systems(Update, choose_msaa);
    }
}

/// Multisampling and vsync on a GPU; both off on a software renderer
/// (Mesa's lavapipe under Xvfb), where 4× MSAA costs about half the frame
/// rate and waiting for a vertical blank that Xvfb only emulates about a
/// fifth.
fn choose_msaa(
    mut commands: Commands,
    adapter: Option<Res<bevy::render::renderer::RenderAdapterInfo>>,
    camera: Single<Entity, With<SceneCamera>>,
    mut window: Single<&mut Window, With<PrimaryWindow>>,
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
        info!("software renderer ({}): MSAA and vsync off", adapter.name);
        commands.entity(*camera).insert(Msaa::Off);
        commands.insert_resource(SoftwareRenderer);
        window.present_mode = bevy::window::PresentMode::AutoNoVsync;
    }
}

/// Scene background (sRGB).
pub const BACKGROUND: Color = Color::srgb(0.13, 0.14, 0.17);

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

pub(super) fn kind_colour(kind: ParticleKind) -> [f32; 3] {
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
    mut images: ResMut<Assets<Image>>,
    mut materials: ResMut<Assets<ColorMaterial>>,
) {
    commands.spawn((Camera2d, SceneCamera));
    // Resized to the view at the first draw.
    let mut image = Image::new_fill(
        Extent3d {
            width: 1,
            height: 1,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        &raster::rgba8(BACKGROUND.to_srgba().to_f32_array_no_alpha()),
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    );
    image.sampler = ImageSampler::nearest();
    let image = images.add(image);
    let sprite = commands
        .spawn((
            Sprite::from_image(image.clone()),
            Transform::default(),
            // Placed over the view every frame; its bounds would go stale.
            NoFrustumCulling,
        ))
        .id();
    let empty = OutlineVertices::default().or_placeholder();
    let mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, empty.positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_COLOR, empty.colours)
    .with_inserted_indices(Indices::U32(empty.indices));
    let outline = meshes.add(mesh);
    commands.spawn((
        Mesh2d(outline.clone()),
        // White: the vertex colours are the colours. Blended, so it is drawn
        // in the same (z-sorted) phase as the sprite, over it; an opaque mesh
        // is drawn before every sprite.
        MeshMaterial2d(materials.add(ColorMaterial {
            alpha_mode: bevy::sprite_render::AlphaMode2d::Blend,
            ..ColorMaterial::from_color(Color::WHITE)
        })),
        // Over the particle image.
        Transform::from_xyz(0.0, 0.0, 1.0),
        // The mesh changes every frame; its bounds would go stale.
        NoFrustumCulling,
    ));
    commands.insert_resource(SceneDrawing {
        image,
        sprite,
        outline,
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

/// The wedge outline's mesh for one frame: a quad per hull segment.
#[derive(Clone, Debug, Default)]
pub struct OutlineVertices {
    /// Vertex positions, m.
    pub positions: Vec<[f32; 3]>,
    /// Linear RGBA vertex colours.
    pub colours: Vec<[f32; 4]>,
    /// Triangle indices.
    pub indices: Vec<u32>,
}

impl OutlineVertices {
    /// Appends `other`'s triangles after these.
    fn append(&mut self, other: OutlineVertices) {
        let base = self.positions.len() as u32;
        self.positions.extend(other.positions);
        self.colours.extend(other.colours);
        self.indices
            .extend(other.indices.into_iter().map(|i| base + i));
    }

    /// What the overlay's mesh is given: these vertices, or, with nothing
    /// to draw (no wedge, no probe with a place), one degenerate,
    /// transparent triangle. Bevy 0.19.1's mesh allocator logs an error
    /// ("Use-after-free: attempted to copy element data for an unallocated
    /// key") at every upload of a mesh with no vertices: twice a frame, a
    /// thousand lines in 20 s, in a scene with no wedge.
    fn or_placeholder(self) -> Self {
        if !self.indices.is_empty() {
            return self;
        }
        OutlineVertices {
            positions: vec![[0.0; 3]; 3],
            colours: vec![[0.0; 4]; 3],
            indices: vec![0, 1, 2],
        }
    }
}

/// The body's outline (none without a body), its line as wide as a third
/// of a particle.
pub fn outline_vertices(frame: &Frame) -> OutlineVertices {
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
    let mut positions = Vec::with_capacity(outline.len() * 4);
    let mut colours = Vec::with_capacity(positions.capacity());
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
    let indices = (0..outline.len() as u32)
        .flat_map(|s| {
            let v = 4 * s;
            [v, v + 1, v + 2, v, v + 2, v + 3]
        })
        .collect();
    OutlineVertices {
        positions,
        colours,
        indices,
    }
}

/// A marker where each pressure probe reads, in the colour the panel's
/// plot draws that probe's line in: a dark diamond under a coloured one, so
/// that it shows on any colour map, a particle and a half across or 12
/// logical pixels, whichever is larger (`metres_per_px` is the view's
/// scale), so that it shows in a wide tank too.
pub fn probe_marker_vertices(frame: &Frame, metres_per_px: f32) -> OutlineVertices {
    let mut v = OutlineVertices::default();
    let outer = (0.75 * frame.l0 as f32).max(6.0 * metres_per_px);
    let dark = linear([0.05, 0.05, 0.05]);
    for (k, point) in frame.pressure_probes.iter().enumerate() {
        let Some(point) = point else { continue };
        let c = point.as_vec2();
        let plot = super::ui::probe_colour(k);
        let colour = linear([plot.r(), plot.g(), plot.b()].map(|x| x as f32 / 255.0));
        for (half, colour) in [(outer, dark), (outer * 2.0 / 3.0, colour)] {
            let base = v.positions.len() as u32;
            for d in [Vec2::X, Vec2::Y, -Vec2::X, -Vec2::Y] {
                let p = c + d * half;
                v.positions.push([p.x, p.y, 0.5]);
            }
            v.colours.extend(std::iter::repeat_n(colour, 4));
            v.indices
                .extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        }
    }
    v
}

/// Most pixels the particle image has; a larger view is drawn at a coarser
/// pixel and scaled up (a 4K screen would otherwise fill and upload 33 MB a
/// frame).
const MAX_IMAGE_PIXELS: usize = 4_000_000;

/// The part of the window right of the panel, as an image viewport, and
/// where its sprite goes (centre and size in world units).
fn scene_viewport(
    window: &Window,
    panel_width: f32,
    camera: &Transform,
    metres_per_logical_px: f32,
) -> (raster::Viewport, Vec2, Vec2) {
    let logical = Vec2::new(
        (window.width() - panel_width).max(1.0),
        window.height().max(1.0),
    );
    let mut px_per_logical = window.scale_factor().max(0.01);
    let physical = logical * px_per_logical;
    let pixels = (physical.x * physical.y) as usize;
    if pixels > MAX_IMAGE_PIXELS {
        px_per_logical *= (MAX_IMAGE_PIXELS as f32 / pixels as f32).sqrt();
    }
    let width = ((logical.x * px_per_logical).round() as usize).max(1);
    let height = ((logical.y * px_per_logical).round() as usize).max(1);
    let metres_per_pixel = metres_per_logical_px / px_per_logical;
    // The window's centre is the camera's position; the area starts at the panel.
    let centre =
        camera.translation.truncate() + Vec2::new(0.5 * panel_width * metres_per_logical_px, 0.0);
    let size = Vec2::new(width as f32, height as f32) * metres_per_pixel;
    let viewport = raster::Viewport {
        top_left: centre + Vec2::new(-0.5 * size.x, 0.5 * size.y),
        metres_per_pixel,
        width,
        height,
    };
    (viewport, centre, size)
}

/// What the scene shows: the frame's serial (new after every step and
/// rebuild), the colour settings and the viewport.
type DrawKey = (u64, ColourField, bool, f64, f64, raster::Viewport);

#[allow(clippy::too_many_arguments)]
fn update_scene_drawing(
    run: Res<SimRun>,
    mut settings: ResMut<ColourSettings>,
    mut view: ResMut<SceneView>,
    drawing: Res<SceneDrawing>,
    window: Single<&Window, With<PrimaryWindow>>,
    camera: Single<(&Transform, &Projection), With<SceneCamera>>,
    mut sprites: Query<(&mut Sprite, &mut Transform), Without<SceneCamera>>,
    mut images: ResMut<Assets<Image>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut drawn: Local<Option<DrawKey>>,
) {
    let (camera_transform, projection) = camera.into_inner();
    let Projection::Orthographic(ortho) = projection else {
        return;
    };
    let (viewport, centre, size) =
        scene_viewport(&window, view.panel_width, camera_transform, ortho.scale);
    let frame = run.frame();
    let key = (
        frame.serial,
        settings.field,
        settings.auto_range,
        settings.fixed_min,
        settings.fixed_max,
        viewport,
    );
    // Paused with the view still: the image already shows this frame.
    if *drawn == Some(key) {
        return;
    }
    *drawn = Some(key);
    if let Ok((mut sprite, mut transform)) = sprites.get_mut(drawing.sprite) {
        sprite.custom_size = Some(size);
        transform.translation = centre.extend(0.0);
    }
    // A new image each time, put in place of the old: the sprite did not
    // show an image edited in place through `Assets::get_mut` (seen with
    // Bevy 0.19.1 and lavapipe), and a fresh buffer costs well under the
    // drawing.
    let mut rgba = vec![0; viewport.width * viewport.height * raster::BYTES_PER_PIXEL];
    let background = raster::rgba8(BACKGROUND.to_srgba().to_f32_array_no_alpha());
    let result = raster::draw_particles(frame, &settings, &viewport, background, &mut rgba);
    settings.shown_range = result.range;
    view.drawn_particles = result.visible;
    view.image_size = (viewport.width, viewport.height);
    let mut image = Image::new(
        Extent3d {
            width: viewport.width as u32,
            height: viewport.height as u32,
            depth_or_array_layers: 1,
        },
        TextureDimension::D2,
        rgba,
        TextureFormat::Rgba8UnormSrgb,
        RenderAssetUsages::MAIN_WORLD | RenderAssetUsages::RENDER_WORLD,
    );
    // One image pixel per screen pixel: no filtering needed, none wanted.
    image.sampler = ImageSampler::nearest();
    if images.insert(&drawing.image, image).is_err() {
        return;
    }
    let mut outline = outline_vertices(frame);
    outline.append(probe_marker_vertices(frame, ortho.scale));
    let outline = outline.or_placeholder();
    if let Some(mut mesh) = meshes.get_mut(&drawing.outline) {
        mesh.insert_attribute(Mesh::ATTRIBUTE_POSITION, outline.positions);
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, outline.colours);
        mesh.insert_indices(Indices::U32(outline.indices));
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
    fn a_scene_without_a_body_gets_an_invisible_triangle_not_an_empty_mesh() {
        let mut frame = raster::default_frame();
        frame.body = None;
        let none = outline_vertices(&frame);
        assert!(none.positions.is_empty() && none.indices.is_empty());
        let mesh = none.or_placeholder();
        assert_eq!((mesh.positions.len(), mesh.indices.len()), (3, 3));
        assert!(mesh.colours.iter().all(|c| c[3] == 0.0), "transparent");
        // With a body the outline goes through unchanged.
        let hull = outline_vertices(&raster::default_frame());
        assert_eq!(hull.clone().or_placeholder().positions, hull.positions);
    }

    #[test]
    fn each_pressure_probe_is_marked_in_its_plot_colour_where_it_reads() {
        let frame = raster::default_frame();
        let body = frame.body.as_ref().expect("a wedge");
        assert_eq!(frame.pressure_probes.len(), 5, "P1..P5");
        let v = probe_marker_vertices(&frame, 1e-3);
        // Two diamonds per probe, four corners each.
        assert_eq!(v.positions.len(), 5 * 2 * 4);
        assert_eq!(v.indices.len(), 5 * 2 * 6);
        assert!(v.indices.iter().all(|&i| (i as usize) < v.positions.len()));
        for (k, point) in frame.pressure_probes.iter().enumerate() {
            let point = point.expect("a face probe has a place");
            // On the right face, below the chine.
            let along = (point - body.keel).length();
            assert!(along > 0.0 && along < 0.2, "P{}: {along} m", k + 1);
            // The coloured diamond's corners surround the point.
            let corners = &v.positions[(2 * k + 1) * 4..(2 * k + 2) * 4];
            let centre = corners
                .iter()
                .fold(Vec2::ZERO, |a, p| a + Vec2::new(p[0], p[1]))
                / 4.0;
            assert!(centre.distance(point.as_vec2()) < 1e-4);
            let plot = super::super::ui::probe_colour(k);
            let expected = linear([plot.r(), plot.g(), plot.b()].map(|x| x as f32 / 255.0));
            assert_eq!(v.colours[(2 * k + 1) * 4], expected);
        }
        // A tank's field figure has no place, and is skipped (the colours
        // still count it, as the plot does).
        let mut frame = frame;
        frame.pressure_probes.insert(0, None);
        assert_eq!(
            probe_marker_vertices(&frame, 1e-3).positions.len(),
            5 * 2 * 4
        );
    }

    #[test]
    fn the_outline_traces_the_hull() {
        let frame = raster::default_frame();
        let v = outline_vertices(&frame);
        // The hull's five corners: keel, chines, deck corners; a quad each.
        assert_eq!(v.positions.len(), 5 * 4);
        assert_eq!(v.colours.len(), v.positions.len());
        assert_eq!(v.indices.len(), 5 * 6);
        assert!(v.indices.iter().all(|&i| (i as usize) < v.positions.len()));
        // The keel is on the outline.
        let keel = frame.body.as_ref().expect("a wedge").keel.as_vec2();
        let nearest = v
            .positions
            .iter()
            .map(|p| Vec2::new(p[0], p[1]).distance(keel))
            .fold(f32::INFINITY, f32::min);
        assert!(nearest < 0.02, "{nearest}");
    }

    /// In still water at its hydrostatic pressure the dynamic field is 0.
    #[test]
    fn dynamic_pressure_takes_the_still_water_away() {
        let mut frame = raster::default_frame();
        // The default case's still water: 0.48 m deep, ρg = 1000 · 9.81.
        assert!((frame.water_level - 0.48).abs() < 1e-12);
        assert!((frame.weight_density - 9810.0).abs() < 1e-9);
        for i in 0..frame.particles.len() {
            frame.particles.pressure[i] = 9810.0 * (0.48 - frame.particles.position[i].y) + 5.0;
            let dynamic = ColourField::DynamicPressure.value(&frame, i);
            assert!((dynamic - 5.0).abs() < 1e-9, "{dynamic}");
        }
        assert!(!frame.particles.is_empty());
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
