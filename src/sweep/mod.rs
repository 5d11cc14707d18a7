//! `mps-lab sweep FILE`: a grid of runs of one case, each scored against a
//! reference, tabulated against its cost (`docs/trade.md`).
//!
//! A sweep file (TOML) names a base case, fixed overrides, the keys to vary
//! and their values (every combination is a point), and the reference:
//!
//! ```toml
//! base = "../cases/dam_break.toml"   # relative to this file, or a shipped case
//! reference = "martin_moyce"         # hydrostatic | martin_moyce | wagner | fine
//! # finest = { "solver.l0" = 0.005 } # reference = "fine": the point scored against
//! # starts = ["height", "side"]      # [vary] entries that only move the start
//! # start_pattern = "checkerboard"   # grid (default) | checkerboard: half of them
//! # peak_window = 8e-3               # s, the starts table's peak smoothing
//!
//! [set]                              # fixed `--set` overrides
//! "solver.threads" = 1
//!
//! [vary]                             # the grid; the first key varies slowest
//! "solver.l0" = [0.005715, 0.0028575]
//! "solver.courant" = [0.1, 0.2]
//! # A table is one dimension whose keys step together (equal lengths):
//! # tank = { "tank.width" = [1.0, 1.4], "wedge.keel_x" = [0.5, 0.7] }
//! ```
//!
//! Each point runs headless into `DIR/points/<k>/` (`case.toml`,
//! `probes.csv`, `summary.json`); the sweep writes `DIR/sweep.csv` (a row
//! appended and flushed as each point ends), `DIR/sweep.md` and
//! `DIR/sweep.png`. A point whose folder holds a finished `summary.json`
//! (status `completed` or `failed: …`) for the same case is not run again.
//!
//! With `starts`, every combination of the other `[vary]` entries is a
//! group run from each start (the keel moved by fractions of a spacing,
//! say), and `DIR/starts.csv` and `DIR/starts.md` give each group's means
//! over its runs with their standard errors (`starts.rs`): one run's probe
//! peaks depend on where the particle lattice sits, so the mean over a
//! lattice period of starts is the figure to quote.

mod plot;
mod starts;

pub use starts::{RunFigures, Stat};

use std::fmt::Write as _;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::app::headless::{HeadlessError, HeadlessOptions, run_headless};
use crate::case::{CaseFile, SHIPPED_CASES, build_scene, shipped_case};
use crate::run::{ProbeHistory, is_noisy_quantity};
use crate::validation::{
    FineFigures, FineReference, MetricError, hydrostatic_error, logvinovich_force_theory,
    martin_moyce_front, rms, wagner_cp_theory, wagner_force_coefficient, wagner_probe_peaks,
    wedge_entry,
};

/// Why a sweep could not be read, run or collected.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file could not be read.
    #[error("cannot read sweep file {path}: {source}")]
    Read {
        /// File path.
        path: String,
        /// I/O error.
        source: std::io::Error,
    },
    /// The sweep file is not valid TOML.
    #[error("{file}: not valid TOML: {message}")]
    Syntax {
        /// File name.
        file: String,
        /// Parser message, with line and column.
        message: String,
    },
    /// A key of the sweep file is unknown, missing, of the wrong type, or
    /// names an override the base case does not take.
    #[error("{file}: key `{key}`: {message}")]
    Key {
        /// File name.
        file: String,
        /// The key (`vary."solver.l0"` for a varied one).
        key: String,
        /// What is wrong.
        message: String,
    },
    /// An output file or folder could not be written.
    #[error("cannot write {path}: {source}")]
    Output {
        /// File or folder.
        path: String,
        /// I/O error.
        source: std::io::Error,
    },
    /// A folder to collect from is not a sweep's output.
    #[error("{path}: {message}")]
    Collect {
        /// The folder.
        path: String,
        /// What is missing.
        message: String,
    },
}

/// What each point is scored against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reference {
    /// Still water: the `hydrostatic_deviation` probe (RMS of
    /// `P − ρg(H − y)` over the interior fluid) over the last 0.2 s, over ρgH.
    Hydrostatic,
    /// The dam-break surge front against Martin & Moyce, the clock
    /// anchored at Z = 1.44, T = 1.19: RMS relative error over T ≤ 3.
    MartinMoyce,
    /// A constant-velocity wedge entry: the force coefficient over
    /// 0.01..0.04 s after contact against the modified Logvinovich model's
    /// (`validation::logvinovich_force_theory`; Wagner's own overstates it
    /// at larger deadrise) and the face probes' smoothed peaks against
    /// Wagner's Cp_max; the error is the RMS of the two relative errors.
    Wagner,
    /// The point named by `finest`: relative differences of the impact
    /// speed, the mean force after impact, the smoothed force's peak and
    /// the smoothed probe peaks (RMS over the probes); the error is the RMS
    /// of the four. The finest point's peaks are smoothed over the scored
    /// point's window where that is wider (a coarser step's).
    Fine,
}

