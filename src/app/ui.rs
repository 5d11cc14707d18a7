//! The side panel (egui): wedge and drop, run controls, accuracy presets,
//! solver settings, status, live plots, files and VTK snapshots; and the
//! colour bar over the scene.
//!
//! Thin glue: every change goes to the simulation through [`SimCommand`],
//! [`SimClock`] or a job the solver thread runs between two steps
//! (`Simulation::set_live_settings`, VTK on and off); what it shows comes
//! from the latest published frame and the mirrored probe history.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::mpsc::{Receiver, TryRecvError};

use bevy::prelude::*;
use bevy_egui::input::EguiWantsInput;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use egui_plot::{ColorConflictHandling, Corner, Legend, Line, LineStyle, Plot, PlotPoints};

use super::render::{
    COLOUR_BAR_HEIGHT, ColourField, ColourSettings, SceneView, SoftwareRenderer, viridis,
};
use super::worker::RunHandle;
use super::{DropRequest, SceneRebuilt, SimClock, SimCommand, SimRun, SimStatus};
use crate::case::{CaseFile, InitialPressure, MotionType};
use crate::mps::{
    BodyFace, BodyMotion, LaplacianModel, LiveSettings, PressureSource, SurfaceCondition,
    SurfaceDetection, acoustic_damping_can_act,
};
use crate::run::Run;
use crate::signal::{
    NoiseFigure, effective_width, figure_of_smoothed, min_max_points, moving_mean,
};
use crate::validation::FallingTheory;

/// Runs of rows each plotted line is cut into (each drawn as its lowest and
/// highest point, see [`crate::signal::min_max_points`]), per point of the
/// plot's width: one run per two points, so a line has about one vertex per
/// point of width. At 2000 points a line, the plots' thin triangles cost the
/// software renderer more than the whole particle image; halving 300 runs
/// to 150 still gave the Live preset about 5 % more frames (docs/window.md).
const PLOT_RUNS_PER_POINT: f32 = 0.5;

/// Runs for a plot `width` points wide.
fn plot_runs(width: f32) -> usize {
    ((width * PLOT_RUNS_PER_POINT) as usize).clamp(50, 1000)
}

pub use crate::case::PRESETS;

/// The solver thread's answer to a VTK start: a message to show, or the
/// error that stopped the snapshots.
type VtkReply = Result<Option<String>, String>;

/// What the panel edits, between frames.
#[derive(Resource, Debug)]
pub struct PanelState {
    /// The wedge to drop next.
    pub drop: DropRequest,
    /// Courant number, pressure-solve tolerance, free-surface threshold β,
    /// gradient correction and fluid removal (applied at once).
    pub live: LiveSettings,
    /// Spacing, m (applies on reset).
    pub l0: f64,
    /// Number-density radius, in l0 (applies on reset).
    pub radius_number_density: f64,
    /// Laplacian radius, in l0 (applies on reset).
    pub radius_laplacian: f64,
    /// Pressure-equation source term (applies on reset).
    pub pressure_source: PressureSource,
    /// Laplacian model (applies on reset).
    pub laplacian: LaplacianModel,
    /// Free-surface detection (applies on reset).
    pub surface_detection: SurfaceDetection,
    /// Free-surface particles' condition (applies on reset).
    pub surface_condition: SurfaceCondition,
    /// How the water sees the body's surface particles (applies on reset).
    pub body_face: BodyFace,
    /// Artificial sound speed, m/s (applies on reset).
    pub sound_speed: f64,
    /// Acoustic damping time, s (applies on reset).
    pub acoustic_damping_time: f64,
    /// The water's pressure at the start (applies on reset).
    pub initial_pressure: InitialPressure,
    /// Write VTK snapshots.
    pub vtk_enabled: bool,
    /// VTK interval, s.
    pub vtk_interval: f64,
    /// VTK folder.
    pub vtk_dir: Option<PathBuf>,
    /// The last file operation's outcome: text, and whether it failed.
    pub message: Option<(String, bool)>,
    /// The case's own free-surface condition while a preset that sets one
    /// (Live) has replaced it: a preset that does not set it puts it back.
    case_surface: Option<SurfaceCondition>,
    /// Re-apply the live settings after the next rebuild (reset and drop
    /// keep them; a loaded case brings its own).
    keep_live: bool,
    /// The solver thread's answer to the last VTK start: a message to
    /// show, or the error that stopped it.
    vtk_reply: Option<Mutex<Receiver<VtkReply>>>,
    /// Wagner's solution along a free fall's record, grown each frame.
    falling: FallingTheory,
}

impl PanelState {
    /// The panel's values for a run.
    pub fn from_run(run: &RunHandle) -> Self {
        let mut state = Self {
            drop: DropRequest::default(),
            live: run.frame().live,
            l0: 0.0,
            radius_number_density: 0.0,
            radius_laplacian: 0.0,
            pressure_source: PressureSource::default(),
            laplacian: LaplacianModel::default(),
            surface_detection: SurfaceDetection::default(),
            surface_condition: SurfaceCondition::default(),
            body_face: BodyFace::default(),
            sound_speed: 0.0,
            acoustic_damping_time: 0.0,
            initial_pressure: InitialPressure::Zero,
            vtk_enabled: false,
            vtk_interval: 0.01,
            vtk_dir: None,
            message: None,
            case_surface: None,
            keep_live: false,
            vtk_reply: None,
            falling: FallingTheory::default(),
        };
        state.sync(run, true);
        state
    }

    /// Takes the case's values (and the simulation's live ones if `live`).
    fn sync(&mut self, run: &RunHandle, live: bool) {
        let case = run.case();
        if let Some(w) = &case.wedge {
            self.drop = DropRequest {
                deadrise_deg: w.deadrise_deg,
                drop_height: w.drop_height,
                mass_per_metre: w.mass_per_metre.unwrap_or(self.drop.mass_per_metre),
                breadth: w.breadth,
                motion: w.motion,
                velocity: w.velocity.unwrap_or(self.drop.velocity),
            };
        }
        if live {
            self.live = run.frame().live;
        }
        self.l0 = case.solver.l0;
        self.radius_number_density = case.solver.radius_number_density;
        self.radius_laplacian = case.solver.radius_laplacian;
        self.pressure_source = case.solver.pressure_source;
        self.laplacian = case.solver.laplacian;
        self.surface_detection = case.solver.surface_detection;
        self.surface_condition = case.solver.surface_condition;
        self.body_face = case.solver.body_face;
        self.sound_speed = case.solver.sound_speed;
        self.acoustic_damping_time = case.solver.acoustic_damping_time;
        self.initial_pressure = case.fluid.initial_pressure;
    }

    /// The running case with the live settings folded in (what "Save case" writes).
    fn case_with_live(&self, run: &RunHandle) -> CaseFile {
        let mut case = run.case().clone();
        case.solver.courant = self.live.courant;
        case.solver.ppe_tolerance = self.live.ppe_tolerance;
        case.solver.surface_threshold = self.live.surface_threshold;
        case.solver.gradient_correction = self.live.gradient_correction;
        case.solver.remove_escaped_fluid = self.live.remove_escaped_fluid;
        case.solver.dynamic_stabilization = self.live.dynamic_stabilization;
        case.solver.particle_shifting = self.live.particle_shifting;
        case
    }
}

