//! Case files: TOML (serde) → validated parameters → generated particles.
//!
//! All validation lives here. Errors name the key, the value and what is allowed.

mod build;
mod overrides;

use serde::{Deserialize, Serialize};

pub use build::{Scene, build_scene};
pub use overrides::apply_override;

/// One of the sandbox's speed-versus-accuracy presets: the spacing, the
/// Courant number, the pressure-solve tolerance and the largest time step
/// it sets, and for Live the free-surface condition.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Preset {
    /// `--preset` name.
    pub name: &'static str,
    /// Label in the panel.
    pub label: &'static str,
    /// What `mps-lab --bench-accuracy` measured for it on the 45° drop to
    /// 0.5 s (2 threads, the 2-core machine of docs/benchmarks.md): real-time
    /// factor, and the mean force and smoothed probe peaks against Fine.
    pub measured: &'static str,
    /// `solver.l0`, m.
    pub l0: f64,
    /// `solver.courant`.
    pub courant: f64,
    /// `solver.ppe_tolerance`.
    pub ppe_tolerance: f64,
    /// `solver.max_dt`, s.
    pub max_dt: f64,
    /// `solver.surface_condition`, where the preset sets it (else the
    /// case's own).
    pub surface_condition: Option<crate::mps::SurfaceCondition>,
}

impl Preset {
    /// The `--set` overrides the preset stands for.
    pub fn overrides(&self) -> Vec<String> {
        vec![
            format!("solver.l0={}", self.l0),
            format!("solver.courant={}", self.courant),
            format!("solver.ppe_tolerance={:e}", self.ppe_tolerance),
            format!("solver.max_dt={:e}", self.max_dt),
        ]
        .into_iter()
        .chain(self.surface_condition.map(|c| {
            // The name the case file uses (the enum's serde name).
            let name = serde_json::to_value(c).expect("a unit variant serializes");
            format!(
                "solver.surface_condition={}",
                name.as_str().expect("a unit variant is a string")
            )
        }))
        .collect()
    }

    /// Whether `solver` is set as this preset sets it.
    pub fn matches(&self, solver: &crate::mps::SolverSettings) -> bool {
        (solver.l0 - self.l0).abs() < 1e-12
            && (solver.courant - self.courant).abs() < 1e-12
            && (solver.ppe_tolerance / self.ppe_tolerance - 1.0).abs() < 1e-9
            && (solver.max_dt / self.max_dt - 1.0).abs() < 1e-9
            && self
                .surface_condition
                .is_none_or(|c| c == solver.surface_condition)
    }

    /// Sets `solver` as this preset does, for the panel, where presets are
    /// chosen one after another on the running case: `saved` keeps the
    /// case's own surface condition while a preset that sets one (Live)
    /// has replaced it, and a preset that does not set it puts it back.
    pub fn apply_to(
        &self,
        solver: &mut crate::mps::SolverSettings,
        saved: &mut Option<crate::mps::SurfaceCondition>,
    ) {
        solver.l0 = self.l0;
        solver.courant = self.courant;
        solver.ppe_tolerance = self.ppe_tolerance;
        solver.max_dt = self.max_dt;
        match self.surface_condition {
            Some(condition) => {
                saved.get_or_insert(solver.surface_condition);
                solver.surface_condition = condition;
            }
            None => {
                if let Some(own) = saved.take() {
                    solver.surface_condition = own;
                }
            }
        }
    }

    /// The preset called `name`.
    pub fn named(name: &str) -> Option<&'static Preset> {
        PRESETS.iter().find(|p| p.name == name)
    }
}

