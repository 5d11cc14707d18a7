//! Golden comparison of a headless run with a stored reference run
//! (`--compare DIR`), and writing such a reference (`--bless DIR`).
//!
//! A run folder holds `probes.csv` and `summary.json` as the headless runner
//! writes them ([`crate::run::ProbeHistory`], [`crate::run::Summary`]). Three
//! kinds of check compare a run with a reference:
//!
//! - **values over time** of every probe column: the run's column
//!   interpolated linearly at the reference's sample times (or row by row
//!   where the times are the same), worst point reported;
//! - **extremes** from `summary.json`: `min`, `max` and, where present, the
//!   noise figure's `smoothed_min`, `smoothed_max` and `noise`;
//! - **scalar figures**: `steps`, `simulated_time`, particle counts,
//!   `ppe.mean_iterations` and the wedge's impact velocity and time, minimum
//!   velocity after impact and peak force.
//!
//! A check passes when `|run − reference| ≤ abs + rel · scale`. The scale of
//! a column's checks is the reference column's largest |value| (its range
//! about zero), so that values near zero do not blow the relative error
//! up; the scale of a scalar figure is its reference value. Columns present
//! in one folder and not the other fail. Tolerances come from
//! [`Tolerances::builtin`], overridden by a TOML file (`docs/regression.md`).
//!
//! No Bevy here.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::case::CaseFile;
use crate::run::{ProbeHistory, Summary, write_atomically};

/// Exit status of a `--compare` run that found a regression (0: it passed).
pub const REGRESSION_EXIT_STATUS: u8 = 3;

/// The reference's optional tolerance file, used when `--tolerances` is not given.
pub const TOLERANCE_FILE_NAME: &str = "tolerances.toml";

/// The comparison written into the run's output folder.
pub const COMPARE_FILE_NAME: &str = "compare.json";

/// Why a comparison or a bless could not be made (bad input, exit status 2).
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The reference folder does not exist or is not a folder.
    #[error("reference folder {path} is missing or not a folder")]
    MissingFolder {
        /// The folder.
        path: PathBuf,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// I/O error.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// I/O error.
        source: std::io::Error,
    },
    /// A run file (`probes.csv`, `summary.json`) is not what the runner writes.
    #[error("{path}: malformed: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line or key.
        message: String,
    },
    /// The tolerance file is not valid TOML.
    #[error("{path}: not valid TOML: {message}")]
    ToleranceSyntax {
        /// The file.
        path: PathBuf,
        /// Parser message, with line and column.
        message: String,
    },
    /// A key of the tolerance file is unknown, of the wrong type or out of range.
    #[error("{path}: key `{key}`: {message}")]
    ToleranceKey {
        /// The file.
        path: PathBuf,
        /// Dotted key path.
        key: String,
        /// What is wrong.
        message: String,
    },
}

/// What one check compares.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckKind {
    /// A column's values over time (worst sample).
    Values,
    /// A column's smallest value (`summary.json`).
    Min,
    /// A column's largest value.
    Max,
    /// The smallest value of the column's moving mean.
    SmoothedMin,
    /// The largest value of the column's moving mean.
    SmoothedMax,
    /// The column's noise figure.
    Noise,
    /// A scalar figure of `summary.json`.
    Value,
    /// A column in one folder and not the other (always fails).
    Missing,
}

impl CheckKind {
    /// Every kind a tolerance key may name after `/`.
    pub const NAMED: [CheckKind; 7] = [
        CheckKind::Values,
        CheckKind::Min,
        CheckKind::Max,
        CheckKind::SmoothedMin,
        CheckKind::SmoothedMax,
        CheckKind::Noise,
        CheckKind::Value,
    ];

    /// The name in tables, tolerance keys and `compare.json`.
    pub fn name(self) -> &'static str {
        match self {
            CheckKind::Values => "values",
            CheckKind::Min => "min",
            CheckKind::Max => "max",
            CheckKind::SmoothedMin => "smoothed_min",
            CheckKind::SmoothedMax => "smoothed_max",
            CheckKind::Noise => "noise",
            CheckKind::Value => "value",
            CheckKind::Missing => "missing",
        }
    }
}

/// An absolute and a relative tolerance: a check passes when
/// `|run − reference| ≤ abs + rel · scale`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Tolerance {
    /// Absolute part, in the column's unit.
    pub abs: f64,
    /// Relative part, a fraction of the check's scale.
    pub rel: f64,
}

impl Tolerance {
    /// Only a relative part.
    pub const fn rel(rel: f64) -> Self {
        Self { abs: 0.0, rel }
    }

    /// The deviation allowed at `scale`.
    pub fn allowed(&self, scale: f64) -> f64 {
        self.abs + self.rel * scale.abs()
    }
}

/// One entry of a tolerance file; a missing part comes from the next less
/// specific entry (in the end from the built-in default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToleranceEntry {
    /// Absolute tolerance, in the column's unit.
    pub abs: Option<f64>,
    /// Relative tolerance, a fraction of the check's scale.
    pub rel: Option<f64>,
}

/// A tolerance file's entry key: `NAME` (a column or figure name or its
/// prefix) or `NAME/CHECK` (only that check; `NAME` may be empty).
#[derive(Clone, Debug, PartialEq)]
struct Selector {
    key: String,
    name: String,
    check: Option<CheckKind>,
    entry: ToleranceEntry,
}