/// Panel plugin (needs `MpsPlugin`, `EguiPlugin` and `RenderPlugin`).
pub struct UiPlugin;

impl Plugin for UiPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Startup, init_panel)
            .add_systems(Update, after_rebuild.after(super::SimSet::Commands))
            .add_systems(Update, keyboard_shortcuts)
            .add_systems(EguiPrimaryContextPass, panel_system);
    }
}

/// Space: play/pause; F: fit the view (unless egui has the keyboard).
fn keyboard_shortcuts(
    keys: Res<ButtonInput<KeyCode>>,
    egui_input: Res<EguiWantsInput>,
    mut clock: ResMut<SimClock>,
    mut view: ResMut<SceneView>,
) {
    if egui_input.wants_keyboard_input() {
        return;
    }
    if keys.just_pressed(KeyCode::Space) {
        clock.paused = !clock.paused;
    }
    if keys.just_pressed(KeyCode::KeyF) {
        view.fit_requested = true;
    }
}

fn init_panel(mut commands: Commands, run: Res<SimRun>) {
    commands.insert_resource(PanelState::from_run(&run.0));
}

fn after_rebuild(
    mut rebuilt: MessageReader<SceneRebuilt>,
    run: Res<SimRun>,
    state: Option<ResMut<PanelState>>,
) {
    let Some(mut state) = state else {
        return;
    };
    poll_vtk_reply(&mut state);
    if rebuilt.read().count() == 0 {
        // The panel's command (sent after last frame's Update) was read in
        // this Update and refused: a later rebuild must not inherit the flag.
        state.keep_live = false;
        return;
    }
    let keep = std::mem::take(&mut state.keep_live);
    // The new run does not step before these jobs are done (the solver
    // thread waits for a request made after the rebuild was seen).
    if keep {
        let live = state.live;
        run.apply(move |run| run.sim_mut().set_live_settings(live));
    }
    state.sync(&run.0, !keep);
    if state.vtk_enabled
        && let Some(dir) = state.vtk_dir.clone()
    {
        let interval = state.vtk_interval;
        state.vtk_reply = Some(Mutex::new(run.apply_with_reply(move |run| {
            run.append_vtk_to(&dir, interval)
                .map(|()| None)
                .map_err(|e| format!("VTK snapshots stopped: {e}"))
        })));
    }
}

/// Takes the solver thread's answer to a VTK start, if it came.
fn poll_vtk_reply(state: &mut PanelState) {
    let Some(reply) = &mut state.vtk_reply else {
        return;
    };
    let reply = reply.get_mut().unwrap_or_else(|e| e.into_inner());
    match reply.try_recv() {
        Err(TryRecvError::Empty) => return,
        Ok(Ok(Some(message))) => state.message = Some((message, false)),
        Ok(Ok(None)) | Err(TryRecvError::Disconnected) => {}
        Ok(Err(e)) => {
            state.vtk_enabled = false;
            state.message = Some((e, true));
        }
    }
    state.vtk_reply = None;
}

/// Everything the panel system touches, bundled.
#[derive(bevy::ecs::system::SystemParam)]
struct PanelParams<'w> {
    run: Res<'w, SimRun>,
    clock: ResMut<'w, SimClock>,
    status: Res<'w, SimStatus>,
    colours: ResMut<'w, ColourSettings>,
    view: ResMut<'w, SceneView>,
    commands: MessageWriter<'w, SimCommand>,
}

fn panel_system(
    mut contexts: EguiContexts,
    mut p: PanelParams,
    state: Option<ResMut<PanelState>>,
    software: Option<Res<SoftwareRenderer>>,
    mut plain_lines: Local<bool>,
) -> Result {
    let Some(mut state) = state else {
        return Ok(());
    };
    let ctx = contexts.ctx_mut()?.clone();
    if software.is_some() && !*plain_lines {
        // Feathering (egui's anti-aliasing) wraps every line segment in
        // extra thin triangles, which a software rasteriser pays for one by
        // one: the plots' lines took about 40 % of a running frame.
        ctx.tessellation_options_mut(|o| o.feathering = false);
        *plain_lines = true;
    }
    let mut root = egui::Ui::new(
        ctx.clone(),
        "root".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    let response = egui::Panel::left("controls")
        .resizable(true)
        .default_size(360.0)
        .size_range(260.0..=700.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading("mps-lab");
                ui.label(format!("Case: {}", p.run.0.source()));
                ui.separator();
                wedge_section(ui, &mut p, &mut state);
                run_section(ui, &mut p, &mut state);
                solver_section(ui, &mut p, &mut state);
                view_section(ui, &mut p);
                status_section(ui, &p, &state);
                plots_section(ui, &p.run.0, &mut state.falling);
                files_section(ui, &mut p, &mut state);
            });
        });
    p.view.panel_width = response.response.rect.width();
    colour_bar(&ctx, &p.colours, p.view.panel_width);
    Ok(())
}

fn wedge_section(ui: &mut egui::Ui, p: &mut PanelParams, state: &mut PanelState) {
    egui::CollapsingHeader::new("Wedge")
        .default_open(true)
        .show(ui, |ui| {
            let d = &mut state.drop;
            ui.add(
                egui::Slider::new(&mut d.deadrise_deg, 5.0..=85.0)
                    .text("deadrise")
                    .suffix("°"),
            );
            ui.add(
                egui::Slider::new(&mut d.drop_height, 0.0..=2.0)
                    .text("drop height")
                    .suffix(" m"),
            );
            ui.add(
                egui::Slider::new(&mut d.breadth, 0.05..=1.0)
                    .text("breadth")
                    .suffix(" m"),
            );
            ui.add(
                egui::Slider::new(&mut d.mass_per_metre, 1.0..=500.0)
                    .logarithmic(true)
                    .text("mass per metre")
                    .suffix(" kg/m"),
            );
            ui.horizontal(|ui| {
                ui.radio_value(&mut d.motion, MotionType::FreeFall, "free fall");
                ui.radio_value(&mut d.motion, MotionType::ConstantVelocity, "constant v");
                ui.radio_value(&mut d.motion, MotionType::Fixed, "fixed");
            });
            if d.motion == MotionType::ConstantVelocity {
                ui.add(
                    egui::Slider::new(&mut d.velocity, 0.0..=10.0)
                        .text("entry speed")
                        .suffix(" m/s"),
                );
            }
            let frame = p.run.frame();
            let gravity = frame.weight_density / frame.density;
            if let Some(text) = drop_expectation(d, gravity, frame.density) {
                ui.label(text);
            }
            if ui
                .add(egui::Button::new("⬇ Drop").min_size(egui::vec2(120.0, 28.0)))
                .on_hover_text("Rebuild the scene with this wedge and release it")
                .clicked()
            {
                state.keep_live = true;
                p.commands.write(SimCommand::Drop(state.drop.clone()));
            }
        });
}