impl Reference {
    /// The error's definition, for tables.
    pub fn describe(self) -> &'static str {
        match self {
            Reference::Hydrostatic => {
                "mean RMS deviation of the interior fluid pressure from ρg(H−y) over the last 0.2 s, over ρgH"
            }
            Reference::MartinMoyce => {
                "RMS relative error of the surge front Z against Martin & Moyce (1952) at their 11 tabulated T in 1.19..2.98, clock anchored at Z = 1.44, T = 1.19"
            }
            Reference::Wagner => {
                "RMS of (a) the force coefficient F/(ρV³t) fitted over 0.01..0.04 s after contact against the modified Logvinovich model's (15.09 at 30°; Wagner's (π³/4)cot²β overstates it) and (b) the RMS relative error of the smoothed face-probe peaks against Wagner's Cp_max·½ρV²"
            }
            Reference::Fine => {
                "RMS of the relative differences from the finest point: impact speed, mean force after impact, peak of the smoothed force, smoothed probe peaks (RMS over probes), the finest point smoothed over each point's window where that is wider"
            }
        }
    }

    /// Names of the component columns, after `error`.
    fn components(self) -> &'static [&'static str] {
        match self {
            Reference::Hydrostatic => &[],
            Reference::MartinMoyce => &["front_max_error"],
            Reference::Wagner => &["force_coefficient", "force_error", "peak_error"],
            Reference::Fine => &[
                "impact_speed_diff",
                "mean_force_diff",
                "peak_force_diff",
                "peak_diff",
            ],
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSweep {
    base: String,
    reference: Reference,
    #[serde(default)]
    description: String,
    #[serde(default)]
    finest: Option<toml::Table>,
    #[serde(default)]
    set: toml::Table,
    vary: toml::Table,
    #[serde(default)]
    starts: Vec<String>,
    #[serde(default)]
    start_pattern: Option<StartPattern>,
    #[serde(default)]
    peak_window: Option<f64>,
}

/// Which combinations of the start dimensions run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartPattern {
    /// Every combination.
    Grid,
    /// The combinations whose start indices sum to an even number: half of
    /// the grid, spread evenly over it.
    Checkerboard,
}

/// One combination of the varied values.
#[derive(Clone, Debug)]
pub struct Point {
    /// Index in the grid, and the name of its folder under `points/`.
    pub index: usize,
    /// One value per varied key, in the file's order.
    pub values: Vec<toml::Value>,
    /// The validated case it runs.
    pub case: CaseFile,
}

/// A parsed, validated sweep file.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The sweep file, as given (for messages).
    pub file: String,
    /// Where the base case came from (a path, or a shipped case's name).
    pub base_source: String,
    /// The base case's text.
    pub base_text: String,
    /// What each point is scored against.
    pub reference: Reference,
    /// Free text.
    pub description: String,
    /// Fixed overrides, `key=value`.
    pub fixed: Vec<String>,
    /// The varied keys, slowest first.
    pub keys: Vec<String>,
    /// Every point, in grid order.
    pub points: Vec<Point>,
    /// For `reference = "fine"`: the index of the finest point.
    pub finest: Option<usize>,
    /// The `[vary]` entries that are starts (`starts`): each combination of
    /// the other entries runs from every start, and `starts.md` gives its
    /// means over them. Empty: no means over starts.
    pub starts: Vec<String>,
    /// Per varied key: whether it belongs to a start entry.
    pub start_keys: Vec<bool>,
    /// Which combinations of the starts run.
    pub start_pattern: StartPattern,
    /// The width the starts table smooths each probe's peak over, s
    /// (`peak_window`; each point's case's `output.noise_window` if not
    /// given). Either is widened to two steps where a run's steps are longer.
    pub peak_window: Option<f64>,
}

/// A value as `--set` takes it (TOML: strings quoted).
pub fn value_text(v: &toml::Value) -> String {
    v.to_string()
}

/// A value for tables: strings without quotes.
pub fn value_label(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(x) if *x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e5) => {
            format!("{x:e}")
        }
        other => other.to_string(),
    }
}

fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    match (a, b) {
        (toml::Value::Integer(i), toml::Value::Float(f))
        | (toml::Value::Float(f), toml::Value::Integer(i)) => *i as f64 == *f,
        _ => a == b,
    }
}