/// The sandbox's presets, fastest first (`--preset NAME`, the panel's
/// accuracy box). Chosen from the trade table (`docs/trade.md`): on the dam
/// break and the 30° wedge the PPE tolerance moved the cost, not the
/// answer, and Courant 0.4 cost least at the coarse spacing with the same
/// error as 0.2 (those sweeps ran with `max_dt` = 2 ms; at 1 ms the cap,
/// not the Courant number, sets the step). Live caps Δt at 4 ms, which
/// falling and a slow entry reach and a fast one does not (Courant 0.4
/// sets it): the one preset that runs the 45° drop in real time here.
/// Live also keeps free-surface particles in the pressure equation (the
/// soft condition): at its spacing and step that lowers the probe noise
/// from 0.11-1.38 to 0.07-0.25 q and brings its peaks, on means over 25
/// starts, from +20..+27 % to -9..+14 % of Fine's as it was before the case
/// damped its ringing, -8..+17 % of the damped Fine's three starts (which
/// the soft condition moves by under 4 %) and -5..+19 % of Fine run from
/// the same 25 starts; at a 1-2 ms step the soft condition's peaks rise
/// again, and no other solver key near Live's takes every probe within
/// 15 % (docs/benchmarks.md, "Live against Fine"). `mps-lab
/// --bench-accuracy` measures each on the 45° drop.
pub const PRESETS: [Preset; 4] = [
    Preset {
        name: "live",
        label: "Live: l0 = 0.02 m, Courant 0.4, tolerance 1e-3, Δt ≤ 4 ms, soft surface",
        measured: "1.2-4× real time here (2 threads; the host's speed moves by up to 3× between days); force +2.2% of Fine, P1..P5 peaks -5..+19% of Fine's on means over 25 starts, Fine run from the same starts (both over 8 ms; the bar is 15%), probe noise 0.07-0.25 q",
        l0: 0.02,
        courant: 0.4,
        ppe_tolerance: 1e-3,
        max_dt: 4e-3,
        surface_condition: Some(crate::mps::SurfaceCondition::Soft),
    },
    Preset {
        name: "balanced",
        label: "Balanced: l0 = 0.015 m, Courant 0.2, tolerance 1e-3",
        measured: "0.20-0.68× real time; force +1.7% of Fine, P1..P5 peaks +18..+51% on means over 9 starts (+11..+59% in one run), probe noise 0.08-0.26 q",
        l0: 0.015,
        courant: 0.2,
        ppe_tolerance: 1e-3,
        max_dt: 1e-3,
        surface_condition: None,
    },
    Preset {
        name: "paper",
        label: "Paper: l0 = 0.01 m, Courant 0.2, tolerance 1e-6",
        measured: "0.09-0.27× real time; force +0.6% of Fine, P1..P5 peaks -3..+26% on means over 9 starts (+1..+60% in one run), probe noise 0.06-0.40 q",
        l0: 0.01,
        courant: 0.2,
        ppe_tolerance: 1e-6,
        max_dt: 1e-3,
        surface_condition: None,
    },
    Preset {
        name: "fine",
        label: "Fine: l0 = 0.005 m, Courant 0.2, tolerance 1e-6 (slow)",
        measured: "0.010-0.033× real time; the reference the others are measured against, probe noise 0.15-0.34 q",
        l0: 0.005,
        courant: 0.2,
        ppe_tolerance: 1e-6,
        max_dt: 1e-3,
        surface_condition: None,
    },
];

/// Most cells of the tank's `l0` lattice a case may have (about as many
/// particles at most, some gigabytes of memory): a larger one is refused
/// before any particle is made.
pub const MAX_LATTICE_CELLS: f64 = 1e7;

/// The default case, embedded in the binary: the source paper's 45° wedge drop.
pub const DEFAULT_CASE: &str = include_str!("../../cases/wedge45_drop.toml");
/// File name shown for the embedded default case.
pub const DEFAULT_CASE_NAME: &str = "cases/wedge45_drop.toml (embedded)";

/// Every shipped case, embedded in the binary: its path in the repository
/// (`cases/NAME.toml`) and its text. A sweep file may name one as its base
/// without the file being on disk.
pub const SHIPPED_CASES: [(&str, &str); 6] = [
    (
        "cases/dam_break.toml",
        include_str!("../../cases/dam_break.toml"),
    ),
    (
        "cases/dam_break_marrone.toml",
        include_str!("../../cases/dam_break_marrone.toml"),
    ),
    (
        "cases/hydrostatic.toml",
        include_str!("../../cases/hydrostatic.toml"),
    ),
    (
        "cases/wedge30_constant_velocity.toml",
        include_str!("../../cases/wedge30_constant_velocity.toml"),
    ),
    (
        "cases/wedge45_archimedes.toml",
        include_str!("../../cases/wedge45_archimedes.toml"),
    ),
    ("cases/wedge45_drop.toml", DEFAULT_CASE),
];