fn run_section(ui: &mut egui::Ui, p: &mut PanelParams, state: &mut PanelState) {
    egui::CollapsingHeader::new("Run")
        .default_open(true)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                let label = if p.clock.paused {
                    "▶ Play"
                } else {
                    "⏸ Pause"
                };
                if ui.button(label).clicked() {
                    p.clock.paused = !p.clock.paused;
                }
                if ui
                    .button("Step")
                    .on_hover_text("Pause and do one step")
                    .clicked()
                {
                    p.clock.paused = true;
                    p.clock.step_once = true;
                }
                if ui
                    .button("⟲ Reset")
                    .on_hover_text("Rebuild the present case")
                    .clicked()
                {
                    state.keep_live = true;
                    p.commands.write(SimCommand::Reset);
                }
            });
            ui.add(
                egui::Slider::new(&mut p.clock.speed, 0.01..=4.0)
                    .logarithmic(true)
                    .text("speed (sim s / real s)"),
            );
            let solver_now = p.run.0.case().solver;
            let current = PRESETS
                .iter()
                .find(|preset| preset.matches(&solver_now))
                .map_or_else(
                    || format!("custom l0 = {} m", solver_now.l0),
                    |preset| preset.label.to_string(),
                );
            let mut chosen = None;
            ui.horizontal(|ui| {
                ui.label("accuracy");
                egui::ComboBox::from_id_salt("preset")
                    .selected_text(current)
                    .show_ui(ui, |ui| {
                        for preset in &PRESETS {
                            let selected = preset.matches(&solver_now);
                            if ui
                                .selectable_label(selected, preset.label)
                                .on_hover_text(preset.measured)
                                .clicked()
                                && !selected
                            {
                                chosen = Some(*preset);
                            }
                        }
                    })
                    .response
                    .on_hover_text(
                        "Sets solver.l0, courant, ppe_tolerance and max_dt (Live also the soft \
                         surface condition; the others put the case's own back) and resets \
                         (also `--preset NAME`). What each costs and how far it lies from \
                         Fine: `mps-lab --bench-accuracy` (docs/benchmarks.md); the trade \
                         table behind them: docs/trade.md.",
                    );
            });
            if let Some(preset) = chosen {
                let mut case = state.case_with_live(&p.run.0);
                preset.apply_to(&mut case.solver, &mut state.case_surface);
                load_modified(p, state, case);
            }
        });
}

/// Validates a changed case and sends it; a refusal is shown, the scene stays.
fn load_modified(p: &mut PanelParams, state: &mut PanelState, case: CaseFile) {
    let source = p.run.0.source().to_string();
    match case.validate(&source) {
        Ok(()) => {
            state.message = None;
            p.commands.write(SimCommand::Load {
                case: Box::new(case),
                source,
            });
        }
        Err(e) => state.message = Some((e.to_string(), true)),
    }
}

/// A reset-only scheme choice: a combo box labelled `label` "(applies on
/// reset)" over `options`, each shown by its `Debug` name with its hover
/// text (none where empty).
fn reset_choice<T: Copy + PartialEq + std::fmt::Debug>(
    ui: &mut egui::Ui,
    label: &str,
    current: &mut T,
    options: &[(T, &str)],
) {
    egui::ComboBox::from_label(format!("{label} (applies on reset)"))
        .selected_text(format!("{current:?}"))
        .show_ui(ui, |ui| {
            for &(value, hover) in options {
                let choice = ui.selectable_value(current, value, format!("{value:?}"));
                if !hover.is_empty() {
                    choice.on_hover_text(hover);
                }
            }
        });
}