impl Sweep {
    /// Reads and checks a sweep file: every override is tried on the base
    /// case, so a key `--set` does not know fails here, naming it.
    pub fn load(path: &Path) -> Result<Self, SweepError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Read {
            path: file.clone(),
            source,
        })?;
        Self::parse(&text, &file, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses sweep text; `file` names it in errors, `dir` is the folder a
    /// relative `base` is taken from.
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Self, SweepError> {
        let key_error = |key: &str, message: String| SweepError::Key {
            file: file.to_string(),
            key: key.to_string(),
            message,
        };
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let position = e.span().map_or(String::new(), |span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                format!(" at line {line}")
            });
            SweepError::Syntax {
                file: file.to_string(),
                message: format!("{}{position}", e.message()),
            }
        })?;
        let raw: RawSweep =
            serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
                let key = e.path().to_string();
                let message = e.into_inner().to_string();
                let message = message.lines().next().unwrap_or_default().to_string();
                key_error(&key, message)
            })?;

        let candidate = dir.join(&raw.base);
        let (base_source, base_text) = if candidate.is_file() {
            let text = std::fs::read_to_string(&candidate).map_err(|source| SweepError::Read {
                path: candidate.display().to_string(),
                source,
            })?;
            (candidate.display().to_string(), text)
        } else if let Some((name, text)) = shipped_case(&raw.base) {
            (format!("{name} (embedded)"), text.to_string())
        } else {
            let shipped: Vec<&str> = SHIPPED_CASES.iter().map(|c| c.0).collect();
            return Err(key_error(
                "base",
                format!(
                    "no file {} and no shipped case of that name (shipped: {})",
                    candidate.display(),
                    shipped.join(", ")
                ),
            ));
        };

        let fixed: Vec<String> = raw
            .set
            .iter()
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect();
        let try_case = |overrides: &[String]| CaseFile::parse(&base_text, &base_source, overrides);
        for ((k, _), assignment) in raw.set.iter().zip(&fixed) {
            try_case(std::slice::from_ref(assignment))
                .map_err(|e| key_error(&format!("set.\"{k}\""), e.to_string()))?;
        }
        try_case(&fixed).map_err(|e| key_error("set", e.to_string()))?;

        if raw.vary.is_empty() {
            return Err(key_error(
                "vary",
                "name at least one key with a list of values, e.g. \"solver.l0\" = [0.02, 0.01]"
                    .into(),
            ));
        }
        // Each entry of [vary] is one dimension of the grid: a key with its
        // list of values, or a named group of keys whose lists have one
        // length and step together (the tank's width with the water's
        // extent and the wedge's position, say).
        let mut keys: Vec<String> = Vec::new();
        let mut values: Vec<Vec<toml::Value>> = Vec::new();
        let mut dimensions: Vec<Vec<usize>> = Vec::new();
        let mut dimension_names: Vec<String> = Vec::new();
        let value_list = |key: &str, v: &toml::Value| match v {
            toml::Value::Array(list) if !list.is_empty() => Ok(list.clone()),
            toml::Value::Array(_) => Err(key_error(key, "the list of values is empty".into())),
            _ => Err(key_error(
                key,
                format!(
                    "expected a list of values (or a table of lists that vary together), found {}",
                    v.type_str()
                ),
            )),
        };
        for (name, v) in &raw.vary {
            let members: Vec<(String, String, Vec<toml::Value>)> = match v {
                toml::Value::Table(group) => {
                    if group.is_empty() {
                        return Err(key_error(
                            &format!("vary.\"{name}\""),
                            "a group names at least one key with its list of values".into(),
                        ));
                    }
                    let mut members = Vec::new();
                    for (k, list) in group {
                        let key = format!("vary.\"{name}\".\"{k}\"");
                        members.push((k.clone(), key.clone(), value_list(&key, list)?));
                    }
                    let n = members[0].2.len();
                    if let Some((_, key, list)) = members.iter().find(|m| m.2.len() != n) {
                        return Err(key_error(
                            key,
                            format!(
                                "has {} values, but `{}` in the same group has {n}: a group's lists step together",
                                list.len(),
                                members[0].0
                            ),
                        ));
                    }
                    members
                }
                _ => {
                    let key = format!("vary.\"{name}\"");
                    vec![(name.clone(), key.clone(), value_list(&key, v)?)]
                }
            };
            for (k, key, _) in &members {
                if raw.set.contains_key(k) {
                    return Err(key_error(key, "is also a fixed override in [set]".into()));
                }
                if keys.contains(k) {
                    return Err(key_error(key, "is varied twice".into()));
                }
            }
            // Each step of the dimension on the base case (a group's
            // members together: the water must fit the tank it comes with).
            for i in 0..members[0].2.len() {
                let mut overrides = fixed.clone();
                overrides.extend(
                    members
                        .iter()
                        .map(|(k, _, list)| format!("{k}={}", value_text(&list[i]))),
                );
                try_case(&overrides).map_err(|e| {
                    let key = if members.len() == 1 {
                        members[0].1.clone()
                    } else {
                        format!("vary.\"{name}\" (value {})", i + 1)
                    };
                    key_error(&key, e.to_string())
                })?;
            }
            let mut dimension = Vec::new();
            for (k, _, list) in members {
                dimension.push(keys.len());
                keys.push(k);
                values.push(list);
            }
            dimensions.push(dimension);
            dimension_names.push(name.clone());
        }

        for (i, name) in raw.starts.iter().enumerate() {
            if !dimension_names.contains(name) {
                return Err(key_error(
                    "starts",
                    format!(
                        "`{name}` is not an entry of [vary] (its entries: {})",
                        dimension_names.join(", ")
                    ),
                ));
            }
            if raw.starts[..i].contains(name) {
                return Err(key_error("starts", format!("`{name}` is named twice")));
            }
        }
        if raw.start_pattern.is_some() && raw.starts.is_empty() {
            return Err(key_error(
                "start_pattern",
                "needs `starts`, the [vary] entries the pattern is laid over".into(),
            ));
        }
        if let Some(w) = raw.peak_window
            && !(w.is_finite() && w > 0.0)
        {
            return Err(key_error(
                "peak_window",
                format!("must be a positive width in seconds, found {w}"),
            ));
        }
        let start_pattern = raw.start_pattern.unwrap_or(StartPattern::Grid);
        let start_dimension: Vec<bool> = dimension_names
            .iter()
            .map(|n| raw.starts.contains(n))
            .collect();
        let mut start_keys = vec![false; keys.len()];
        for (dimension, &start) in dimensions.iter().zip(&start_dimension) {
            for &j in dimension {
                start_keys[j] = start;
            }
        }

        let lengths: Vec<usize> = dimensions.iter().map(|d| values[d[0]].len()).collect();
        let count: usize = lengths.iter().product();
        let mut points = Vec::with_capacity(count);
        for cell in 0..count {
            let mut rest = cell;
            let mut chosen = vec![toml::Value::Boolean(false); keys.len()];
            let mut start_sum = 0;
            for ((dimension, &len), &start) in
                dimensions.iter().zip(&lengths).zip(&start_dimension).rev()
            {
                for &j in dimension {
                    chosen[j] = values[j][rest % len].clone();
                }
                if start {
                    start_sum += rest % len;
                }
                rest /= len;
            }
            if start_pattern == StartPattern::Checkerboard && start_sum % 2 == 1 {
                continue;
            }
            let index = points.len();
            let overrides = assignments(&fixed, &keys, &chosen);
            let case = try_case(&overrides).map_err(|e| {
                key_error(
                    "vary",
                    format!("point {index} ({}): {e}", overrides.join(" ")),
                )
            })?;
            points.push(Point {
                index,
                values: chosen,
                case,
            });
        }

        let finest = match (&raw.finest, raw.reference) {
            (None, Reference::Fine) => {
                return Err(key_error(
                    "finest",
                    "reference = \"fine\" needs the point to compare with, e.g. finest = { \"solver.l0\" = 0.005 }"
                        .into(),
                ));
            }
            (None, _) => None,
            (Some(_), r) if r != Reference::Fine => {
                return Err(key_error("finest", "only with reference = \"fine\"".into()));
            }
            (Some(named), _) => {
                for k in named.keys() {
                    if !keys.contains(k) {
                        return Err(key_error(
                            &format!("finest.\"{k}\""),
                            "not a key of [vary]".into(),
                        ));
                    }
                }
                let matching: Vec<usize> = points
                    .iter()
                    .filter(|p| {
                        named.iter().all(|(k, v)| {
                            let j = keys.iter().position(|x| x == k).expect("checked");
                            same_value(&p.values[j], v)
                        })
                    })
                    .map(|p| p.index)
                    .collect();
                match matching.as_slice() {
                    [one] => Some(*one),
                    [] => {
                        return Err(key_error("finest", "matches no point of the grid".into()));
                    }
                    many => {
                        return Err(key_error(
                            "finest",
                            format!(
                                "matches {} points; give a value for every key of [vary]",
                                many.len()
                            ),
                        ));
                    }
                }
            }
        };

        Ok(Self {
            file: file.to_string(),
            base_source,
            base_text,
            reference: raw.reference,
            description: raw.description,
            fixed,
            keys,
            points,
            finest,
            starts: raw.starts,
            start_keys,
            start_pattern,
            peak_window: raw.peak_window,
        })
    }

    /// The overrides of point `k`: the fixed ones, then the varied values.
    pub fn assignments(&self, k: usize) -> Vec<String> {
        assignments(&self.fixed, &self.keys, &self.points[k].values)
    }

    /// Writes `dir/base.toml` (the base case's text), which every point's
    /// command runs; creates `dir` and `dir/points`.
    pub fn prepare(&self, dir: &Path) -> Result<PathBuf, SweepError> {
        let points = dir.join("points");
        std::fs::create_dir_all(&points).map_err(|source| SweepError::Output {
            path: points.display().to_string(),
            source,
        })?;
        let base = dir.join("base.toml");
        let text = format!(
            "# The base case of sweep {}: {}\n# (every point runs it with its --set overrides).\n\n{}",
            self.file, self.base_source, self.base_text
        );
        crate::run::write_atomically(&base, text.as_bytes()).map_err(|source| {
            SweepError::Output {
                path: base.display().to_string(),
                source,
            }
        })?;
        Ok(base)
    }

    /// The shell command line that runs point `k` into `dir/points/<k>`
    /// (`dir` made absolute; every argument single-quoted).
    pub fn command(&self, exe: &Path, dir: &Path, k: usize) -> String {
        let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
        let mut line = format!(
            "{} --no-window --quiet --case {} --out {}",
            quote(&exe.display().to_string()),
            quote(&dir.join("base.toml").display().to_string()),
            quote(&dir.join("points").join(k.to_string()).display().to_string()),
        );
        for a in self.assignments(k) {
            let _ = write!(line, " --set {}", quote(&a));
        }
        line
    }

    /// Short labels of the varied keys (their last dotted part).
    pub fn short_keys(&self) -> Vec<String> {
        self.keys
            .iter()
            .map(|k| k.rsplit('.').next().unwrap_or(k).to_string())
            .collect()
    }
}