/// The tolerances of a comparison: the built-in defaults, overridden by a
/// tolerance file's entries.
///
/// The file is TOML with a `[default]` table and tables named by a column
/// or figure name or a prefix of one (`["P1"]`, `["wedge_fy"]`,
/// `["ppe.mean_iterations"]`), optionally with `/CHECK` (`["P1/noise"]`,
/// `["/noise"]` for every column's noise), each with `abs` and/or `rel`.
/// The most specific entry wins: `NAME/CHECK` before `NAME`, a longer
/// `NAME` before a shorter one. `[default]` replaces the built-in default
/// of the values, min, max, smoothed extremes and wedge figures; the
/// noise, `steps`, `simulated_time`, particle counts and PPE iterations
/// keep their own built-ins unless an entry names them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tolerances {
    /// The file they came from (`None`: the built-in defaults).
    pub source: Option<PathBuf>,
    default: ToleranceEntry,
    selectors: Vec<Selector>,
}

/// A scalar figure of `summary.json`: name and built-in tolerance, `None`
/// for a figure that follows `[default]`.
fn scalar_builtin(name: &str) -> Option<Tolerance> {
    match name {
        // One step more or less can come from rounding in the time step's
        // Courant limit; a changed time step changes many.
        "steps" => Some(Tolerance { abs: 1.0, rel: 0.0 }),
        // The last step ends past `case.end_time` by a part of a step.
        "simulated_time" => Some(Tolerance::rel(1e-3)),
        // Iteration counts move with rounding at the tolerance's edge.
        "ppe.mean_iterations" => Some(Tolerance::rel(0.05)),
        n if n.starts_with("particles.") => Some(Tolerance { abs: 0.0, rel: 0.0 }),
        _ => None,
    }
}

impl Tolerances {
    /// The generic default: 0.5% of the reference column's largest
    /// |value| (or of a wedge figure's reference value). A re-run on the
    /// same machine is bit-identical; this absorbs other platforms' float
    /// rounding over a short run and still catches a changed setting.
    pub const GENERIC: Tolerance = Tolerance::rel(5e-3);
    /// The noise figure's default: 1% of the column's largest |value| (the
    /// RMS of raw minus a moving mean is the figure rounding moves most).
    pub const NOISE: Tolerance = Tolerance::rel(1e-2);

    /// The built-in defaults only.
    pub fn builtin() -> Self {
        Self::default()
    }

    /// Reads a tolerance file. Errors name the file and the key.
    pub fn load(path: &Path) -> Result<Self, CompareError> {
        let text = std::fs::read_to_string(path).map_err(|source| CompareError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses tolerance TOML; `path` is named in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, CompareError> {
        let table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| CompareError::ToleranceSyntax {
                    path: path.to_path_buf(),
                    message: e.message().to_string(),
                })?;
        let key_error = |key: String, message: String| CompareError::ToleranceKey {
            path: path.to_path_buf(),
            key,
            message,
        };
        let mut out = Self {
            source: Some(path.to_path_buf()),
            ..Self::default()
        };
        for (key, value) in table {
            let entry: ToleranceEntry =
                serde_path_to_error::deserialize(value.clone()).map_err(|e| {
                    let inner = e.path().to_string();
                    let full = if inner == "." || inner.is_empty() {
                        key.clone()
                    } else {
                        format!("{key}.{inner}")
                    };
                    let message = if value.is_table() {
                        e.inner().message().to_string()
                    } else {
                        format!(
                            "expected a table with `abs` and/or `rel`, found {}",
                            value.type_str()
                        )
                    };
                    key_error(full, message)
                })?;
            for (part, v) in [("abs", entry.abs), ("rel", entry.rel)] {
                if let Some(v) = v
                    && !(v.is_finite() && v >= 0.0)
                {
                    return Err(key_error(
                        format!("{key}.{part}"),
                        format!("{v} is out of range: allowed a finite number ≥ 0"),
                    ));
                }
            }
            if key == "default" {
                out.default = entry;
                continue;
            }
            let (name, check) = match key.split_once('/') {
                Some((name, check)) => {
                    let kind = CheckKind::NAMED
                        .into_iter()
                        .find(|k| k.name() == check)
                        .ok_or_else(|| {
                            key_error(
                                key.clone(),
                                format!(
                                    "unknown check `{check}`: allowed {}",
                                    CheckKind::NAMED.map(|k| k.name()).join(", ")
                                ),
                            )
                        })?;
                    (name.to_string(), Some(kind))
                }
                None => (key.clone(), None),
            };
            if name.is_empty() && check.is_none() {
                return Err(key_error(
                    key,
                    "an empty name matches everything: use [default]".into(),
                ));
            }
            out.selectors.push(Selector {
                key,
                name,
                check,
                entry,
            });
        }
        Ok(out)
    }

    /// The tolerance of `check` on column or figure `name`.
    pub fn for_check(&self, name: &str, check: CheckKind) -> Tolerance {
        let builtin = match check {
            CheckKind::Noise => Some(Self::NOISE),
            CheckKind::Value => scalar_builtin(name),
            _ => None,
        };
        let mut chain: Vec<ToleranceEntry> = Vec::new();
        for with_check in [true, false] {
            if let Some(s) = self
                .selectors
                .iter()
                .filter(|s| {
                    name.starts_with(&s.name)
                        && if with_check {
                            s.check == Some(check)
                        } else {
                            s.check.is_none()
                        }
                })
                .max_by_key(|s| s.name.len())
            {
                chain.push(s.entry);
            }
        }
        let base = match builtin {
            Some(b) => b,
            None => {
                chain.push(self.default);
                Self::GENERIC
            }
        };
        Tolerance {
            abs: chain.iter().find_map(|e| e.abs).unwrap_or(base.abs),
            rel: chain.iter().find_map(|e| e.rel).unwrap_or(base.rel),
        }
    }

    /// Fails on an entry that matches none of `names` (a misspelt column).
    fn check_keys<'a>(
        &self,
        names: impl Iterator<Item = &'a str> + Clone,
    ) -> Result<(), CompareError> {
        for s in &self.selectors {
            if !s.name.is_empty() && !names.clone().any(|n| n.starts_with(&s.name)) {
                return Err(CompareError::ToleranceKey {
                    path: self.source.clone().unwrap_or_default(),
                    key: s.key.clone(),
                    message: format!(
                        "`{}` is not a column or figure of the reference, nor a prefix of one",
                        s.name
                    ),
                });
            }
        }
        Ok(())
    }
}