/// The text of a shipped case named `cases/NAME.toml`, `NAME.toml` or `NAME`.
pub fn shipped_case(name: &str) -> Option<(&'static str, &'static str)> {
    let stem = name
        .trim_start_matches("./")
        .trim_start_matches("cases/")
        .trim_end_matches(".toml");
    SHIPPED_CASES
        .iter()
        .find(|(path, _)| path.trim_start_matches("cases/").trim_end_matches(".toml") == stem)
        .copied()
}

/// Why a case could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// The file could not be read.
    #[error("cannot read case file {path}: {source}")]
    Read {
        /// File path.
        path: String,
        /// I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{file}: not valid TOML: {message}")]
    Syntax {
        /// File name.
        file: String,
        /// Parser message, with line and column.
        message: String,
    },
    /// A key is unknown, missing or of the wrong type.
    #[error("{file}: key `{key}`: {message}")]
    Key {
        /// File name.
        file: String,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is outside its allowed range.
    #[error("{file}: `{key}` = {value} is out of range: allowed {allowed}")]
    Range {
        /// File name.
        file: String,
        /// Dotted key path.
        key: String,
        /// The value given.
        value: String,
        /// The allowed range, in words.
        allowed: String,
    },
    /// Values are each valid but do not fit together (a block outside the tank, say).
    #[error("{file}: `{key}`: {message}")]
    Geometry {
        /// File name.
        file: String,
        /// Dotted key path.
        key: String,
        /// What does not fit.
        message: String,
    },
    /// A `--set key=value` override could not be applied.
    #[error("--set {assignment}: {message}")]
    Override {
        /// The override as given.
        assignment: String,
        /// What is wrong.
        message: String,
    },
}

/// A whole case file. Every length in m, time in s, angle in degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseFile {
    /// `[case]`: name and duration.
    pub case: CaseSection,
    /// `[fluid]`: fluid properties.
    #[serde(default)]
    pub fluid: FluidSection,
    /// `[solver]`: spacing and numerical settings.
    pub solver: SolverSection,
    /// `[tank]`: the open-topped tank.
    pub tank: TankSection,
    /// `[[fluid_block]]`: rectangles of fluid.
    #[serde(default, rename = "fluid_block", skip_serializing_if = "Vec::is_empty")]
    pub fluid_blocks: Vec<FluidBlock>,
    /// `[[probe]]`: fixed probes.
    #[serde(default, rename = "probe", skip_serializing_if = "Vec::is_empty")]
    pub probes: Vec<ProbeSection>,
    /// `[wedge]`: an optional rigid wedge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wedge: Option<WedgeSection>,
    /// `[output]`: what the runner writes besides probes.
    #[serde(default)]
    pub output: OutputSection,
}

/// `[case]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CaseSection {
    /// Case name, written to the summary.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Simulated time to run, s.
    pub end_time: f64,
}

/// `[fluid]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidSection {
    /// Density ρ, kg/m³.
    pub density: f64,
    /// Kinematic viscosity ν, m²/s (0: inviscid).
    pub kinematic_viscosity: f64,
    /// Gravitational acceleration g, m/s², acting along -y.
    pub gravity: f64,
    /// The water's pressure at t = 0: `zero` (the source paper's start, at
    /// rest and unloaded) or `hydrostatic` (`ρ g` times the depth below its
    /// lattice column's top, with the column compressed as the equation of
    /// state of `solver.sound_speed` says; docs/pressure.md).
    pub initial_pressure: InitialPressure,
}

impl Default for FluidSection {
    fn default() -> Self {
        Self {
            density: 1000.0,
            kinematic_viscosity: 0.0,
            gravity: 9.81,
            initial_pressure: InitialPressure::Zero,
        }
    }
}

/// `[fluid] initial_pressure`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialPressure {
    /// Every particle starts at `P = 0`: gravity loads the column in the
    /// first steps (with an artificial sound speed it then rings at `4H/c`).
    Zero,
    /// Each fluid particle starts at `ρ g (h_top - h)` of its lattice column
    /// and the column is pre-compressed to match (see
    /// `case::build::start_hydrostatic`).
    Hydrostatic,
}

/// `[solver]`: `l0` and the method's settings, the solver's own struct
/// (one copy of each setting; defaults and units in its field docs).
pub type SolverSection = crate::mps::SolverSettings;