fn assignments(fixed: &[String], keys: &[String], values: &[toml::Value]) -> Vec<String> {
    let mut out = fixed.to_vec();
    out.extend(
        keys.iter()
            .zip(values)
            .map(|(k, v)| format!("{k}={}", value_text(v))),
    );
    out
}

/// `s` in single quotes for a POSIX shell.
pub fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// What a point's folder holds.
#[derive(Clone, Debug, PartialEq)]
pub enum PointState {
    /// No finished `summary.json` (never run, or stopped mid-run).
    NotDone,
    /// A finished run of another case (the sweep file changed since).
    Stale,
    /// A finished run of this point's case, with the summary's status.
    Done(String),
}

/// Whether point `point`'s folder `dir` holds a finished run of its case.
pub fn point_state(point: &Point, dir: &Path) -> PointState {
    let Ok(text) = std::fs::read_to_string(dir.join("summary.json")) else {
        return PointState::NotDone;
    };
    let Ok(summary) = serde_json::from_str::<serde_json::Value>(&text) else {
        return PointState::NotDone;
    };
    let status = summary["status"].as_str().unwrap_or_default().to_string();
    if status.is_empty() || status == "interrupted" {
        return PointState::NotDone;
    }
    match CaseFile::load(&dir.join("case.toml"), &[]) {
        Ok(mut ran) => {
            ran.solver.threads = point.case.solver.threads;
            if ran == point.case {
                PointState::Done(status)
            } else {
                PointState::Stale
            }
        }
        Err(_) => PointState::Stale,
    }
}

/// One point's line of the tables.
#[derive(Clone, Debug, Default)]
pub struct Row {
    /// Grid index.
    pub index: usize,
    /// Varied values, as labels.
    pub values: Vec<String>,
    /// `completed`, `failed`, `missing`, `stale`, `interrupted`.
    pub status: String,
    /// Steps done.
    pub steps: Option<u64>,
    /// Simulated time reached, s.
    pub simulated: Option<f64>,
    /// Wall time of the stepping, s.
    pub wall: Option<f64>,
    /// The error against the reference.
    pub error: Option<f64>,
    /// The reference's component figures, in [`Reference`]'s column order.
    pub components: Vec<Option<f64>>,
    /// Noise of each pressure and force column, in the unit of the column.
    pub noise: Vec<Option<f64>>,
    /// Whether on the Pareto front of error against wall time.
    pub pareto: bool,
    /// For a sweep with `starts`: what the table of means over starts reads.
    pub figures: Option<RunFigures>,
    /// Why the error is missing, or the failure's reason.
    pub note: String,
}

impl Row {
    /// Wall s per simulated s.
    pub fn wall_per_simulated(&self) -> Option<f64> {
        match (self.wall, self.simulated) {
            (Some(w), Some(s)) if s > 0.0 => Some(w / s),
            _ => None,
        }
    }
    /// Milliseconds per step.
    pub fn ms_per_step(&self) -> Option<f64> {
        match (self.wall, self.steps) {
            (Some(w), Some(n)) if n > 0 => Some(w * 1e3 / n as f64),
            _ => None,
        }
    }
}

/// What a finished point's folder gives the scorer.
struct Record {
    history: ProbeHistory,
    summary: serde_json::Value,
}

fn read_record(dir: &Path) -> Result<Record, String> {
    let summary_path = dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .map_err(|e| format!("{}: {e}", summary_path.display()))?;
    let summary: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", summary_path.display()))?;
    let csv_path = dir.join("probes.csv");
    let csv =
        std::fs::read_to_string(&csv_path).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let history = ProbeHistory::parse_csv(&csv, &csv_path.display().to_string())?;
    Ok(Record { history, summary })
}

/// A record's impact time and speed, from its summary.
fn impact(record: &Record) -> (Option<f64>, Option<f64>) {
    let wedge = &record.summary["wedge"];
    (
        wedge["impact_time"].as_f64(),
        wedge["impact_velocity"].as_f64(),
    )
}

fn fine_figures(record: &Record, case: &CaseFile) -> FineFigures {
    let (time, speed) = impact(record);
    FineFigures::from_record(&record.history, time, speed, case.output.noise_window)
}

/// The finest point's record kept whole, to smooth it as each point is.
fn fine_reference(record: Record, case: &CaseFile) -> FineReference {
    let (time, speed) = impact(&record);
    FineReference::new(record.history, time, speed, case.output.noise_window)
}

/// The sweep's table columns and how to fill them.
struct Scorer<'a> {
    sweep: &'a Sweep,
    noise_columns: Vec<String>,
    /// The pressure columns among them (the table of means over starts).
    pressure_columns: Vec<String>,
    finest: Option<FineReference>,
}

impl<'a> Scorer<'a> {
    fn new(sweep: &'a Sweep) -> Self {
        // The probe columns do not depend on the varied values; the
        // coarsest scene is the cheapest to build.
        let coarsest = sweep
            .points
            .iter()
            .max_by(|a, b| a.case.solver.l0.total_cmp(&b.case.solver.l0))
            .expect("a sweep has points");
        let noise_columns: Vec<String> = build_scene(&coarsest.case, &sweep.base_source)
            .map(|scene| {
                scene
                    .probes
                    .iter()
                    .flat_map(|p| p.columns())
                    .filter(|c| is_noisy_quantity(c))
                    .collect()
            })
            .unwrap_or_default();
        let pressure_columns = noise_columns
            .iter()
            .filter(|c| c.ends_with("[Pa]"))
            .cloned()
            .collect();
        Self {
            sweep,
            noise_columns,
            pressure_columns,
            finest: None,
        }
    }