fn solver_section(ui: &mut egui::Ui, p: &mut PanelParams, state: &mut PanelState) {
    egui::CollapsingHeader::new("Solver")
        .default_open(false)
        .show(ui, |ui| {
            let mut changed = false;
            let live = &mut state.live;
            changed |= ui
                .add(egui::Slider::new(&mut live.courant, 0.01..=1.0).text("Courant"))
                .changed();
            changed |= ui
                .add(
                    egui::Slider::new(&mut live.ppe_tolerance, 1e-10..=1e-2)
                        .logarithmic(true)
                        .custom_formatter(|v, _| format!("{v:.1e}"))
                        .text("PPE tolerance"),
                )
                .changed();
            changed |= ui
                .add(
                    egui::Slider::new(&mut live.surface_threshold, 0.5..=0.999)
                        .text("β surface threshold"),
                )
                .changed();
            changed |= ui
                .checkbox(&mut live.gradient_correction, "Corrected pressure gradient")
                .on_hover_text(
                    "Corrective matrix on the stabilised gradient of interior particles \
                     (off: the paper's plain form)",
                )
                .changed();
            changed |= ui
                .checkbox(&mut live.dynamic_stabilization, "Dynamic stabilisation")
                .on_hover_text(
                    "Tsuruta et al. (2013): pairs closer than (1 - C) l0 after the \
                     pressure correction are pushed apart",
                )
                .changed();
            changed |= ui
                .add(
                    egui::Slider::new(&mut live.particle_shifting, 0.0..=6.0)
                        .text("particle shifting A"),
                )
                .on_hover_text(
                    "Each interior particle moves by -A h |u| Δt ∇C down the particle \
                     concentration (Lind et al. 2012, Skillen et al. 2013, who give A = 1..6); \
                     0 is off, the wedge cases use 2",
                )
                .changed();
            changed |= ui
                .checkbox(
                    &mut live.remove_escaped_fluid,
                    "Remove fluid leaving the tank",
                )
                .on_hover_text(
                    "Spray thrown out of the domain is deleted and counted \
                     (off: the run stops with an error)",
                )
                .changed();
            if changed {
                let live = *live;
                p.run
                    .apply(move |run| run.sim_mut().set_live_settings(live));
            }
            ui.label("Applied at once.");
            ui.separator();
            ui.add(
                egui::Slider::new(&mut state.l0, 0.002..=0.05)
                    .logarithmic(true)
                    .text("l0 [m] (applies on reset)"),
            );
            ui.add(
                egui::Slider::new(&mut state.radius_number_density, 1.5..=5.0)
                    .text("r_e n / l0 (applies on reset)"),
            );
            ui.add(
                egui::Slider::new(&mut state.radius_laplacian, 1.5..=6.0)
                    .text("r_e lap / l0 (applies on reset)"),
            );
            reset_choice(
                ui,
                "PPE source",
                &mut state.pressure_source,
                &[
                    (
                        PressureSource::Density,
                        "Number-density deviation (the paper, Eq. 12)",
                    ),
                    (
                        PressureSource::HigherOrder,
                        "Khayyer & Gotoh 2009 HS, with ECS (2011)",
                    ),
                    (
                        PressureSource::Mixed,
                        "Velocity divergence + γ density deviation (Tanaka & Masunaga 2010)",
                    ),
                ],
            );
            reset_choice(
                ui,
                "Laplacian",
                &mut state.laplacian,
                &[
                    (LaplacianModel::Standard, ""),
                    (LaplacianModel::HigherOrder, ""),
                ],
            );
            reset_choice(
                ui,
                "Free surface",
                &mut state.surface_detection,
                &[
                    (SurfaceDetection::NumberDensity, ""),
                    (SurfaceDetection::NeighbourDistribution, ""),
                ],
            );
            reset_choice(
                ui,
                "Surface condition",
                &mut state.surface_condition,
                &[
                    (
                        SurfaceCondition::Dirichlet,
                        "P = 0 on free-surface particles (the paper)",
                    ),
                    (
                        SurfaceCondition::Soft,
                        "free-surface particles keep an equation with their missing \
                         neighbours as air: changes continuously as the water meets \
                         a face (docs/pressure.md)",
                    ),
                ],
            );
            reset_choice(
                ui,
                "Body face",
                &mut state.body_face,
                &[
                    (
                        BodyFace::Particles,
                        "each body particle a point (the paper): water sliding \
                         along the face feels a bump per l0",
                    ),
                    (
                        BodyFace::Segments,
                        "each surface particle a segment of its face: a straight \
                         face reads smooth, probe noise lower (docs/pressure.md)",
                    ),
                ],
            );
            ui.add(
                egui::Slider::new(&mut state.sound_speed, 5.0..=2000.0)
                    .logarithmic(true)
                    // A case's 0 (incompressible) stays 0 until the slider is moved.
                    .clamping(egui::SliderClamping::Edits)
                    .text("sound speed c [m/s] (applies on reset)"),
            )
            .on_hover_text(
                "Artificial compressibility: the wedge cases use 20-40 m/s; water's \
                 1490 m/s makes the term vanish (docs/pressure.md)",
            );
            // Greyed out, and applied as 0, where it cannot act (the case
            // check would refuse it).
            let damping_acts = acoustic_damping_can_act(state.pressure_source, state.sound_speed);
            let mut damping_ms = state.acoustic_damping_time * 1e3;
            if ui
                .add_enabled(
                    damping_acts,
                    egui::Slider::new(&mut damping_ms, 0.0..=10.0)
                        .text("acoustic damping T_d [ms] (0: off; applies on reset)"),
                )
                .on_hover_text(
                    "With a low sound speed the water rings; the implicit step damps \
                     that less as the step shrinks. A step shorter than T_d adds the \
                     damping back, so a finer step damps the ringing as a step of \
                     T_d does. The 45° drop sets 1 ms: its probe peaks (8 ms means) \
                     then agree within 4-17 % from 1 to 0.1 ms at l0 = 10 mm and \
                     3-10 % at 5 mm, against 1.9-2.4x and 39-52 % without it \
                     (docs/pressure.md). For a study from a coarser step, set it \
                     to that step. Needs the mixed or higher-order source.",
                )
                .on_disabled_hover_text(
                    "Needs the mixed or higher-order source and a sound speed: \
                     the density source and incompressible water have no rate form \
                     to damp. Applied as 0.",
                )
                .changed()
            {
                state.acoustic_damping_time = damping_ms * 1e-3;
            }
            reset_choice(
                ui,
                "Start",
                &mut state.initial_pressure,
                &[
                    (
                        InitialPressure::Zero,
                        "P = 0 at t = 0 (the paper): with a low sound speed the \
                         column rings at 4H/c",
                    ),
                    (
                        InitialPressure::Hydrostatic,
                        "rho g (H - y), the column pre-compressed to the sound speed's \
                         equation of state",
                    ),
                ],
            );
            if ui.button("Apply and reset").clicked() {
                let mut case = state.case_with_live(&p.run.0);
                case.solver.l0 = state.l0;
                case.solver.radius_number_density = state.radius_number_density;
                case.solver.radius_laplacian = state.radius_laplacian;
                case.solver.pressure_source = state.pressure_source;
                case.solver.laplacian = state.laplacian;
                case.solver.surface_detection = state.surface_detection;
                case.solver.surface_condition = state.surface_condition;
                case.solver.body_face = state.body_face;
                case.solver.sound_speed = state.sound_speed;
                case.solver.acoustic_damping_time = if damping_acts {
                    state.acoustic_damping_time
                } else {
                    0.0
                };
                case.fluid.initial_pressure = state.initial_pressure;
                // The condition chosen here is the case's own from now on.
                state.case_surface = None;
                load_modified(p, state, case);
            }
        });
}

fn view_section(ui: &mut egui::Ui, p: &mut PanelParams) {
    egui::CollapsingHeader::new("View")
        .default_open(true)
        .show(ui, |ui| {
            let c = &mut *p.colours;
            egui::ComboBox::from_label("colour by")
                .selected_text(c.field.label())
                .show_ui(ui, |ui| {
                    for f in ColourField::ALL {
                        ui.selectable_value(&mut c.field, f, f.label());
                    }
                });
            if c.field != ColourField::FreeSurface {
                ui.checkbox(&mut c.auto_range, "automatic range (2–98 % of fluid)");
                if !c.auto_range {
                    ui.horizontal(|ui| {
                        ui.label("min");
                        ui.add(egui::DragValue::new(&mut c.fixed_min).speed(10.0));
                        ui.label("max");
                        ui.add(egui::DragValue::new(&mut c.fixed_max).speed(10.0));
                        ui.label(c.field.unit());
                    });
                    if ui.button("Take shown range").clicked() {
                        (c.fixed_min, c.fixed_max) = c.shown_range;
                    }
                }
            }
            ui.horizontal(|ui| {
                if ui.button("Fit view").clicked() {
                    p.view.fit_requested = true;
                }
                ui.label("F fit · Space play · wheel zoom · drag pan");
            });
        });
}

fn status_section(ui: &mut egui::Ui, p: &PanelParams, state: &PanelState) {
    ui.separator();
    let frame = p.run.frame();
    let s = &*p.status;
    ui.label(format!(
        "t = {:.4} s   steps {}   particles {}",
        frame.time,
        frame.steps,
        frame.particles.len()
    ));
    if frame.removed_fluid > 0 {
        ui.label(format!(
            "{} fluid particles left the tank (removed)",
            frame.removed_fluid
        ));
    }
    let rtf = format!(
        "{:.0} steps/s   real-time factor {:.3}",
        s.steps_per_second, s.real_time_factor
    );
    if s.steps_per_second == 0.0 && !p.clock.paused && !s.finished && !s.failed {
        ui.label("measuring steps/s and real-time factor…");
    } else if s.behind && !p.clock.paused {
        ui.colored_label(
            egui::Color32::from_rgb(230, 170, 40),
            format!("{rtf}  (behind real time)"),
        );
    } else {
        ui.label(rtf);
    }
    if let Some(last) = &s.last {
        ui.label(format!(
            "PPE: {} iterations, residual {:.2e}, Δt = {:.2e} s",
            last.ppe.iterations, last.ppe.relative_residual, last.dt
        ));
    }
    let retries = &frame.retries;
    if retries.total > 0 {
        ui.colored_label(
            egui::Color32::from_rgb(230, 170, 40),
            format!(
                "{} failed steps redone with a smaller Δt ({} retries, at most {} in one step)",
                retries.steps, retries.total, retries.most_in_one_step
            ),
        );
    }
    let unconverged = frame.ppe.unconverged_steps;
    if unconverged > 0 {
        ui.colored_label(
            egui::Color32::from_rgb(230, 170, 40),
            format!(
                "{unconverged} pressure solves stopped at the iteration cap \
                 (raise solver.ppe_max_iterations)"
            ),
        );
    }
    if p.clock.paused {
        ui.label("paused");
    }
    if s.finished {
        ui.label("end time reached");
    }
    if let Some(e) = &s.error {
        ui.colored_label(egui::Color32::from_rgb(240, 80, 70), e);
    }
    if let Some((m, failed)) = &state.message {
        let colour = if *failed {
            egui::Color32::from_rgb(240, 80, 70)
        } else {
            egui::Color32::from_rgb(120, 200, 120)
        };
        ui.colored_label(colour, m);
    }
}