/// A run folder's `probes.csv` and `summary.json`, read back.
#[derive(Clone, Debug)]
pub struct RunRecord {
    /// The folder.
    pub dir: PathBuf,
    /// `probes.csv`.
    pub probes: ProbeHistory,
    /// `summary.json`.
    pub summary: Summary,
}

impl RunRecord {
    /// Reads `dir/probes.csv` and `dir/summary.json`. Errors name the file.
    pub fn load(dir: &Path) -> Result<Self, CompareError> {
        if !dir.is_dir() {
            return Err(CompareError::MissingFolder {
                path: dir.to_path_buf(),
            });
        }
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read_to_string(&path)
                .map(|text| (text, path.clone()))
                .map_err(|source| CompareError::Read { path, source })
        };
        let (csv, csv_path) = read("probes.csv")?;
        let probes = parse_csv(&csv, &csv_path)?;
        let (json, json_path) = read("summary.json")?;
        let mut de = serde_json::Deserializer::from_str(&json);
        let summary: Summary =
            serde_path_to_error::deserialize(&mut de).map_err(|e| CompareError::Malformed {
                path: json_path.clone(),
                message: format!("key `{}`: {}", e.path(), e.inner()),
            })?;
        Ok(Self {
            dir: dir.to_path_buf(),
            probes,
            summary,
        })
    }
}

/// Parses `probes.csv`: a header starting with `t[s]`, then rows of numbers
/// as long as the header, times ascending.
pub fn parse_csv(text: &str, path: &Path) -> Result<ProbeHistory, CompareError> {
    let malformed = |line: usize, message: String| CompareError::Malformed {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut lines = text.lines().enumerate();
    let columns: Vec<String> = match lines.next() {
        Some((_, header)) => header.split(',').map(|c| c.trim().to_string()).collect(),
        None => return Err(malformed(1, "empty file, expected a header".into())),
    };
    if columns.first().map(String::as_str) != Some("t[s]") {
        return Err(malformed(1, "the header must start with `t[s]`".into()));
    }
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for (k, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let row = line
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| malformed(k + 1, format!("not a number: {e}")))?;
        if row.len() != columns.len() {
            return Err(malformed(
                k + 1,
                format!("{} values, the header has {}", row.len(), columns.len()),
            ));
        }
        if let Some(previous) = rows.last()
            && row[0].partial_cmp(&previous[0]).is_none_or(|o| o.is_lt())
        {
            return Err(malformed(k + 1, "times must ascend".into()));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(malformed(2, "no rows".into()));
    }
    Ok(ProbeHistory { columns, rows })
}

/// One check of a comparison.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Check {
    /// Column or figure name.
    pub column: String,
    /// What was compared.
    pub check: CheckKind,
    /// Time of the worst sample (values over time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<f64>,
    /// The reference's value (`None`: it has no such column).
    pub reference: Option<f64>,
    /// The run's value (`None`: it has no such column).
    pub run: Option<f64>,
    /// |run − reference| (`None` for a missing column).
    pub deviation: Option<f64>,
    /// abs + rel · scale.
    pub allowed: f64,
    /// The tolerance applied.
    pub tolerance: Tolerance,
    /// Whether the check passed.
    pub pass: bool,
    /// A remark (which folder lacks the column).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl Check {
    fn new(
        column: &str,
        check: CheckKind,
        reference: f64,
        run: f64,
        scale: f64,
        tolerance: Tolerance,
    ) -> Self {
        let deviation = (run - reference).abs();
        let allowed = tolerance.allowed(scale);
        Self {
            column: column.to_string(),
            check,
            time: None,
            reference: Some(reference),
            run: Some(run),
            // NaN against a number fails; NaN against NaN (neither is a
            // number) cannot come from a completed run.
            deviation: Some(if run == reference { 0.0 } else { deviation }),
            allowed,
            tolerance,
            pass: run == reference || deviation <= allowed,
            note: None,
        }
    }

    fn missing(column: &str, note: &str) -> Self {
        Self {
            column: column.to_string(),
            check: CheckKind::Missing,
            time: None,
            reference: None,
            run: None,
            deviation: None,
            allowed: 0.0,
            tolerance: Tolerance::rel(0.0),
            pass: false,
            note: Some(note.to_string()),
        }
    }

    /// Deviation over allowed (infinite for a failure with nothing allowed
    /// or a missing column): the sort key of the table.
    pub fn ratio(&self) -> f64 {
        match self.deviation {
            Some(0.0) => 0.0,
            Some(d) if d.is_nan() => f64::INFINITY,
            Some(d) if self.allowed > 0.0 => d / self.allowed,
            _ => f64::INFINITY,
        }
    }
}