    fn header(&self) -> String {
        let mut h = vec!["k".to_string()];
        h.extend(self.sweep.keys.iter().cloned());
        h.extend(
            [
                "status",
                "steps",
                "simulated_s",
                "wall_s",
                "wall_s_per_simulated_s",
                "ms_per_step",
                "error",
            ]
            .map(String::from),
        );
        h.extend(
            self.sweep
                .reference
                .components()
                .iter()
                .map(|c| c.to_string()),
        );
        h.extend(self.noise_columns.iter().map(|c| format!("noise_{c}")));
        h.push("pareto".into());
        h.push("note".into());
        h.iter().map(|c| csv_field(c)).collect::<Vec<_>>().join(",")
    }

    /// Reads point `k`'s folder and scores it.
    fn score(&mut self, k: usize, dir: &Path) -> Row {
        let point = &self.sweep.points[k];
        let mut row = Row {
            index: k,
            values: point.values.iter().map(value_label).collect(),
            components: vec![None; self.sweep.reference.components().len()],
            noise: vec![None; self.noise_columns.len()],
            ..Row::default()
        };
        let status = match point_state(point, dir) {
            PointState::NotDone if dir.join("summary.json").is_file() => "interrupted".to_string(),
            PointState::NotDone => {
                row.status = "missing".into();
                return row;
            }
            PointState::Stale => {
                row.status = "stale".into();
                row.note = "the folder holds a run of another case".into();
                return row;
            }
            PointState::Done(status) => status,
        };
        let record = match read_record(dir) {
            Ok(r) => r,
            Err(e) => {
                row.status = "missing".into();
                row.note = e;
                return row;
            }
        };
        let s = &record.summary;
        row.status = if status == "completed" || status == "interrupted" {
            status.clone()
        } else {
            "failed".into()
        };
        if row.status == "failed" {
            row.note = status.trim_start_matches("failed: ").to_string();
        }
        row.steps = s["steps"].as_u64();
        row.simulated = s["simulated_time"].as_f64();
        row.wall = s["wall_time"].as_f64();
        if let Some(probes) = s["probes"].as_array() {
            for (j, c) in self.noise_columns.iter().enumerate() {
                row.noise[j] = probes
                    .iter()
                    .find(|p| p["column"].as_str() == Some(c))
                    .and_then(|p| p["noise"]["noise"].as_f64());
            }
        }
        if !self.sweep.starts.is_empty() {
            row.figures = Some(RunFigures::from_record(
                &record.history,
                impact(&record),
                &point.case,
                &self.pressure_columns,
                self.sweep.peak_window,
            ));
        }
        match self.error(point, &record) {
            Ok((error, components)) => {
                row.error = Some(error);
                row.components = components;
            }
            Err(e) => {
                if !row.note.is_empty() {
                    row.note.push_str("; ");
                }
                row.note.push_str(&format!("no error: {e}"));
            }
        }
        row
    }

    fn error(&mut self, point: &Point, record: &Record) -> Result<(f64, Vec<Option<f64>>), String> {
        let case = &point.case;
        let history = &record.history;
        let err = |e: MetricError| e.to_string();
        match self.sweep.reference {
            Reference::Hydrostatic => Ok((hydrostatic_error(history, case).map_err(err)?, vec![])),
            Reference::MartinMoyce => {
                let a = case
                    .fluid_blocks
                    .first()
                    .map(|b| b.x_max - b.x_min)
                    .ok_or("the case has no fluid block")?;
                let c = martin_moyce_front(history, a, case.fluid.gravity).map_err(err)?;
                Ok((c.rms(), vec![Some(c.max_abs())]))
            }
            Reference::Wagner => {
                let (deadrise, speed, contact) = wedge_entry(case).map_err(err)?;
                let cf = wagner_force_coefficient(
                    history,
                    contact,
                    case.fluid.density,
                    speed,
                    crate::validation::WAGNER_WINDOW,
                )
                .map_err(err)?;
                // The force against the modified Logvinovich model (the
                // restated criterion, docs/validation.md §3), the peaks
                // against Wagner's Cp_max.
                let force_error = cf / logvinovich_force_theory(deadrise) - 1.0;
                let peaks =
                    wagner_probe_peaks(history, case, case.output.noise_window).map_err(err)?;
                let cp = wagner_cp_theory(deadrise);
                let peak_error = rms(peaks.iter().map(|p| p.2 / cp - 1.0));
                Ok((
                    rms([force_error, peak_error]),
                    vec![Some(cf), Some(force_error), Some(peak_error)],
                ))
            }
            Reference::Fine => {
                let finest = self
                    .finest
                    .as_ref()
                    .ok_or("the finest point has no finished run")?;
                let d = finest.differences(&fine_figures(record, case));
                let get = |name: &str| d.iter().find(|x| x.0 == name).map(|x| x.1);
                let peaks: Vec<f64> = d
                    .iter()
                    .filter(|x| x.0.starts_with("peak_"))
                    .map(|x| x.1)
                    .collect();
                let peak = (!peaks.is_empty()).then(|| rms(peaks));
                let parts = vec![
                    get("impact_speed"),
                    get("mean_force"),
                    get("peak_force"),
                    peak,
                ];
                let present: Vec<f64> = parts.iter().flatten().copied().collect();
                if present.is_empty() {
                    return Err("no figure to compare (no wedge, no pressure probe)".into());
                }
                Ok((rms(present), parts))
            }
        }
    }

    /// For `fine`: reads the finest point's figures (once it has run).
    fn load_finest(&mut self, dir: &Path) {
        let Some(k) = self.sweep.finest else { return };
        let point = &self.sweep.points[k];
        let folder = point_dir(dir, k);
        if let PointState::Done(_) = point_state(point, &folder)
            && let Ok(record) = read_record(&folder)
        {
            self.finest = Some(fine_reference(record, &point.case));
        }
    }

    fn csv_line(&self, row: &Row, final_table: bool) -> String {
        let mut f: Vec<String> = vec![row.index.to_string()];
        f.extend(row.values.iter().map(|v| csv_field(v)));
        f.push(row.status.clone());
        f.push(row.steps.map_or(String::new(), |n| n.to_string()));
        for v in [
            row.simulated,
            row.wall,
            row.wall_per_simulated(),
            row.ms_per_step(),
            row.error,
        ] {
            f.push(number(v));
        }
        f.extend(row.components.iter().map(|v| number(*v)));
        f.extend(row.noise.iter().map(|v| number(*v)));
        f.push(
            if final_table && row.pareto {
                "yes"
            } else if final_table {
                "no"
            } else {
                ""
            }
            .into(),
        );
        f.push(csv_field(&row.note));
        f.join(",")
    }
}