/// `column`'s values, one per history row.
fn column_values(run: &RunHandle, column: usize) -> Vec<f64> {
    run.history()
        .rows
        .iter()
        .map(|r| r.get(column).copied().unwrap_or(0.0))
        .collect()
}

/// The history's `(t, column)` points for drawing in `buckets` runs, each
/// peak kept; `times` the history's, read once per frame.
fn series(run: &RunHandle, times: &[f64], column: usize, buckets: usize) -> Vec<[f64; 2]> {
    min_max_points(times, &column_values(run, column), buckets)
}

/// The `k`-th plotted line's colour.
pub(super) fn probe_colour(k: usize) -> egui::Color32 {
    const COLOURS: [egui::Color32; 6] = [
        egui::Color32::from_rgb(31, 119, 180),
        egui::Color32::from_rgb(255, 127, 14),
        egui::Color32::from_rgb(44, 160, 44),
        egui::Color32::from_rgb(214, 39, 40),
        egui::Color32::from_rgb(148, 103, 189),
        egui::Color32::from_rgb(140, 86, 75),
    ];
    COLOURS[k % COLOURS.len()]
}

/// A history column with its centred moving mean over `window` s (over
/// every row) and its noise figure over that window, as `summary.json`
/// gives it: read and smoothed once per frame, for the plot and the table.
/// The times are the caller's, read once for every column.
struct Smoothed {
    values: Vec<f64>,
    smoothed: Vec<f64>,
    figure: NoiseFigure,
}

impl Smoothed {
    fn of(run: &RunHandle, times: &[f64], column: usize, window: f64) -> Self {
        let values = column_values(run, column);
        let smoothed = moving_mean(times, &values, window);
        let figure = figure_of_smoothed(times, &values, &smoothed, window);
        Self {
            values,
            smoothed,
            figure,
        }
    }

    /// Draws the raw signal faint with the moving mean over it, in one
    /// colour, each thinned into `buckets` runs.
    fn draw(
        &self,
        plot: &mut egui_plot::PlotUi,
        times: &[f64],
        name: &str,
        k: usize,
        buckets: usize,
    ) {
        let colour = probe_colour(k);
        let faint = egui::Color32::from_rgba_unmultiplied(colour.r(), colour.g(), colour.b(), 60);
        let raw = min_max_points(times, &self.values, buckets);
        let smoothed = min_max_points(times, &self.smoothed, buckets);
        plot.line(
            Line::new(name, PlotPoints::from(raw))
                .color(faint)
                .width(1.0),
        );
        plot.line(
            Line::new(name, PlotPoints::from(smoothed))
                .color(colour)
                .width(2.0),
        );
    }
}

/// The scale the panel gives probe pressures in beside pascals: `½ρV²`
/// (`q`) of the wedge's impact speed `V` once it has reached the water
/// moving, else `ρgH`, `H` the water's height at the start (a tank's
/// depth, a dam break's column; also for a wedge held still or not yet in
/// the water); `None` without water.
fn pressure_scale(
    wedge: bool,
    impact_velocity: Option<f64>,
    density: f64,
    weight_density: f64,
    water_level: f64,
) -> Option<(f64, &'static str)> {
    match impact_velocity {
        Some(v) if wedge && v > 0.0 => Some((0.5 * density * v * v, "q")),
        _ if water_level > 0.0 => Some((weight_density * water_level, "ρgH")),
        _ => None,
    }
}

/// What the drop set in the panel should give, for a lecture's "what do
/// we expect?": the entry speed (`√(2gh)` in free fall, air and the
/// carriage's friction neglected), `q = ½ρV²`, and up to 45° of deadrise
/// Wagner's constant-speed peak pressure (a small-deadrise theory): the
/// root's `Cp_max q`, and above 38° also the larger `π cot β q` the face
/// tends to behind the root. A free-falling wedge's speed changes as it enters (the paper's
/// light wedge speeds up for some 40 ms, until the water's force passes its
/// weight), so the probe table also gives each peak over the `q` of the
/// speed then. `None` for a fixed wedge or one that starts at rest.
fn drop_expectation(d: &DropRequest, gravity: f64, density: f64) -> Option<String> {
    let speed = match d.motion {
        MotionType::FreeFall => (2.0 * gravity * d.drop_height.max(0.0)).sqrt(),
        MotionType::ConstantVelocity => d.velocity,
        MotionType::Fixed => return None,
    };
    if speed <= 0.0 {
        return None;
    }
    let q = 0.5 * density * speed * speed;
    let how = match d.motion {
        MotionType::FreeFall => format!("hits the water at √(2gh) = {speed:.2} m/s"),
        _ => format!("enters at {speed:.2} m/s"),
    };
    let mut text = format!("{how}; q = ½ρV² = {}", pascals(q));
    if d.deadrise_deg <= 45.0 {
        let deadrise = d.deadrise_deg.to_radians();
        let root = crate::validation::wagner_cp_theory(deadrise);
        let keel = crate::validation::wagner_keel_cp_theory(deadrise);
        if keel > root {
            // Above 38° the face's pressure behind the root tends to more
            // than the root's own peak.
            text.push_str(&format!(
                "; Wagner (constant speed): Cp {root:.2} at the spray root, up to {keel:.2} \
                 behind it, {}",
                pascals(keel * q)
            ));
        } else {
            text.push_str(&format!(
                "; Wagner's peak Cp {root:.2}, {} (constant speed)",
                pascals(root * q)
            ));
        }
    }
    Some(text)
}

/// A pressure in Pa, or kPa from 1 kPa up, to three figures.
fn pascals(p: f64) -> String {
    if p.abs() >= 1e4 {
        format!("{:.1} kPa", p / 1e3)
    } else if p.abs() >= 1e3 {
        format!("{:.2} kPa", p / 1e3)
    } else {
        format!("{p:.0} Pa")
    }
}

/// One row of the panel's probe figures: the name, the largest moving
/// mean and its time, and the noise beside it; for a pressure the peak in
/// Pa and in `scale` (see [`pressure_scale`]) and the noise in `scale`
/// (Pa without one), for a force (`unit` "N/m") both in N/m.
fn figure_row(name: &str, unit: &str, f: &NoiseFigure, scale: Option<(f64, &str)>) -> [String; 4] {
    let value = |x: f64| match (unit, scale) {
        ("Pa", Some((s, label))) => format!("{} ({:.2} {label})", pascals(x), x / s),
        ("Pa", None) => pascals(x),
        _ => format!("{x:.0} {unit}"),
    };
    // The noise in the scale alone where there is one: the row has to fit
    // the panel's width, and the peak beside it gives the pascals.
    let noise = match (unit, scale) {
        ("Pa", Some((s, label))) => format!("{:.2} {label}", f.noise / s),
        _ => value(f.noise),
    };
    [
        name.to_string(),
        value(f.smoothed_max),
        format!("{:.3} s", f.time_of_smoothed_max),
        noise,
    ]
}