/// A run compared with a reference: every check, worst first.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The reference folder.
    pub reference: String,
    /// The tolerance file used (`None`: built-in defaults).
    pub tolerances: Option<String>,
    /// `pass` or `regression`.
    pub verdict: String,
    /// Checks made.
    pub checks_total: usize,
    /// Checks failed.
    pub checks_failed: usize,
    /// Every check, worst first (failures first, then by deviation over allowed).
    pub checks: Vec<Check>,
}

/// A reference run folder with its tolerances, read before the run so that
/// a bad reference fails at once.
#[derive(Clone, Debug)]
pub struct Reference {
    /// `probes.csv` and `summary.json` of the reference.
    pub record: RunRecord,
    /// The tolerances: `--tolerances FILE`, else `DIR/tolerances.toml`, else built-in.
    pub tolerances: Tolerances,
}

impl Reference {
    /// Reads the reference folder `dir` and its tolerances (`tolerances`,
    /// else `dir/tolerances.toml` if there is one). The reference must be a
    /// completed run.
    pub fn load(dir: &Path, tolerances: Option<&Path>) -> Result<Self, CompareError> {
        let record = RunRecord::load(dir)?;
        if record.summary.status != "completed" {
            return Err(CompareError::Malformed {
                path: dir.join("summary.json"),
                message: format!(
                    "status `{}`: a reference must be a completed run",
                    record.summary.status
                ),
            });
        }
        let in_folder = dir.join(TOLERANCE_FILE_NAME);
        let tolerances = match tolerances {
            Some(file) => Tolerances::load(file)?,
            None if in_folder.is_file() => Tolerances::load(&in_folder)?,
            None => Tolerances::builtin(),
        };
        let names: Vec<String> = record.probes.columns[1..]
            .iter()
            .cloned()
            .chain(scalar_figures(&record.summary).into_iter().map(|(n, _)| n))
            .collect();
        tolerances.check_keys(names.iter().map(String::as_str))?;
        Ok(Self { record, tolerances })
    }

    /// Compares a run with this reference.
    pub fn compare(&self, run: &RunRecord) -> Comparison {
        let checks = compare_records(&self.record, run, &self.tolerances);
        let failed = checks.iter().filter(|c| !c.pass).count();
        Comparison {
            reference: self.record.dir.display().to_string(),
            tolerances: self
                .tolerances
                .source
                .as_ref()
                .map(|p| p.display().to_string()),
            verdict: if failed == 0 { "pass" } else { "regression" }.to_string(),
            checks_total: checks.len(),
            checks_failed: failed,
            checks,
        }
    }
}

/// The scalar figures of a summary that are compared, by name.
fn scalar_figures(s: &Summary) -> Vec<(String, Option<f64>)> {
    let mut out = vec![
        ("steps".to_string(), Some(s.steps as f64)),
        ("simulated_time".to_string(), Some(s.simulated_time)),
        (
            "particles.fluid".to_string(),
            Some(s.particles.fluid as f64),
        ),
        (
            "particles.fluid_removed".to_string(),
            Some(s.particles.fluid_removed as f64),
        ),
        ("particles.wall".to_string(), Some(s.particles.wall as f64)),
        (
            "particles.dummy_wall".to_string(),
            Some(s.particles.dummy_wall as f64),
        ),
        ("particles.body".to_string(), Some(s.particles.body as f64)),
        (
            "ppe.mean_iterations".to_string(),
            Some(s.ppe.mean_iterations),
        ),
    ];
    if let Some(w) = &s.wedge {
        out.extend([
            ("wedge.impact_velocity".to_string(), w.impact_velocity),
            ("wedge.impact_time".to_string(), w.impact_time),
            (
                "wedge.min_velocity_after_impact".to_string(),
                w.min_velocity_after_impact,
            ),
            ("wedge.max_force".to_string(), Some(w.max_force)),
        ]);
    }
    out
}

/// Linear interpolation of `(times, values)` at `t`; `None` outside the
/// samples' time span. `times` must ascend.
pub fn interpolate(times: &[f64], values: &[f64], t: f64) -> Option<f64> {
    let (first, last) = (*times.first()?, *times.last()?);
    if t < first || t > last {
        return None;
    }
    // First sample at or after t.
    let k = times.partition_point(|&x| x < t);
    if times[k] == t || k == 0 {
        return Some(values[k]);
    }
    let (t0, t1) = (times[k - 1], times[k]);
    let f = (t - t0) / (t1 - t0);
    Some(values[k - 1] + f * (values[k] - values[k - 1]))
}

/// Whether two time columns are the same samples (row by row comparison).
fn same_times(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-12 * x.abs().max(1.0))
}