fn number(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6e}"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\"").replace('\n', " "))
    } else {
        s.to_string()
    }
}

/// Folder of point `k` under a sweep's output folder.
pub fn point_dir(dir: &Path, k: usize) -> PathBuf {
    dir.join("points").join(k.to_string())
}

/// Marks the rows on the Pareto front of (wall time, error): completed,
/// scored, and no other such row both as fast and as accurate, one of the
/// two strictly. A zero error (`fine`'s reference point) counts.
pub fn mark_pareto(rows: &mut [Row]) {
    let candidates: Vec<(usize, f64, f64)> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.status == "completed")
        .filter_map(|(i, r)| Some((i, r.wall?, r.error?)))
        .filter(|(_, w, e)| w.is_finite() && e.is_finite())
        .collect();
    for r in rows.iter_mut() {
        r.pareto = false;
    }
    for &(i, w, e) in &candidates {
        let dominated = candidates
            .iter()
            .any(|&(j, w2, e2)| j != i && w2 <= w && e2 <= e && (w2 < w || e2 < e));
        rows[i].pareto = !dominated;
    }
}

/// How a sweep ended.
#[derive(Clone, Debug)]
pub struct Outcome {
    /// Every point's row, in grid order.
    pub rows: Vec<Row>,
    /// Points run now.
    pub ran: usize,
    /// Points whose finished run was reused.
    pub reused: usize,
    /// The files written.
    pub files: Vec<PathBuf>,
}

/// Runs every point that has no finished run in `dir` (the `fine`
/// reference's finest first), one at a time, appending each one's row to
/// `dir/sweep.csv` as it ends; then writes the final tables. `log` gets one
/// line per point.
pub fn run_sweep(
    sweep: &Sweep,
    dir: &Path,
    log: &mut dyn FnMut(&str),
) -> Result<Outcome, SweepError> {
    let base = sweep.prepare(dir)?;
    let base_source = base.display().to_string();
    let mut scorer = Scorer::new(sweep);
    let csv_path = dir.join("sweep.csv");
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| SweepError::Output { path, source }
    };
    let mut csv = File::create(&csv_path).map_err(io(&csv_path))?;
    writeln!(csv, "{}", scorer.header())
        .and_then(|_| csv.flush())
        .map_err(io(&csv_path))?;

    let mut order: Vec<usize> = (0..sweep.points.len()).collect();
    if let Some(f) = sweep.finest {
        order.retain(|&k| k != f);
        order.insert(0, f);
    }
    let total = order.len();
    let (mut ran, mut reused) = (0, 0);
    let mut rows = Vec::with_capacity(total);
    for (n, &k) in order.iter().enumerate() {
        let point = &sweep.points[k];
        let folder = point_dir(dir, k);
        let label = sweep
            .keys
            .iter()
            .zip(&point.values)
            .map(|(key, v)| format!("{key}={}", value_label(v)))
            .collect::<Vec<_>>()
            .join(" ");
        let reuse = matches!(point_state(point, &folder), PointState::Done(_));
        if reuse {
            reused += 1;
        } else {
            ran += 1;
            // A stale or stopped run's files must not be mixed with the new one's.
            let _ = std::fs::remove_dir_all(&folder);
            let options = HeadlessOptions {
                case: point.case.clone(),
                source: base_source.clone(),
                out_dir: folder.clone(),
                progress: false,
                vtk_interval: None,
                handle_ctrl_c: false,
                checkpoint_every: None,
                resume: false,
            };
            match run_headless(options) {
                Ok(_)
                | Err(HeadlessError::Failed { .. })
                | Err(HeadlessError::Interrupted { .. }) => {}
                Err(HeadlessError::Start(e)) => {
                    return Err(SweepError::Collect {
                        path: folder.display().to_string(),
                        message: e.to_string(),
                    });
                }
            }
        }
        if Some(k) == sweep.finest {
            scorer.load_finest(dir);
        }
        let row = scorer.score(k, &folder);
        writeln!(csv, "{}", scorer.csv_line(&row, false))
            .and_then(|_| csv.flush())
            .map_err(io(&csv_path))?;
        log(&format!(
            "[{}/{total}] point {k}: {label}: {}{}, {} steps, {} s wall, error {}",
            n + 1,
            row.status,
            if reuse { " (earlier run)" } else { "" },
            row.steps.unwrap_or(0),
            row.wall.map_or("-".into(), |w| format!("{w:.2}")),
            row.error.map_or("-".into(), |e| format!("{e:.4}")),
        ));
        rows.push(row);
    }
    drop(csv);
    rows.sort_by_key(|r| r.index);
    let files = write_tables(sweep, &scorer, &mut rows, dir)?;
    Ok(Outcome {
        rows,
        ran,
        reused,
        files,
    })
}

/// Builds the tables from the point folders under `dir` (run elsewhere,
/// e.g. from `--print-commands`), writing them into `out`.
pub fn collect(sweep: &Sweep, dir: &Path, out: &Path) -> Result<Outcome, SweepError> {
    if !dir.join("points").is_dir() {
        return Err(SweepError::Collect {
            path: dir.display().to_string(),
            message: "no points/ folder: not the output of this sweep's commands".into(),
        });
    }
    std::fs::create_dir_all(out).map_err(|source| SweepError::Output {
        path: out.display().to_string(),
        source,
    })?;
    let mut scorer = Scorer::new(sweep);
    scorer.load_finest(dir);
    let mut rows: Vec<Row> = (0..sweep.points.len())
        .map(|k| scorer.score(k, &point_dir(dir, k)))
        .collect();
    let files = write_tables(sweep, &scorer, &mut rows, out)?;
    Ok(Outcome {
        rows,
        ran: 0,
        reused: sweep.points.len(),
        files,
    })
}