/// The figures `summary.json` gives each pressure probe, under the plot
/// that draws them: each probe's largest moving mean, when it came and the
/// noise beside it, in Pa and in the scene's pressure scale; then the
/// wedge's force in N/m.
fn probe_figures(
    ui: &mut egui::Ui,
    run: &RunHandle,
    figures: &[(String, NoiseFigure)],
    force: Option<&NoiseFigure>,
    window: f64,
) {
    let frame = run.frame();
    let scale = pressure_scale(
        frame.body.is_some(),
        frame.impact_velocity,
        frame.density,
        frame.weight_density,
        frame.water_level,
    );
    let h = run.history();
    // A falling wedge speeds up until the force passes its weight (the
    // paper's 36 kg/m drop: 0.99 m/s at impact, 1.1-1.25 m/s as the root
    // passes the probes): its peaks are also given over the q of its speed
    // at each peak's time, the speed Wagner's theory takes.
    let falling = frame
        .body
        .as_ref()
        .is_some_and(|b| matches!(b.motion, BodyMotion::FreeFall { .. }))
        && matches!(scale, Some((_, "q")));
    let speed = falling.then(|| h.column("wedge_v")).flatten();
    let scale_note = match scale {
        Some((s, "q")) => format!(
            "; q = ½ρV² = {} at the impact's {:.2} m/s",
            pascals(s),
            frame.impact_velocity.unwrap_or(0.0)
        ),
        Some((s, label)) => format!(
            "; {label} = {} (H the water's height at the start)",
            pascals(s)
        ),
        None => String::new(),
    };
    let then_note = if speed.is_some() {
        "; the last column over ½ρV² at the wedge's speed then, as Wagner's Cp is"
    } else {
        ""
    };
    ui.label(format!(
        "Peak of the {:.1} ms mean, when, and noise (RMS of raw minus the mean){scale_note}\
         {then_note}",
        window * 1e3
    ));
    let headings: &[&str] = if speed.is_some() {
        &["", "peak", "at", "noise", "p/½ρV² then"]
    } else {
        &["", "peak", "at", "noise"]
    };
    egui::Grid::new("probe_figures")
        .striped(true)
        .num_columns(headings.len())
        .show(ui, |ui| {
            for heading in headings {
                ui.label(egui::RichText::new(*heading).strong());
            }
            ui.end_row();
            let density = frame.density;
            let then = |f: &NoiseFigure| {
                speed.map(|c| {
                    let speed = -h.value_at(c, f.time_of_smoothed_max).unwrap_or(0.0);
                    if speed > 0.0 {
                        format!(
                            "{:.2} at {speed:.2} m/s",
                            f.smoothed_max / (0.5 * density * speed * speed)
                        )
                    } else {
                        "–".to_string()
                    }
                })
            };
            let rows = figures
                .iter()
                .enumerate()
                .map(|(k, (name, f))| (probe_colour(k), figure_row(name, "Pa", f, scale), then(f)));
            let force_row = force.map(|f| {
                (
                    ui.visuals().text_color(),
                    figure_row("force", "N/m", f, None),
                    None,
                )
            });
            for (colour, row, then) in rows.chain(force_row) {
                let [name, peak, at, noise] = row;
                ui.colored_label(colour, name);
                ui.label(peak);
                ui.label(at);
                ui.label(noise);
                if let Some(then) = then {
                    ui.label(then);
                }
                ui.end_row();
            }
        });
}

fn plots_section(ui: &mut egui::Ui, run: &RunHandle, falling: &mut FallingTheory) {
    egui::CollapsingHeader::new("Plots")
        .default_open(true)
        .show(ui, |ui| {
            let h = run.history();
            let frame = run.frame();
            falling.update(
                frame.generation,
                run.case(),
                h,
                (frame.l0, frame.water_level),
            );
            // The window summary.json's noise figure uses: wider where the
            // steps are longer than the case's window (Live's 4 ms steps: 8 ms).
            let times: Vec<f64> = h.rows.iter().map(|r| r[0]).collect();
            let window = effective_width(&times, run.case().output.noise_window);
            // Every pressure probe: the wedge's face probes P1..P5 and the
            // case's own (a dam break's wall, a tank's bottom).
            let pressure: Vec<usize> = (1..h.columns.len())
                .filter(|&c| h.columns[c].ends_with("[Pa]"))
                .collect();
            // The wedge's force, for its plot and the table's last row.
            let force = h
                .column("wedge_fy")
                .map(|c| Smoothed::of(run, &times, c, window));
            // The case's length probes (a surge front, water levels); the
            // wedge's own lengths are its state, drawn below as its speed.
            let lengths = run.length_columns();
            if !pressure.is_empty() {
                ui.label(format!(
                    "Probe pressure [Pa] vs t [s]: raw (faint) and its {:.1} ms moving mean",
                    window * 1e3
                ));
                // Wagner's curves: once per run for a constant-speed entry,
                // along the record for a free fall.
                let wagner = if run.wagner().is_empty() {
                    &falling.probes[..]
                } else {
                    run.wagner()
                };
                if !run.wagner().is_empty() {
                    ui.label(
                        "dashed: Wagner's composite solution (1932), read as the probe reads, \
                         to the chine; on the force, Wagner's (orange) and the modified \
                         Logvinovich model's (green)",
                    );
                } else if !falling.force.is_empty() {
                    ui.label(
                        "dashed: Wagner's composite solution (1932) at this fall's own depth, \
                         speed and its rate (the added mass's term with it), read as the \
                         probe reads, to the chine; on the force, Wagner's (orange)",
                    );
                }
                let buckets = plot_runs(ui.available_width());
                let mut figures: Vec<(String, NoiseFigure)> = Vec::new();
                // A probe's faint raw line, its moving mean and its Wagner
                // line share its name, so one legend entry shows (and
                // hides) all three; the entry takes the colour of the last
                // drawn, the probe's own, where egui_plot's default would
                // grey it for the faint line's different alpha. The entries
                // keep the case's probe order (P1..P5, a wall's sensors from
                // the floor up), not the names' alphabetical one. The legend
                // sits top left: the newest samples are at the right edge,
                // and before impact the lines lie along the bottom.
                Plot::new("pressure")
                    .height(125.0)
                    .legend(
                        Legend::default()
                            .position(Corner::LeftTop)
                            .color_conflict_handling(ColorConflictHandling::PickLast)
                            .follow_insertion_order(true),
                    )
                    .show(ui, |plot| {
                        for (k, &c) in pressure.iter().enumerate() {
                            let name = h.columns[c].trim_end_matches("[Pa]").to_string();
                            let signal = Smoothed::of(run, &times, c, window);
                            signal.draw(plot, &times, &name, k, buckets);
                            figures.push((name.clone(), signal.figure));
                            if let Some((_, points)) = wagner.iter().find(|(col, _)| *col == c) {
                                plot.line(
                                    Line::new(name.as_str(), PlotPoints::from(points.clone()))
                                        .color(probe_colour(k))
                                        .style(LineStyle::dashed_loose())
                                        .width(1.5),
                                );
                            }
                        }
                    });
                probe_figures(ui, run, &figures, force.as_ref().map(|f| &f.figure), window);
            }
            if !lengths.is_empty() {
                ui.label("Probe lengths [m] vs t [s]: surge fronts and water levels");
                let buckets = plot_runs(ui.available_width());
                Plot::new("lengths")
                    .height(100.0)
                    .legend(Legend::default().position(Corner::LeftTop))
                    .show(ui, |plot| {
                        for (k, &c) in lengths.iter().enumerate() {
                            let name = h.columns[c].trim_end_matches("[m]").to_string();
                            let points = series(run, &times, c, buckets);
                            plot.line(
                                Line::new(name, PlotPoints::from(points)).color(probe_colour(k)),
                            );
                        }
                    });
            }
            // Velocity and force side by side, to keep the panel short.
            ui.columns(2, |cols| {
                for (ui, (prefix, title)) in cols.iter_mut().zip([
                    ("wedge_v", "Wedge v [m/s]"),
                    ("wedge_fy", "Fluid force Fy [N/m]"),
                ]) {
                    if let Some(c) = h.column(prefix) {
                        ui.label(title);
                        let buckets = plot_runs(ui.available_width());
                        // A constant-speed entry's lines, or a free fall's
                        // Wagner force along its record.
                        let constant = run.force_theory();
                        let theory: Vec<(&str, &[[f64; 2]])> = constant
                            .iter()
                            .map(|(name, points)| (*name, points.as_slice()))
                            .chain(
                                (constant.is_empty() && !falling.force.is_empty())
                                    .then_some(("Wagner", falling.force.as_slice())),
                            )
                            .collect();
                        Plot::new(prefix).height(100.0).show(ui, |plot| {
                            if let (true, Some(force)) = (prefix == "wedge_fy", &force) {
                                force.draw(plot, &times, prefix, 0, buckets);
                                for (k, (name, points)) in theory.iter().enumerate() {
                                    plot.line(
                                        Line::new(*name, PlotPoints::from(points.to_vec()))
                                            .color(probe_colour(k + 1))
                                            .style(LineStyle::dashed_loose())
                                            .width(1.5),
                                    );
                                }
                            } else {
                                let points = series(run, &times, c, buckets);
                                plot.line(Line::new(prefix, PlotPoints::from(points)));
                            }
                        });
                    }
                }
            });
        });
}