/// `[tank]`: inner bottom-left corner at the origin, open top.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TankSection {
    /// Inner width, m (rounded to whole spacings).
    pub width: f64,
    /// Wall height, m (rounded to whole spacings).
    pub height: f64,
    /// Wall layers in the pressure equation.
    #[serde(default = "one")]
    pub wall_layers: usize,
    /// Dummy layers outside them (number density only).
    #[serde(default = "two")]
    pub dummy_layers: usize,
}

fn one() -> usize {
    1
}
fn two() -> usize {
    2
}

/// `[[fluid_block]]`: a rectangle filled on the lattice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    /// Left edge, m.
    pub x_min: f64,
    /// Right edge, m.
    pub x_max: f64,
    /// Bottom edge, m.
    pub y_min: f64,
    /// Top edge, m.
    pub y_max: f64,
}

/// What a fixed probe measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeType {
    /// Pressure at `position`.
    Pressure,
    /// Furthest fluid particle along x from the tank's left wall.
    SurgeFront,
    /// Water height at `x`.
    WaterHeight,
    /// RMS deviation of the interior fluid's pressure from the still-water
    /// `ρ g (H - y)`, Pa, `H` the water level (`hydrostatic` sweeps score it).
    HydrostaticDeviation,
}

/// `[[probe]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSection {
    /// Column name in `probes.csv`.
    pub name: String,
    /// `pressure`, `surge_front`, `water_height` or `hydrostatic_deviation`.
    pub kind: ProbeType,
    /// `[x, y]`, m (pressure probes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 2]>,
    /// x, m (water-height probes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
}

/// How the wedge moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionType {
    /// Gravity plus the fluid's vertical force.
    FreeFall,
    /// Prescribed entry speed.
    ConstantVelocity,
    /// Held in place.
    Fixed,
}

/// `[wedge]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WedgeSection {
    /// Deadrise angle β, degrees (5 to 85).
    pub deadrise_deg: f64,
    /// Breadth across the top, m.
    pub breadth: f64,
    /// Keel's horizontal position, m.
    pub keel_x: f64,
    /// Keel height above the still-water level at the start, m (negative: immersed).
    pub drop_height: f64,
    /// `free_fall`, `constant_velocity` or `fixed`.
    pub motion: MotionType,
    /// Falling mass per metre of span, kg/m (free fall).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_per_metre: Option<f64>,
    /// Downward entry speed, m/s (constant velocity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<f64>,
    /// Downward speed when the keel reaches the water, m/s (free fall; default: from rest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impact_velocity: Option<f64>,
    /// Pressure probes P1..Pn: distances along the right face from the keel, m.
    #[serde(default)]
    pub probe_distances: Vec<f64>,
    /// Interior particle layers behind the surface layer.
    #[serde(default = "two")]
    pub interior_layers: usize,
}

/// `[output]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Interval between VTK particle snapshots, s (0: none).
    pub vtk_interval: f64,
    /// Width of the centred moving mean behind the noise figures of
    /// `summary.json` and the panel's smoothed plots, s.
    pub noise_window: f64,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            vtk_interval: 0.0,
            noise_window: 2e-3,
        }
    }
}