fn write_tables(
    sweep: &Sweep,
    scorer: &Scorer,
    rows: &mut [Row],
    out: &Path,
) -> Result<Vec<PathBuf>, SweepError> {
    mark_pareto(rows);
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| SweepError::Output { path, source }
    };
    let csv_path = out.join("sweep.csv");
    let mut csv = scorer.header() + "\n";
    for r in rows.iter() {
        csv.push_str(&scorer.csv_line(r, true));
        csv.push('\n');
    }
    crate::run::write_atomically(&csv_path, csv.as_bytes()).map_err(io(&csv_path))?;

    let md_path = out.join("sweep.md");
    crate::run::write_atomically(&md_path, markdown(sweep, scorer, rows).as_bytes())
        .map_err(io(&md_path))?;

    let png_path = out.join("sweep.png");
    plot::draw(&png_path, sweep, rows).map_err(|e| SweepError::Output {
        path: png_path.display().to_string(),
        source: std::io::Error::other(e),
    })?;
    let mut files = vec![csv_path, md_path, png_path];
    if !sweep.starts.is_empty() {
        let columns = &scorer.pressure_columns;
        let groups = starts::group(sweep, rows, columns.len());
        let csv_path = out.join("starts.csv");
        crate::run::write_atomically(&csv_path, starts::csv(&groups, columns).as_bytes())
            .map_err(io(&csv_path))?;
        let md_path = out.join("starts.md");
        let md = starts::markdown(sweep, &groups, columns);
        crate::run::write_atomically(&md_path, md.as_bytes()).map_err(io(&md_path))?;
        files.extend([csv_path, md_path]);
        let folder = out.join("starts");
        std::fs::create_dir_all(&folder).map_err(io(&folder))?;
        let wagner = starts::wagner_cp(sweep, &groups);
        for (g, group) in groups.groups.iter().enumerate() {
            let Some(text) = starts::series_csv(group, columns, groups.unit) else {
                continue;
            };
            let path = folder.join(format!("{g}.csv"));
            crate::run::write_atomically(&path, text.as_bytes()).map_err(io(&path))?;
            let png = folder.join(format!("{g}.png"));
            let title = starts::series_title(sweep, &groups, g);
            plot::draw_starts(&png, &title, group, columns, groups.unit, wagner).map_err(|e| {
                SweepError::Output {
                    path: png.display().to_string(),
                    source: std::io::Error::other(e),
                }
            })?;
            files.extend([path, png]);
        }
    }
    Ok(files)
}

/// A number with about four significant digits.
pub(crate) fn short(v: Option<f64>) -> String {
    match v {
        None => "–".into(),
        Some(0.0) => "0".into(),
        Some(x) if x.abs() >= 1e4 || x.abs() < 1e-3 => format!("{x:.3e}"),
        Some(x) => {
            let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
            format!("{x:.digits$}")
        }
    }
}