fn files_section(ui: &mut egui::Ui, p: &mut PanelParams, state: &mut PanelState) {
    egui::CollapsingHeader::new("Files")
        .default_open(true)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                if ui.button("Export probes…").clicked() {
                    export_probes(&p.run.0, state);
                }
                if ui.button("Open case…").clicked() {
                    open_case(p, state);
                }
                if ui.button("Save case…").clicked() {
                    save_case(&p.run.0, state);
                }
            });
            ui.separator();
            let was = state.vtk_enabled;
            let interval_set = ui
                .horizontal(|ui| {
                    ui.checkbox(&mut state.vtk_enabled, "VTK snapshots every");
                    let r = ui.add(
                        egui::DragValue::new(&mut state.vtk_interval)
                            .range(1e-4..=1.0)
                            .speed(0.001)
                            .suffix(" s"),
                    );
                    r.drag_stopped() || r.lost_focus()
                })
                .inner;
            if interval_set && was && state.vtk_enabled {
                start_vtk(&p.run.0, state);
            }
            ui.horizontal(|ui| {
                let folder = state
                    .vtk_dir
                    .as_deref()
                    .map_or("no folder".to_string(), |d| d.display().to_string());
                if ui.button("Folder…").clicked()
                    && let Some(dir) = dialog(state, || rfd::FileDialog::new().pick_folder())
                {
                    state.vtk_dir = Some(dir);
                    if state.vtk_enabled {
                        start_vtk(&p.run.0, state);
                    }
                }
                ui.label(folder);
            });
            if state.vtk_enabled && !was {
                if state.vtk_dir.is_none() {
                    state.vtk_dir = dialog(state, || rfd::FileDialog::new().pick_folder());
                }
                start_vtk(&p.run.0, state);
            } else if !state.vtk_enabled && was {
                p.run.apply(Run::stop_vtk);
            }
            let frame = p.run.frame();
            if let Some(dir) = &frame.vtk_dir {
                ui.label(format!(
                    "{} files written to {} (numbered from 0 after each rebuild)",
                    frame.vtk_files,
                    dir.display()
                ));
            }
        });
}

/// Runs a blocking file dialog. `None` back at once most likely means no
/// dialog could be shown (no desktop portal, no zenity): say so.
fn dialog<T>(state: &mut PanelState, show: impl FnOnce() -> Option<T>) -> Option<T> {
    let started = std::time::Instant::now();
    let chosen = show();
    if chosen.is_none() && started.elapsed() < std::time::Duration::from_millis(300) {
        state.message = Some((
            "No file dialog could be opened: install xdg-desktop-portal (with a \
             backend) or zenity."
                .into(),
            true,
        ));
    }
    chosen
}

fn start_vtk(run: &RunHandle, state: &mut PanelState) {
    let Some(dir) = state.vtk_dir.clone() else {
        state.vtk_enabled = false;
        state.message = Some(("VTK snapshots need a folder".into(), true));
        return;
    };
    let interval = state.vtk_interval;
    // Started between two steps; the answer is polled each frame.
    state.vtk_reply = Some(Mutex::new(run.apply_with_reply(move |run| {
        run.append_vtk_to(&dir, interval)
            .map(|()| Some(format!("VTK snapshots to {}", dir.display())))
            .map_err(|e| e.to_string())
    })));
}

fn export_probes(run: &RunHandle, state: &mut PanelState) {
    let Some(path) = dialog(state, || {
        rfd::FileDialog::new()
            .add_filter("CSV", &["csv"])
            .set_file_name("probes.csv")
            .save_file()
    }) else {
        return;
    };
    state.message = Some(match run.history().export_csv(&path) {
        Ok(()) => (
            format!(
                "{} rows written to {}",
                run.history().rows.len(),
                path.display()
            ),
            false,
        ),
        Err(e) => (e.to_string(), true),
    });
}

fn open_case(p: &mut PanelParams, state: &mut PanelState) {
    let Some(path) = dialog(state, || {
        rfd::FileDialog::new()
            .add_filter("Case (TOML)", &["toml"])
            .pick_file()
    }) else {
        return;
    };
    match CaseFile::load(&path, &[]) {
        Ok(case) => {
            state.message = Some((format!("opened {}", path.display()), false));
            state.case_surface = None;
            p.commands.write(SimCommand::Load {
                case: Box::new(case),
                source: path.display().to_string(),
            });
        }
        // The running scene stays.
        Err(e) => state.message = Some((e.to_string(), true)),
    }
}