/// Every check of `run` against `reference`, worst first.
pub fn compare_records(
    reference: &RunRecord,
    run: &RunRecord,
    tolerances: &Tolerances,
) -> Vec<Check> {
    let mut checks = Vec::new();
    let (rp, up) = (&reference.probes, &run.probes);
    let ref_times: Vec<f64> = rp.rows.iter().map(|r| r[0]).collect();
    let run_times: Vec<f64> = up.rows.iter().map(|r| r[0]).collect();
    let row_by_row = same_times(&ref_times, &run_times);

    for (rk, name) in rp.columns.iter().enumerate().skip(1) {
        let Some(uk) = up.columns.iter().position(|c| c == name) else {
            checks.push(Check::missing(name, "in the reference, not in the run"));
            continue;
        };
        let ref_values: Vec<f64> = rp.rows.iter().map(|r| r[rk]).collect();
        let run_values: Vec<f64> = up.rows.iter().map(|r| r[uk]).collect();
        let scale = ref_values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tolerance = tolerances.for_check(name, CheckKind::Values);
        // The worst sample: (deviation, time, reference, run).
        let mut worst: Option<(f64, f64, f64, f64)> = None;
        for (k, (&t, &r)) in ref_times.iter().zip(&ref_values).enumerate() {
            let u = if row_by_row {
                Some(run_values[k])
            } else {
                interpolate(&run_times, &run_values, t)
            };
            let Some(u) = u else { continue };
            let d = if u == r { 0.0 } else { (u - r).abs() };
            let d = if d.is_nan() { f64::INFINITY } else { d };
            if worst.is_none_or(|w| d > w.0) {
                worst = Some((d, t, r, u));
            }
        }
        match worst {
            Some((_, t, r, u)) => {
                let mut c = Check::new(name, CheckKind::Values, r, u, scale, tolerance);
                c.time = Some(t);
                checks.push(c);
            }
            None => {
                let mut c = Check::missing(name, "no run sample within the reference's time span");
                c.check = CheckKind::Values;
                checks.push(c);
            }
        }
    }
    for name in up.columns.iter().skip(1) {
        if !rp.columns.contains(name) {
            checks.push(Check::missing(name, "in the run, not in the reference"));
        }
    }

    // Extremes of summary.json, for the columns both have.
    for re in &reference.summary.probes {
        let Some(ue) = run.summary.probes.iter().find(|e| e.column == re.column) else {
            continue; // reported above as a missing column
        };
        let name = re.column.as_str();
        let scale = re.min.abs().max(re.max.abs());
        let mut add = |kind: CheckKind, r: f64, u: f64| {
            checks.push(Check::new(
                name,
                kind,
                r,
                u,
                scale,
                tolerances.for_check(name, kind),
            ));
        };
        add(CheckKind::Min, re.min, ue.min);
        add(CheckKind::Max, re.max, ue.max);
        match (&re.noise, &ue.noise) {
            (Some(rn), Some(un)) => {
                add(CheckKind::SmoothedMin, rn.smoothed_min, un.smoothed_min);
                add(CheckKind::SmoothedMax, rn.smoothed_max, un.smoothed_max);
                add(CheckKind::Noise, rn.noise, un.noise);
            }
            (Some(_), None) => {
                let mut c = Check::missing(name, "the reference has a noise figure, the run none");
                c.check = CheckKind::Noise;
                checks.push(c);
            }
            _ => {}
        }
    }

    // Scalar figures.
    let run_figures = scalar_figures(&run.summary);
    for (name, r) in scalar_figures(&reference.summary) {
        let u = run_figures
            .iter()
            .find(|(n, _)| *n == name)
            .and_then(|(_, v)| *v);
        let tolerance = tolerances.for_check(&name, CheckKind::Value);
        match (r, u) {
            (Some(r), Some(u)) => {
                checks.push(Check::new(&name, CheckKind::Value, r, u, r, tolerance))
            }
            (None, None) => {}
            (Some(_), None) => {
                let mut c = Check::missing(&name, "in the reference, not in the run");
                c.check = CheckKind::Value;
                checks.push(c);
            }
            (None, Some(_)) => {
                let mut c = Check::missing(&name, "in the run, not in the reference");
                c.check = CheckKind::Value;
                checks.push(c);
            }
        }
    }

    checks.sort_by(|a, b| a.pass.cmp(&b.pass).then(b.ratio().total_cmp(&a.ratio())));
    checks
}

/// A number for the table: 4 significant digits.
fn num(v: Option<f64>) -> String {
    match v {
        None => "—".to_string(),
        Some(0.0) => "0".to_string(),
        Some(v) if v.fract() == 0.0 && v.abs() < 1e9 => format!("{v:.0}"),
        Some(v) if v.abs() >= 1e-3 && v.abs() < 1e5 => {
            let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
            format!("{v:.digits$}")
        }
        Some(v) => format!("{v:.3e}"),
    }
}

impl Comparison {
    /// Whether every check passed.
    pub fn passed(&self) -> bool {
        self.checks_failed == 0
    }