fn markdown(sweep: &Sweep, scorer: &Scorer, rows: &[Row]) -> String {
    let mut s = String::new();
    let name = Path::new(&sweep.file)
        .file_name()
        .map_or(sweep.file.clone(), |n| n.to_string_lossy().into_owned());
    let completed = rows.iter().filter(|r| r.status == "completed").count();
    let front: Vec<&Row> = rows.iter().filter(|r| r.pareto).collect();
    let _ = writeln!(s, "# Sweep `{name}`\n");
    if !sweep.description.is_empty() {
        let _ = writeln!(s, "{}\n", sweep.description);
    }
    let _ = writeln!(
        s,
        "Base case `{}`; error: {}.\n",
        sweep
            .base_source
            .rsplit(['/', '\\'])
            .next()
            .unwrap_or_default(),
        sweep.reference.describe()
    );
    if !sweep.fixed.is_empty() {
        let fixed: Vec<String> = sweep.fixed.iter().map(|f| format!("`{f}`")).collect();
        let _ = writeln!(s, "Fixed: {}.\n", fixed.join(", "));
    }
    let _ = writeln!(
        s,
        "{} points, {completed} completed, {} on the Pareto front of error against wall time (★). \
         Wall time: the stepping time in `summary.json`, on the machine that ran the points.\n",
        rows.len(),
        front.len()
    );
    let mut header = vec!["k".to_string()];
    header.extend(sweep.short_keys());
    header.extend(
        [
            "status",
            "steps",
            "wall s",
            "wall s / sim s",
            "ms/step",
            "error",
        ]
        .map(String::from),
    );
    header.extend(sweep.reference.components().iter().map(|c| c.to_string()));
    header.push("front".into());
    let _ = writeln!(s, "| {} |", header.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
    for r in rows {
        let mut cells = vec![r.index.to_string()];
        cells.extend(r.values.iter().cloned());
        cells.push(r.status.clone());
        cells.push(r.steps.map_or("–".into(), |n| n.to_string()));
        cells.push(short(r.wall));
        cells.push(short(r.wall_per_simulated()));
        cells.push(short(r.ms_per_step()));
        cells.push(short(r.error));
        cells.extend(r.components.iter().map(|c| short(*c)));
        cells.push(if r.pareto {
            "★".into()
        } else {
            String::new()
        });
        let _ = writeln!(s, "| {} |", cells.join(" | "));
    }
    let notes: Vec<&Row> = rows.iter().filter(|r| !r.note.is_empty()).collect();
    if !notes.is_empty() {
        let _ = writeln!(s, "\nNotes:\n");
        for r in notes {
            let _ = writeln!(s, "- point {}: {}", r.index, r.note);
        }
    }
    if !sweep.starts.is_empty() {
        let _ = writeln!(
            s,
            "\nMeans over the starts ({}) of each group of the other values: `starts.md`, `starts.csv`.",
            sweep.starts.join(" × ")
        );
    }
    if !scorer.noise_columns.is_empty() {
        let _ = writeln!(
            s,
            "\nNoise figures (RMS of raw minus the moving mean) of {} are in `sweep.csv`.",
            scorer.noise_columns.join(", ")
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
base = "cases/dam_break.toml"
reference = "fine"
finest = { "solver.l0" = 0.005, "solver.pressure_source" = "mixed" }
[set]
"solver.threads" = 1
[vary]
"solver.l0" = [0.01, 0.005]
"solver.pressure_source" = ["density", "mixed"]
"#;

    /// Each point's varied values, as tables show them.
    fn point_labels(sweep: &Sweep) -> Vec<Vec<String>> {
        sweep
            .points
            .iter()
            .map(|p| p.values.iter().map(value_label).collect())
            .collect()
    }

    #[test]
    fn the_first_key_varies_slowest_and_finest_names_one_point() {
        let sweep = Sweep::parse(TEXT, "s.toml", Path::new("no-such-folder")).expect("parses");
        assert_eq!(sweep.base_source, "cases/dam_break.toml (embedded)");
        let labels = point_labels(&sweep);
        assert_eq!(
            labels,
            [
                ["0.01", "density"],
                ["0.01", "mixed"],
                ["0.005", "density"],
                ["0.005", "mixed"]
            ]
        );
        assert_eq!(sweep.finest, Some(3));
        assert_eq!(sweep.points[2].case.solver.l0, 0.005);
        assert_eq!(
            sweep.assignments(1),
            [
                "solver.threads=1",
                "solver.l0=0.01",
                "solver.pressure_source=\"mixed\""
            ]
        );
        let dir = std::env::temp_dir().join("it's");
        let command = sweep.command(Path::new("bin/mps lab"), &dir, 1);
        let quoted = |p: PathBuf| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
        assert_eq!(
            command,
            format!(
                "'bin/mps lab' --no-window --quiet --case {} --out {} \
                 --set 'solver.threads=1' --set 'solver.l0=0.01' --set 'solver.pressure_source=\"mixed\"'",
                quoted(dir.join("base.toml")),
                quoted(dir.join("points").join("1"))
            )
        );
    }

    #[test]
    fn a_group_of_keys_steps_together() {
        let text = r#"
base = "cases/wedge45_drop.toml"
reference = "fine"
finest = { "tank.width" = 1.4, "solver.l0" = 0.02 }
[vary]
"solver.l0" = [0.04, 0.02]
tank = { "tank.width" = [1.0, 1.4], "fluid_block.0.x_max" = [1.0, 1.4], "wedge.keel_x" = [0.5, 0.7] }
"#;
        let sweep = Sweep::parse(text, "s.toml", Path::new("no-such-folder")).expect("parses");
        assert_eq!(sweep.keys.len(), 4);
        assert_eq!(sweep.points.len(), 4);
        let labels = point_labels(&sweep);
        assert_eq!(
            labels,
            [
                ["0.04", "1.0", "1.0", "0.5"],
                ["0.04", "1.4", "1.4", "0.7"],
                ["0.02", "1.0", "1.0", "0.5"],
                ["0.02", "1.4", "1.4", "0.7"]
            ]
        );
        assert_eq!(sweep.finest, Some(3));
        let case = &sweep.points[1].case;
        assert_eq!(case.tank.width, 1.4);
        assert_eq!(case.fluid_blocks[0].x_max, 1.4);
        assert_eq!(case.wedge.as_ref().expect("a wedge").keel_x, 0.7);

        // Lists of different lengths in one group are refused, naming the key.
        let bad = text.replace("\"wedge.keel_x\" = [0.5, 0.7]", "\"wedge.keel_x\" = [0.5]");
        let e = Sweep::parse(&bad, "s.toml", Path::new(".")).expect_err("unequal lengths");
        let message = e.to_string();
        assert!(
            message.contains("vary.\"tank\".\"wedge.keel_x\""),
            "{message}"
        );
        assert!(
            message.contains("has 1 values") && message.contains("2"),
            "{message}"
        );
        // A key varied alone and in a group is refused.
        let twice = text.replace("\"solver.l0\" = [0.04, 0.02]", "\"tank.width\" = [1.2]");
        let e = Sweep::parse(&twice, "s.toml", Path::new(".")).expect_err("twice");
        assert!(e.to_string().contains("varied twice"), "{e}");
    }

    #[test]
    fn the_pareto_front_keeps_the_undominated() {
        let row = |index, wall, error| Row {
            index,
            status: "completed".into(),
            wall: Some(wall),
            error: Some(error),
            ..Row::default()
        };
        let mut rows = vec![
            row(0, 1.0, 0.5),
            row(1, 2.0, 0.2),
            row(2, 3.0, 0.3),
            row(3, 4.0, 0.1),
        ];
        mark_pareto(&mut rows);
        let front: Vec<usize> = rows.iter().filter(|r| r.pareto).map(|r| r.index).collect();
        assert_eq!(front, [0, 1, 3]);
    }

    #[test]
    fn a_checkerboard_of_starts_keeps_the_even_cells_of_each_group() {
        let text = r#"
base = "cases/wedge30_constant_velocity.toml"
reference = "wagner"
starts = ["height", "wedge.keel_x"]
start_pattern = "checkerboard"
[vary]
"solver.max_dt" = [5e-4, 2.5e-4]
height = { "wedge.drop_height" = [0.005, 0.0055, 0.006], "case.end_time" = [0.05, 0.0505, 0.051] }
"wedge.keel_x" = [0.5, 0.5005]
"#;
        let sweep = Sweep::parse(text, "s.toml", Path::new("no-such-folder")).expect("parses");
        assert_eq!(sweep.start_keys, [false, true, true, true]);
        // Of each max_dt's 3 × 2 starts, the cells (0,0), (1,1), (2,0).
        let labels = point_labels(&sweep);
        let starts: Vec<(&str, &str)> = labels
            .iter()
            .map(|l| (l[1].as_str(), l[3].as_str()))
            .collect();
        assert_eq!(
            starts,
            [
                ("0.005", "0.5"),
                ("0.0055", "0.5005"),
                ("0.006", "0.5"),
                ("0.005", "0.5"),
                ("0.0055", "0.5005"),
                ("0.006", "0.5"),
            ]
        );
        assert_eq!(labels[2][0], "5e-4");
        assert_eq!(labels[3][0], "2.5e-4");
        let indices: Vec<usize> = sweep.points.iter().map(|p| p.index).collect();
        assert_eq!(indices, [0, 1, 2, 3, 4, 5], "points numbered as kept");
        assert_eq!(sweep.points[1].case.case.end_time, 0.0505);

        let refuse = |from: &str, to: &str, key: &str, says: &str| {
            let bad = text.replace(from, to);
            let e = Sweep::parse(&bad, "s.toml", Path::new(".")).expect_err("refused");
            let m = e.to_string();
            assert!(m.contains(key) && m.contains(says), "{m}");
        };
        refuse(
            "\"height\", \"wedge",
            "\"heigth\", \"wedge",
            "`starts`",
            "not an entry of [vary]",
        );
        refuse(
            "\"height\", \"wedge.keel_x\"",
            "\"height\", \"height\"",
            "`starts`",
            "twice",
        );
        refuse(
            "starts = [\"height\", \"wedge.keel_x\"]",
            "",
            "`start_pattern`",
            "needs `starts`",
        );
        refuse(
            "\"checkerboard\"",
            "\"diagonal\"",
            "start_pattern",
            "unknown variant",
        );
        refuse(
            "[vary]",
            "peak_window = -1.0\n[vary]",
            "`peak_window`",
            "positive",
        );
    }
}