/// Writes `text` to `path`, naming the file in the error.
fn write_text(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn save_case(run: &RunHandle, state: &mut PanelState) {
    let name = format!("{}.toml", run.case().case.name);
    let Some(path) = dialog(state, || {
        rfd::FileDialog::new()
            .add_filter("Case (TOML)", &["toml"])
            .set_file_name(name)
            .save_file()
    }) else {
        return;
    };
    let case = state.case_with_live(run);
    state.message = Some(match write_text(&path, &case.to_toml()) {
        Ok(()) => (format!("saved {}", path.display()), false),
        Err(e) => (e, true),
    });
}

/// The colour bar, bottom of the scene area: gradient, range and unit.
fn colour_bar(ctx: &egui::Context, colours: &ColourSettings, panel_width: f32) {
    let screen = ctx.content_rect();
    let width = ((screen.width() - panel_width) * 0.6).clamp(200.0, 600.0);
    let left = panel_width + 0.5 * (screen.width() - panel_width - width);
    let top = screen.bottom() - COLOUR_BAR_HEIGHT + 8.0;
    egui::Area::new("colour_bar".into())
        .fixed_pos(egui::pos2(left, top))
        .interactable(false)
        .show(ctx, |ui| {
            let field = colours.field;
            let bar = egui::Rect::from_min_size(ui.cursor().min, egui::vec2(width, 18.0));
            let painter = ui.painter();
            let segments = 64;
            for k in 0..segments {
                let t0 = k as f32 / segments as f32;
                let t = if field == ColourField::FreeSurface {
                    if t0 < 0.5 { 0.25 } else { 1.0 }
                } else {
                    (k as f64 + 0.5) / segments as f64
                };
                let [r, g, b] = viridis(t).map(|c| (c * 255.0).round() as u8);
                let rect = egui::Rect::from_min_max(
                    egui::pos2(bar.left() + t0 * width, bar.top()),
                    egui::pos2(
                        bar.left() + (k + 1) as f32 / segments as f32 * width + 0.5,
                        bar.bottom(),
                    ),
                );
                painter.rect_filled(rect, 0.0, egui::Color32::from_rgb(r, g, b));
            }
            ui.allocate_rect(bar, egui::Sense::hover());
            let text = egui::Color32::from_gray(230);
            ui.horizontal(|ui| {
                ui.set_width(width);
                if field == ColourField::FreeSurface {
                    ui.colored_label(text, "interior");
                    ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                        ui.colored_label(text, "free surface");
                    });
                } else {
                    let (lo, hi) = colours.shown_range;
                    let unit = field.unit();
                    ui.colored_label(text, bar_end(lo, unit));
                    ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                        ui.colored_label(text, bar_end(hi, unit));
                        ui.centered_and_justified(|ui| {
                            ui.colored_label(text, field.label());
                        });
                    });
                }
            });
        });
}

/// A colour bar's end: a pressure as the probe table gives it ([`pascals`]),
/// anything else to three figures, with its unit.
fn bar_end(v: f64, unit: &str) -> String {
    if unit == "Pa" {
        return pascals(v);
    }
    let number = if v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-2) {
        format!("{v:.2e}")
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    };
    if unit.is_empty() || unit == "-" {
        number
    } else {
        format!("{number} {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probe_pressures_are_scaled_by_the_impact_or_the_still_water() {
        // A wedge that hit the water at 1 m/s: q = ½ρV² = 500 Pa.
        assert_eq!(
            pressure_scale(true, Some(1.0), 1000.0, 9810.0, 0.5),
            Some((500.0, "q"))
        );
        // Still in the air, or held still: the still water's ρgH.
        assert_eq!(
            pressure_scale(true, None, 1000.0, 9810.0, 0.5),
            Some((4905.0, "ρgH"))
        );
        assert_eq!(
            pressure_scale(true, Some(0.0), 1000.0, 9810.0, 0.5),
            Some((4905.0, "ρgH"))
        );
        // A tank or a dam break: ρgH; no water, no scale.
        assert_eq!(
            pressure_scale(false, None, 1000.0, 9810.0, 0.6),
            Some((9810.0 * 0.6, "ρgH"))
        );
        assert_eq!(pressure_scale(false, None, 1000.0, 9810.0, 0.0), None);
    }

    #[test]
    fn the_panel_says_what_a_drop_should_give() {
        let mut d = DropRequest::default();
        // The source paper's drop: 0.99 m/s, q = ρgh = 490.5 Pa; at 45° the
        // face's Wagner pressure behind the root (π cot β = 3.14 q) exceeds
        // the root's (2.47 q).
        assert_eq!(
            drop_expectation(&d, 9.81, 1000.0).unwrap(),
            "hits the water at √(2gh) = 0.99 m/s; q = ½ρV² = 491 Pa; \
             Wagner (constant speed): Cp 2.47 at the spray root, up to 3.14 behind it, 1.54 kPa"
        );
        d.deadrise_deg = 60.0;
        assert_eq!(
            drop_expectation(&d, 9.81, 1000.0).unwrap(),
            "hits the water at √(2gh) = 0.99 m/s; q = ½ρV² = 491 Pa"
        );
        d.motion = MotionType::ConstantVelocity;
        d.deadrise_deg = 30.0;
        assert!(
            drop_expectation(&d, 9.81, 1000.0)
                .unwrap()
                .starts_with("enters at 1.00 m/s; q = ½ρV² = 500 Pa; Wagner's peak Cp 7.40")
        );
        d.velocity = 0.0;
        assert_eq!(drop_expectation(&d, 9.81, 1000.0), None);
        d.motion = MotionType::Fixed;
        assert_eq!(drop_expectation(&d, 9.81, 1000.0), None);
        d.motion = MotionType::FreeFall;
        d.drop_height = 0.0;
        assert_eq!(drop_expectation(&d, 9.81, 1000.0), None);
    }

    #[test]
    fn a_figure_row_gives_the_peak_its_time_and_the_noise_in_both_units() {
        let f = NoiseFigure {
            window: 2e-3,
            noise: 59.3,
            smoothed_max: 3302.3,
            time_of_smoothed_max: 0.121,
            smoothed_min: -10.0,
        };
        assert_eq!(
            figure_row("P1", "Pa", &f, Some((490.5, "q"))),
            [
                "P1".to_string(),
                "3.30 kPa (6.73 q)".to_string(),
                "0.121 s".to_string(),
                "0.12 q".to_string()
            ]
        );
        assert_eq!(figure_row("P1", "Pa", &f, None)[1], "3.30 kPa");
        assert_eq!(figure_row("P1", "Pa", &f, None)[3], "59 Pa");
        let force = NoiseFigure {
            noise: 8.7,
            smoothed_max: 672.8,
            ..f
        };
        assert_eq!(
            figure_row("force", "N/m", &force, Some((490.5, "q")))[1..],
            [
                "673 N/m".to_string(),
                "0.121 s".to_string(),
                "9 N/m".to_string()
            ]
        );
        assert_eq!(pascals(12_345.0), "12.3 kPa");
        assert_eq!(pascals(-512.4), "-512 Pa");
        // The colour bar: the pressure range as the table has it, no
        // hundredths of a pascal.
        assert_eq!(bar_end(4893.68, "Pa"), "4.89 kPa");
        assert_eq!(bar_end(0.0, "Pa"), "0 Pa");
        assert_eq!(bar_end(1.234, "m/s"), "1.23 m/s");
        assert_eq!(bar_end(0.97, "-"), "0.97");
    }
}