impl CaseFile {
    /// Reads and validates a case file, applying `key=value` overrides.
    pub fn load(path: &std::path::Path, overrides: &[String]) -> Result<Self, CaseError> {
        let text = std::fs::read_to_string(path).map_err(|source| CaseError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), overrides)
    }

    /// Parses and validates case text; `file` names it in errors.
    pub fn parse(text: &str, file: &str, overrides: &[String]) -> Result<Self, CaseError> {
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let position = e.span().map_or(String::new(), |span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |k| k + 1) + 1;
                format!(" at line {line}, column {column}")
            });
            CaseError::Syntax {
                file: file.to_string(),
                message: format!("{}{position}", e.message()),
            }
        })?;
        for assignment in overrides {
            apply_override(&mut table, assignment)?;
        }
        let case: CaseFile =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = e.path().to_string();
                // The TOML deserializer appends "in `key`" on a new line: one line is enough.
                let message = e.into_inner().to_string();
                let message = message.lines().next().unwrap_or_default().to_string();
                CaseError::Key {
                    file: file.to_string(),
                    key,
                    message,
                }
            })?;
        case.validate(file)?;
        Ok(case)
    }

    /// The case as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks every value against its physical range.
    pub fn validate(&self, file: &str) -> Result<(), CaseError> {
        let v = Validator { file };
        v.range(
            "case.end_time",
            self.case.end_time,
            Bound::Above(0.0),
            Bound::AtMost(1000.0),
        )?;
        v.range(
            "fluid.density",
            self.fluid.density,
            Bound::Above(0.0),
            Bound::AtMost(1e5),
        )?;
        v.range(
            "fluid.kinematic_viscosity",
            self.fluid.kinematic_viscosity,
            Bound::AtLeast(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "fluid.gravity",
            self.fluid.gravity,
            Bound::AtLeast(0.0),
            Bound::AtMost(100.0),
        )?;
        let s = &self.solver;
        v.range("solver.l0", s.l0, Bound::Above(0.0), Bound::AtMost(1.0))?;
        v.range(
            "solver.courant",
            s.courant,
            Bound::Above(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.max_dt",
            s.max_dt,
            Bound::Above(0.0),
            Bound::AtMost(0.1),
        )?;
        v.range(
            "solver.radius_number_density",
            s.radius_number_density,
            Bound::AtLeast(1.5),
            Bound::AtMost(5.0),
        )?;
        v.range(
            "solver.radius_laplacian",
            s.radius_laplacian,
            Bound::AtLeast(1.5),
            Bound::AtMost(6.0),
        )?;
        v.range(
            "solver.surface_threshold",
            s.surface_threshold,
            Bound::Above(0.0),
            Bound::Below(1.0),
        )?;
        v.range(
            "solver.solid_surface_threshold",
            s.solid_surface_threshold,
            Bound::Above(0.0),
            Bound::Below(1.0),
        )?;
        v.range(
            "solver.ppe_tolerance",
            s.ppe_tolerance,
            Bound::Above(0.0),
            Bound::Below(1.0),
        )?;
        v.range(
            "solver.ppe_max_iterations",
            s.ppe_max_iterations as f64,
            Bound::AtLeast(1.0),
            Bound::AtMost(100_000.0),
        )?;
        v.range(
            "solver.ppe_min_iterations",
            s.ppe_min_iterations as f64,
            Bound::AtLeast(0.0),
            Bound::AtMost(s.ppe_max_iterations as f64).of("solver.ppe_max_iterations"),
        )?;
        v.range(
            "solver.particle_shifting",
            s.particle_shifting,
            Bound::AtLeast(0.0),
            Bound::AtMost(6.0),
        )?;
        v.range(
            "solver.ppe_mic_relaxation",
            s.ppe_mic_relaxation,
            Bound::AtLeast(0.0),
            Bound::Below(1.0),
        )?;
        v.range(
            "solver.ppe_failure_residual",
            s.ppe_failure_residual,
            Bound::AtLeast(s.ppe_tolerance).of("solver.ppe_tolerance"),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.collision_distance",
            s.collision_distance,
            Bound::AtLeast(0.0),
            Bound::Below(1.0),
        )?;
        v.range(
            "solver.gradient_correction_min_fill",
            s.gradient_correction_min_fill,
            Bound::Above(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.restitution",
            s.restitution,
            Bound::AtLeast(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.sound_speed",
            s.sound_speed,
            Bound::AtLeast(0.0),
            Bound::AtMost(1e4),
        )?;
        v.range(
            "solver.acoustic_damping_time",
            s.acoustic_damping_time,
            Bound::AtLeast(0.0),
            Bound::AtMost(1.0),
        )?;
        if s.acoustic_damping_time > 0.0
            && !crate::mps::acoustic_damping_can_act(s.pressure_source, s.sound_speed)
        {
            let why = if s.sound_speed <= 0.0 {
                "needs solver.sound_speed > 0: incompressible water has no compression waves to damp"
            } else {
                "needs a rate-form solver.pressure_source (\"mixed\" or \"higher_order\"): the density source has no rate form to damp"
            };
            return Err(CaseError::Geometry {
                file: file.into(),
                key: "solver.acoustic_damping_time".into(),
                message: format!(
                    "{} s {why}; set it to 0 or change that key",
                    fmt_num(s.acoustic_damping_time)
                ),
            });
        }
        v.range(
            "solver.mixed_source_weight",
            s.mixed_source_weight,
            Bound::AtLeast(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.surface_centroid_offset",
            s.surface_centroid_offset,
            Bound::Above(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.source_relaxation",
            s.source_relaxation,
            Bound::Above(0.0),
            Bound::AtMost(1.0),
        )?;
        v.range(
            "solver.max_retries",
            s.max_retries as f64,
            Bound::AtLeast(0.0),
            Bound::AtMost(20.0),
        )?;
        v.range(
            "solver.max_step_displacement",
            s.max_step_displacement,
            Bound::Above(0.0),
            Bound::AtMost(100.0),
        )?;
        v.range(
            "solver.ppe_blocks",
            s.ppe_blocks as f64,
            Bound::AtLeast(1.0),
            Bound::AtMost(256.0),
        )?;
        v.range(
            "solver.threads",
            s.threads as f64,
            Bound::AtLeast(0.0),
            Bound::AtMost(1024.0),
        )?;
        let t = &self.tank;
        v.range(
            "tank.width",
            t.width,
            Bound::AtLeast(4.0 * s.l0).of("4 × solver.l0"),
            Bound::AtMost(100.0),
        )?;
        v.range(
            "tank.height",
            t.height,
            Bound::AtLeast(4.0 * s.l0).of("4 × solver.l0"),
            Bound::AtMost(100.0),
        )?;
        v.range(
            "tank.wall_layers",
            t.wall_layers as f64,
            Bound::AtLeast(1.0),
            Bound::AtMost(4.0),
        )?;
        v.range(
            "tank.dummy_layers",
            t.dummy_layers as f64,
            Bound::AtLeast(0.0),
            Bound::AtMost(8.0),
        )?;
        let lattice = (t.width / s.l0).round() * (t.height / s.l0).round();
        if lattice > MAX_LATTICE_CELLS {
            return Err(CaseError::Geometry {
                file: file.into(),
                key: "solver.l0".into(),
                message: format!(
                    "{} m makes a tank lattice of {lattice:.3e} cells (tank.width / solver.l0 × \
                     tank.height / solver.l0): allowed at most {MAX_LATTICE_CELLS:.0e}; \
                     raise solver.l0 or shrink the tank",
                    fmt_num(s.l0)
                ),
            });
        }
        if self.fluid_blocks.is_empty() {
            return Err(CaseError::Geometry {
                file: file.into(),
                key: "fluid_block".into(),
                message: "the case needs at least one [[fluid_block]]".into(),
            });
        }
        for (i, b) in self.fluid_blocks.iter().enumerate() {
            let key = |k: &str| format!("fluid_block[{i}].{k}");
            v.range(
                &key("x_min"),
                b.x_min,
                Bound::AtLeast(0.0),
                Bound::Below(t.width).of("tank.width"),
            )?;
            v.range(
                &key("x_max"),
                b.x_max,
                Bound::AtLeast(b.x_min + s.l0).of(key("x_min + solver.l0")),
                Bound::AtMost(t.width).of("tank.width"),
            )?;
            v.range(
                &key("y_min"),
                b.y_min,
                Bound::AtLeast(0.0),
                Bound::Below(t.height).of("tank.height"),
            )?;
            v.range(
                &key("y_max"),
                b.y_max,
                Bound::AtLeast(b.y_min + s.l0).of(key("y_min + solver.l0")),
                Bound::AtMost(t.height).of("tank.height"),
            )?;
        }
        for (i, p) in self.probes.iter().enumerate() {
            let key = |k: &str| format!("probe[{i}].{k}");
            match p.kind {
                ProbeType::Pressure => {
                    let Some([x, y]) = p.position else {
                        return Err(v.missing(
                            &key("position"),
                            "a pressure probe needs position = [x, y] in m",
                        ));
                    };
                    v.range(
                        &key("position[0]"),
                        x,
                        Bound::AtLeast(0.0),
                        Bound::AtMost(t.width).of("tank.width"),
                    )?;
                    v.range(
                        &key("position[1]"),
                        y,
                        Bound::AtLeast(0.0),
                        Bound::AtMost(t.height).of("tank.height"),
                    )?;
                }
                ProbeType::WaterHeight => {
                    let Some(x) = p.x else {
                        return Err(v.missing(&key("x"), "a water_height probe needs x in m"));
                    };
                    v.range(
                        &key("x"),
                        x,
                        Bound::AtLeast(0.0),
                        Bound::AtMost(t.width).of("tank.width"),
                    )?;
                }
                ProbeType::SurgeFront | ProbeType::HydrostaticDeviation => {}
            }
        }
        if let Some(w) = &self.wedge {
            v.range(
                "wedge.deadrise_deg",
                w.deadrise_deg,
                Bound::AtLeast(5.0),
                Bound::AtMost(85.0),
            )?;
            v.range(
                "wedge.breadth",
                w.breadth,
                Bound::AtLeast(4.0 * s.l0).of("4 × solver.l0"),
                Bound::AtMost(t.width).of("tank.width"),
            )?;
            v.range(
                "wedge.keel_x",
                w.keel_x,
                Bound::AtLeast(0.5 * w.breadth).of("wedge.breadth / 2"),
                Bound::AtMost(t.width - 0.5 * w.breadth).of("tank.width − wedge.breadth / 2"),
            )?;
            let height = 0.5 * w.breadth * w.deadrise_deg.to_radians().tan();
            v.range(
                "wedge.drop_height",
                w.drop_height,
                Bound::Above(-height).of(
                    "−(wedge.breadth / 2) tan(wedge.deadrise_deg), the chines at the water level",
                ),
                Bound::AtMost(2.0),
            )?;
            v.range(
                "wedge.interior_layers",
                w.interior_layers as f64,
                Bound::AtLeast(0.0),
                Bound::AtMost(8.0),
            )?;
            match w.motion {
                MotionType::FreeFall => {
                    let Some(m) = w.mass_per_metre else {
                        return Err(v.missing(
                            "wedge.mass_per_metre",
                            "free_fall needs the falling mass per metre of span, kg/m",
                        ));
                    };
                    v.range(
                        "wedge.mass_per_metre",
                        m,
                        Bound::Above(0.0),
                        Bound::AtMost(1e5),
                    )?;
                    if let Some(vi) = w.impact_velocity {
                        let from_rest = (2.0 * self.fluid.gravity * w.drop_height.max(0.0)).sqrt();
                        v.range(
                            "wedge.impact_velocity",
                            vi,
                            Bound::AtLeast(from_rest)
                                .of("sqrt(2 fluid.gravity wedge.drop_height), the speed of a fall from rest"),
                            Bound::AtMost(50.0),
                        )?;
                    }
                }
                MotionType::ConstantVelocity => {
                    let Some(speed) = w.velocity else {
                        return Err(v.missing(
                            "wedge.velocity",
                            "constant_velocity needs velocity, the downward entry speed in m/s",
                        ));
                    };
                    v.range(
                        "wedge.velocity",
                        speed,
                        Bound::AtLeast(0.0),
                        Bound::AtMost(50.0),
                    )?;
                }
                MotionType::Fixed => {}
            }
            let face = 0.5 * w.breadth / w.deadrise_deg.to_radians().cos();
            for (i, d) in w.probe_distances.iter().enumerate() {
                v.range(
                    &format!("wedge.probe_distances[{i}]"),
                    *d,
                    Bound::AtLeast(0.0),
                    Bound::AtMost(face)
                        .of("the face length, (wedge.breadth / 2) / cos(wedge.deadrise_deg)"),
                )?;
            }
        }
        v.range(
            "output.vtk_interval",
            self.output.vtk_interval,
            Bound::AtLeast(0.0),
            Bound::AtMost(1000.0),
        )?;
        v.range(
            "output.noise_window",
            self.output.noise_window,
            Bound::Above(0.0),
            Bound::AtMost(self.case.end_time).of("case.end_time"),
        )?;
        Ok(())
    }
}

/// One end of an allowed range.
#[derive(Clone, Debug)]
enum Bound {
    Above(f64),
    AtLeast(f64),
    Below(f64),
    AtMost(f64),
    /// A bound computed from other values, which the message names.
    Of(Box<Bound>, String),
}

impl Bound {
    /// This bound, computed as `expr` (e.g. `4 × solver.l0`): the message
    /// says where its number comes from.
    fn of(self, expr: impl Into<String>) -> Self {
        Self::Of(Box::new(self), expr.into())
    }

    fn split(self) -> (Self, Option<String>) {
        match self {
            Self::Of(bound, expr) => (*bound, Some(expr)),
            bound => (bound, None),
        }
    }
}

struct Validator<'a> {
    file: &'a str,
}

impl Validator<'_> {
    fn range(&self, key: &str, value: f64, low: Bound, high: Bound) -> Result<(), CaseError> {
        let (low, low_expr) = low.split();
        let (high, high_expr) = high.split();
        let ok_low = match low {
            Bound::Above(l) => value > l,
            Bound::AtLeast(l) => value >= l,
            _ => unreachable!("lower bound"),
        };
        let ok_high = match high {
            Bound::Below(h) => value < h,
            Bound::AtMost(h) => value <= h,
            _ => unreachable!("upper bound"),
        };
        if ok_low && ok_high && value.is_finite() {
            return Ok(());
        }
        let (low_value, low_text) = match low {
            Bound::Above(l) => (l, format!("{} < {key}", fmt_num(l))),
            Bound::AtLeast(l) => (l, format!("{} ≤ {key}", fmt_num(l))),
            _ => unreachable!("lower bound"),
        };
        let (high_value, high_text) = match high {
            Bound::Below(h) => (h, format!(" < {}", fmt_num(h))),
            Bound::AtMost(h) => (h, format!(" ≤ {}", fmt_num(h))),
            _ => unreachable!("upper bound"),
        };
        let sources: Vec<String> = [(low_value, low_expr), (high_value, high_expr)]
            .into_iter()
            .filter_map(|(bound, expr)| Some(format!("{} = {}", fmt_num(bound), expr?)))
            .collect();
        let mut allowed = format!("{low_text}{high_text}");
        if !sources.is_empty() {
            allowed += &format!(" ({})", sources.join("; "));
        }
        Err(CaseError::Range {
            file: self.file.into(),
            key: key.into(),
            value: fmt_num(value),
            allowed,
        })
    }

    fn missing(&self, key: &str, message: &str) -> CaseError {
        CaseError::Key {
            file: self.file.into(),
            key: key.into(),
            message: format!("missing: {message}"),
        }
    }
}

fn fmt_num(x: f64) -> String {
    let r = (x * 1e6).round() / 1e6;
    if r != 0.0 && (r.abs() < 1e-3 || r.abs() >= 1e6) {
        format!("{x:e}")
    } else {
        format!("{r}")
    }
}

#[cfg(test)]
mod preset_tests {
    use super::*;
    use crate::mps::{SolverSettings, SurfaceCondition};

    #[test]
    fn live_sets_the_soft_condition_and_the_next_preset_puts_the_case_own_back() {
        let live = Preset::named("live").expect("live");
        let paper = Preset::named("paper").expect("paper");
        let mut solver = SolverSettings::default();
        assert_eq!(solver.surface_condition, SurfaceCondition::Dirichlet);
        let mut saved = None;
        live.apply_to(&mut solver, &mut saved);
        assert_eq!(solver.surface_condition, SurfaceCondition::Soft);
        assert!(live.matches(&solver) && !paper.matches(&solver));
        // Live again keeps what the case had before the first Live.
        live.apply_to(&mut solver, &mut saved);
        assert_eq!(saved, Some(SurfaceCondition::Dirichlet));
        paper.apply_to(&mut solver, &mut saved);
        assert_eq!(solver.surface_condition, SurfaceCondition::Dirichlet);
        assert_eq!(saved, None);
        assert!(paper.matches(&solver) && !live.matches(&solver));
        assert_eq!(solver.l0, paper.l0);
        // On a case that is soft already, Paper leaves it soft.
        let mut soft = SolverSettings {
            surface_condition: SurfaceCondition::Soft,
            ..SolverSettings::default()
        };
        paper.apply_to(&mut soft, &mut None);
        assert_eq!(soft.surface_condition, SurfaceCondition::Soft);
        // The command line's overrides say the same.
        assert!(
            live.overrides()
                .contains(&"solver.surface_condition=soft".to_string())
        );
        assert!(
            !paper
                .overrides()
                .iter()
                .any(|o| o.starts_with("solver.surface_condition"))
        );
    }
}