    /// The `top` worst checks as a text table, worst first.
    pub fn table(&self, top: usize) -> String {
        let header = [
            "column",
            "check",
            "reference",
            "run",
            "deviation",
            "allowed",
            "result",
        ];
        let rows: Vec<[String; 7]> = self
            .checks
            .iter()
            .take(top)
            .map(|c| {
                let check = match (c.check, c.time, &c.note) {
                    (CheckKind::Values, Some(t), _) => format!("values @ t={t:.4}"),
                    (_, _, Some(note)) => format!("{} ({note})", c.check.name()),
                    _ => c.check.name().to_string(),
                };
                [
                    c.column.clone(),
                    check,
                    num(c.reference),
                    num(c.run),
                    num(c.deviation),
                    num(Some(c.allowed)),
                    if c.pass { "pass" } else { "FAIL" }.to_string(),
                ]
            })
            .collect();
        let mut widths = header.map(str::len);
        for row in &rows {
            for (w, cell) in widths.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        let mut out = String::new();
        let mut line = |cells: &[String]| {
            let mut text = String::new();
            for (k, (cell, w)) in cells.iter().zip(widths).enumerate() {
                let pad = w.saturating_sub(cell.chars().count());
                if (2..=5).contains(&k) {
                    let _ = write!(text, "{}{cell}  ", " ".repeat(pad));
                } else {
                    let _ = write!(text, "{cell}{}  ", " ".repeat(pad));
                }
            }
            out.push_str(text.trim_end());
            out.push('\n');
        };
        line(&header.map(String::from));
        for row in &rows {
            line(row);
        }
        out
    }

    /// One line: the verdict, counts and the reference.
    pub fn verdict_line(&self) -> String {
        let tolerances = self
            .tolerances
            .as_deref()
            .map_or("built-in tolerances".to_string(), |t| {
                format!("tolerances {t}")
            });
        if self.passed() {
            format!(
                "compare: PASS: all {} checks within tolerance of {} ({tolerances})",
                self.checks_total, self.reference
            )
        } else {
            let columns: Vec<&str> = {
                let mut seen: Vec<&str> = Vec::new();
                for c in self.checks.iter().filter(|c| !c.pass) {
                    if !seen.contains(&c.column.as_str()) {
                        seen.push(&c.column);
                    }
                }
                seen
            };
            let shown = columns
                .iter()
                .take(5)
                .copied()
                .collect::<Vec<_>>()
                .join(", ");
            let more = if columns.len() > 5 { ", …" } else { "" };
            format!(
                "compare: REGRESSION: {} of {} checks out of tolerance of {} ({tolerances}); failing: {shown}{more}",
                self.checks_failed, self.checks_total, self.reference
            )
        }
    }

    /// Writes the comparison as pretty JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<(), CompareError> {
        let write = |source| CompareError::Write {
            path: path.to_path_buf(),
            source,
        };
        let text =
            serde_json::to_string_pretty(self).map_err(|e| write(std::io::Error::other(e)))?;
        write_atomically(path, (text + "\n").as_bytes()).map_err(write)
    }
}

/// Writes the reference folder `reference_dir` from the completed run in
/// `run_dir`: its `probes.csv` and `summary.json`, and `case.toml`, the
/// case as run (`case`: overrides applied), so that
/// `--case DIR/case.toml --compare DIR` replays and checks it. The case's
/// `solver.threads` is kept as given (0, all cores, by default), not the
/// count this machine used: results do not depend on it, and the reference
/// replays on any machine. A `tolerances.toml` already there is kept.
pub fn bless(run_dir: &Path, case: &CaseFile, reference_dir: &Path) -> Result<(), CompareError> {
    std::fs::create_dir_all(reference_dir).map_err(|source| CompareError::Write {
        path: reference_dir.to_path_buf(),
        source,
    })?;
    // Read back first: a run folder that is not what the runner writes is
    // not blessed.
    let record = RunRecord::load(run_dir)?;
    if record.summary.status != "completed" {
        return Err(CompareError::Malformed {
            path: run_dir.join("summary.json"),
            message: format!(
                "status `{}`: only a completed run can be blessed",
                record.summary.status
            ),
        });
    }
    for name in ["probes.csv", "summary.json"] {
        let from = run_dir.join(name);
        let bytes = std::fs::read(&from).map_err(|source| CompareError::Read {
            path: from.clone(),
            source,
        })?;
        let to = reference_dir.join(name);
        write_atomically(&to, &bytes).map_err(|source| CompareError::Write { path: to, source })?;
    }
    let text = format!(
        "# A reference run, written by `mps-lab --no-window --bless` from {}:\n\
         # the case as run, with the command line's --set and --until applied and\n\
         # every default written out (solver.threads as the case gave it; results\n\
         # do not depend on it). Replay and check it with\n\
         # `mps-lab --no-window --case <this folder>/case.toml --compare <this folder>`.\n\n{}",
        record.summary.case_source,
        case.to_toml()
    );
    let to = reference_dir.join("case.toml");
    write_atomically(&to, text.as_bytes())
        .map_err(|source| CompareError::Write { path: to, source })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::{ParticleCounts, PpeSummary, ProbeExtremes};

    /// A run record of two columns, `p[Pa]` = 100 sin(20 t) and `h[m]` =
    /// 0.3 − t, sampled at `times`.
    fn record(times: &[f64]) -> RunRecord {
        let columns = vec!["t[s]".to_string(), "p[Pa]".into(), "h[m]".into()];
        let rows: Vec<Vec<f64>> = times
            .iter()
            .map(|&t| vec![t, 100.0 * (20.0 * t).sin(), 0.3 - t])
            .collect();
        let extremes = |k: usize| {
            let values: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            ProbeExtremes {
                column: columns[k].clone(),
                min: values.iter().copied().fold(f64::INFINITY, f64::min),
                max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                time_of_max: 0.0,
                noise: None,
                wedge_speed_at_smoothed_max: None,
                wagner_peak_along_record: None,
            }
        };
        let summary = Summary {
            case: "test".into(),
            case_source: "test.toml".into(),
            status: "completed".into(),
            steps: (times.len() - 1) as u64,
            simulated_time: *times.last().expect("times"),
            wall_time: 1.0,
            threads: 2,
            particles: ParticleCounts {
                fluid: 100,
                fluid_removed: 0,
                wall: 20,
                dummy_wall: 40,
                body: 0,
            },
            probes: vec![extremes(1), extremes(2)],
            ppe: PpeSummary {
                mean_iterations: 20.0,
                max_iterations: 25,
                max_residual: 1e-7,
                unconverged_steps: 0,
            },
            retries: Default::default(),
            wedge: None,
        };
        RunRecord {
            dir: PathBuf::from("reference"),
            probes: ProbeHistory { columns, rows },
            summary,
        }
    }

    fn times(n: usize, end: f64) -> Vec<f64> {
        (0..=n).map(|k| end * k as f64 / n as f64).collect()
    }

    fn failing(checks: &[Check]) -> Vec<(String, CheckKind)> {
        checks
            .iter()
            .filter(|c| !c.pass)
            .map(|c| (c.column.clone(), c.check))
            .collect()
    }

    #[test]
    fn interpolation_is_linear_between_samples_and_none_outside() {
        let t = [0.0, 1.0, 3.0];
        let v = [0.0, 10.0, 30.0];
        assert_eq!(interpolate(&t, &v, 0.0), Some(0.0));
        assert_eq!(interpolate(&t, &v, 0.5), Some(5.0));
        assert_eq!(interpolate(&t, &v, 1.0), Some(10.0));
        assert_eq!(interpolate(&t, &v, 2.0), Some(20.0));
        assert_eq!(interpolate(&t, &v, 3.0), Some(30.0));
        assert_eq!(interpolate(&t, &v, 3.5), None);
        assert_eq!(interpolate(&t, &v, -0.1), None);
        assert_eq!(interpolate(&[], &[], 0.0), None);
    }

    #[test]
    fn an_identical_run_passes_every_check() {
        let r = record(&times(100, 0.1));
        let checks = compare_records(&r, &r.clone(), &Tolerances::builtin());
        assert!(checks.iter().all(|c| c.pass && c.deviation == Some(0.0)));
        // Two columns × (values, min, max) and eight scalar figures.
        assert_eq!(checks.len(), 2 * 3 + 8);
    }

    #[test]
    fn different_sample_times_are_interpolated() {
        // The same smooth signals sampled at other times agree within the
        // linear interpolation's error, far inside 0.5% of the range.
        let reference = record(&times(100, 0.1));
        let mut run = record(&times(137, 0.1));
        run.summary.steps = reference.summary.steps;
        let checks = compare_records(&reference, &run, &Tolerances::builtin());
        assert_eq!(failing(&checks), []);
        let values = checks
            .iter()
            .find(|c| c.column == "p[Pa]" && c.check == CheckKind::Values)
            .expect("values check");
        assert!(values.deviation.expect("deviation") > 0.0);
    }

    #[test]
    fn a_perturbed_column_is_detected_and_listed_first() {
        let reference = record(&times(100, 0.1));
        let mut run = reference.clone();
        // 2% of the pressure range added over the second half.
        for row in run.probes.rows.iter_mut().skip(50) {
            row[1] += 2.0;
        }
        let checks = compare_records(&reference, &run, &Tolerances::builtin());
        assert_eq!(failing(&checks), [("p[Pa]".to_string(), CheckKind::Values)]);
        let worst = &checks[0];
        assert_eq!(worst.column, "p[Pa]");
        assert!(!worst.pass);
        assert!((worst.deviation.expect("deviation") - 2.0).abs() < 1e-9);
        assert!(
            (worst.allowed - 0.5).abs() < 1e-3,
            "0.5% of a range of 100 Pa"
        );
        assert!(worst.time.expect("time") >= 0.05);
        // A looser tolerance for that column lets it pass.
        let loose = Tolerances::parse("[p]\nrel = 0.05\n", Path::new("t.toml")).expect("parses");
        assert_eq!(failing(&compare_records(&reference, &run, &loose)), []);
    }

    #[test]
    fn a_missing_column_is_a_failure_naming_it() {
        let reference = record(&times(50, 0.05));
        let mut run = reference.clone();
        run.probes.columns.truncate(2);
        for row in &mut run.probes.rows {
            row.truncate(2);
        }
        run.summary.probes.truncate(1);
        let reference_dir = tempfile::tempdir().expect("temp dir");
        let comparison = Reference {
            record: reference,
            tolerances: Tolerances::builtin(),
        }
        .compare(&run);
        assert!(!comparison.passed());
        assert_eq!(comparison.verdict, "regression");
        assert_eq!(comparison.checks_failed, 1);
        assert_eq!(comparison.checks[0].column, "h[m]");
        assert_eq!(comparison.checks[0].check, CheckKind::Missing);
        assert!(comparison.table(10).contains("h[m]"));
        assert!(comparison.verdict_line().contains("failing: h[m]"));
        // A column the reference lacks fails too.
        let extra = Reference {
            record: run.clone(),
            tolerances: Tolerances::builtin(),
        }
        .compare(&record(&times(50, 0.05)));
        assert_eq!(
            failing(&extra.checks),
            [("h[m]".to_string(), CheckKind::Missing)]
        );
        // compare.json is written and reads back.
        let path = reference_dir.path().join(COMPARE_FILE_NAME);
        comparison.write(&path).expect("written");
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("JSON");
        assert_eq!(json["verdict"], "regression");
        assert_eq!(json["checks"][0]["column"], "h[m]");
    }

    #[test]
    fn a_changed_step_count_or_particle_count_fails() {
        let reference = record(&times(100, 0.1));
        let mut run = reference.clone();
        run.summary.steps += 1;
        assert_eq!(
            failing(&compare_records(&reference, &run, &Tolerances::builtin())),
            []
        );
        run.summary.steps += 1;
        run.summary.particles.fluid -= 1;
        assert_eq!(
            failing(&compare_records(&reference, &run, &Tolerances::builtin())),
            [
                ("particles.fluid".to_string(), CheckKind::Value),
                ("steps".to_string(), CheckKind::Value)
            ]
        );
    }

    #[test]
    fn tolerance_entries_resolve_most_specific_first() {
        let text = r#"
            [default]
            rel = 0.01
            ["P1"]
            rel = 0.05
            ["P1[Pa]/noise"]
            abs = 3
            ["/noise"]
            rel = 0.2
            ["ppe.mean_iterations"]
            rel = 0.5
        "#;
        let t = Tolerances::parse(text, Path::new("tol.toml")).expect("parses");
        let tol = |name: &str, kind| t.for_check(name, kind);
        assert_eq!(tol("P1[Pa]", CheckKind::Values), Tolerance::rel(0.05));
        assert_eq!(tol("P2[Pa]", CheckKind::Values), Tolerance::rel(0.01));
        assert_eq!(tol("P2[Pa]", CheckKind::Max), Tolerance::rel(0.01));
        // NAME/CHECK beats NAME (an integer is a number too); its
        // missing `rel` comes from `["P1"]`.
        assert_eq!(
            tol("P1[Pa]", CheckKind::Noise),
            Tolerance {
                abs: 3.0,
                rel: 0.05
            }
        );
        assert_eq!(tol("P2[Pa]", CheckKind::Noise), Tolerance::rel(0.2));
        assert_eq!(
            tol("ppe.mean_iterations", CheckKind::Value),
            Tolerance::rel(0.5)
        );
        // [default] does not loosen the built-in exact counts.
        assert_eq!(
            tol("particles.fluid", CheckKind::Value),
            Tolerance { abs: 0.0, rel: 0.0 }
        );
        assert_eq!(
            tol("wedge.max_force", CheckKind::Value),
            Tolerance::rel(0.01)
        );
        let builtin = Tolerances::builtin();
        assert_eq!(
            builtin.for_check("x", CheckKind::Values),
            Tolerances::GENERIC
        );
        assert_eq!(builtin.for_check("x", CheckKind::Noise), Tolerances::NOISE);
        assert_eq!(
            builtin.for_check("steps", CheckKind::Value),
            Tolerance { abs: 1.0, rel: 0.0 }
        );
    }

    #[test]
    fn bad_tolerance_files_name_the_file_and_key() {
        let error = |text: &str| {
            Tolerances::parse(text, Path::new("refs/tolerances.toml"))
                .expect_err("rejected")
                .to_string()
        };
        let e = error("[P1]\nrell = 0.1\n");
        assert!(e.starts_with("refs/tolerances.toml: key `P1"), "{e}");
        assert!(e.contains("rell"), "{e}");
        let e = error("[P1]\nrel = \"big\"\n");
        assert!(e.contains("key `P1.rel`"), "{e}");
        let e = error("[P1]\nrel = -0.1\n");
        assert!(
            e.contains("key `P1.rel`") && e.contains("out of range"),
            "{e}"
        );
        let e = error("[\"P1/peak\"]\nrel = 0.1\n");
        assert!(
            e.contains("key `P1/peak`") && e.contains("unknown check"),
            "{e}"
        );
        let e = error("P1 = 0.1\n");
        assert!(
            e.contains("key `P1`") && e.contains("expected a table"),
            "{e}"
        );
        let e = error("[P1\nrel = 0.1\n");
        assert!(e.starts_with("refs/tolerances.toml: not valid TOML"), "{e}");
        // A key that matches no column of the reference.
        let t = Tolerances::parse("[Q9]\nrel = 0.1\n", Path::new("tol.toml")).expect("parses");
        let e = t
            .check_keys(["P1[Pa]", "steps"].into_iter())
            .expect_err("rejected")
            .to_string();
        assert!(e.contains("tol.toml: key `Q9`"), "{e}");
    }

    #[test]
    fn csv_errors_name_the_file_and_line() {
        let path = Path::new("ref/probes.csv");
        let e = |text: &str| parse_csv(text, path).expect_err("rejected").to_string();
        assert!(e("").contains("ref/probes.csv: malformed: line 1"));
        assert!(e("time,p\n0,1\n").contains("line 1: the header must start with `t[s]`"));
        assert!(e("t[s],p[Pa]\n0,1\n0.1,x\n").contains("line 3: not a number"));
        assert!(e("t[s],p[Pa]\n0,1\n0.1\n").contains("line 3: 1 values, the header has 2"));
        assert!(e("t[s],p[Pa]\n0.1,1\n0,1\n").contains("line 3: times must ascend"));
        assert!(e("t[s],p[Pa]\n").contains("no rows"));
        let ok = parse_csv("t[s],p[Pa]\n0.000e0,1.5e0\n1.0e-3,2.5e0\n", path).expect("parses");
        assert_eq!(ok.rows, [vec![0.0, 1.5], vec![1e-3, 2.5]]);
    }
}
