//! Means over starts (`starts` in a sweep file): one run's probe peaks
//! depend on where the particle lattice sits under the body, by up to half
//! again at the wedge's spacings (docs/pressure.md, "The 30° entry over a
//! whole lattice period of starts"), so a figure worth quoting is a mean
//! over starts spread across the lattice's period, with its standard error.
//! Each combination of the other `[vary]` entries is a group; `starts.csv`
//! and `starts.md` give each group's means over its runs, and how far the
//! groups' means lie apart.

use std::fmt::Write as _;

use crate::compare::interpolate;
use crate::run::ProbeHistory;
use crate::signal::{moving_mean, noise_figure};
use crate::validation::{FineFigures, wagner_cp_theory, wedge_entry};

use super::{Reference, Row, Sweep, csv_field, number, short};

/// What one run gives the table of means over starts.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunFigures {
    /// `½ρV²` at impact (a falling body) or of the constant entry speed, Pa.
    pub dynamic: Option<f64>,
    /// Downward speed at impact, m/s.
    pub impact_speed: Option<f64>,
    /// Time-weighted mean vertical body force from impact to the end, N/m.
    pub mean_force_after_impact: Option<f64>,
    /// Each pressure column's smoothed peak, Pa.
    pub peaks: Vec<Option<f64>>,
    /// Each pressure column's noise figure, Pa.
    pub noise: Vec<Option<f64>>,
    /// The width the peaks were smoothed over, s (the widest of the columns').
    pub peak_window: f64,
    /// The record's times after impact, s (empty without an impact).
    pub times_after_impact: Vec<f64>,
    /// Each pressure column's moving mean over the peak window, Pa, at
    /// `times_after_impact` (empty without an impact).
    pub smoothed: Vec<Vec<f64>>,
    /// The step the group's mean signal is sampled at, s: a twentieth of
    /// the asked window.
    pub series_step: f64,
}

/// `values` at `from`, `from + step`, … up to the last of `times`, linearly
/// interpolated (the first value held before the first sample).
fn sample(times: &[f64], values: &[f64], from: f64, step: f64) -> Vec<f64> {
    let Some(&first) = times.first() else {
        return Vec::new();
    };
    (0..)
        .map(|k| from + k as f64 * step)
        .map_while(|t| interpolate(times, values, t.max(first)))
        .collect()
}

impl RunFigures {
    /// From a finished run's record and its summary's impact time and
    /// speed (for a constant-speed entry, its contact and speed where the
    /// summary has none): `pressure_columns` are the sweep's pressure
    /// columns, `peak_window` the width to smooth peaks over (the case's
    /// noise window if `None`).
    pub fn from_record(
        history: &ProbeHistory,
        (impact_time, impact_speed): (Option<f64>, Option<f64>),
        case: &crate::case::CaseFile,
        pressure_columns: &[String],
        peak_window: Option<f64>,
    ) -> Self {
        let entry = wedge_entry(case).ok();
        let impact_time = impact_time.or(entry.map(|(_, _, contact)| contact));
        let impact_speed = impact_speed.or(entry.map(|(_, speed, _)| speed));
        let noise_window = case.output.noise_window;
        let fine = FineFigures::from_record(history, impact_time, impact_speed, noise_window);
        let window = peak_window.unwrap_or(noise_window);
        let times: Vec<f64> = history.rows.iter().map(|r| r[0]).collect();
        let mut figures = Self {
            dynamic: impact_speed
                .map(|v| 0.5 * case.fluid.density * v * v)
                .filter(|q| *q > 0.0),
            impact_speed,
            mean_force_after_impact: fine.mean_force_after_impact,
            times_after_impact: impact_time
                .map(|t0| times.iter().map(|t| t - t0).collect())
                .unwrap_or_default(),
            series_step: window / 20.0,
            ..Self::default()
        };
        for name in pressure_columns {
            let found = fine.probes.iter().find(|(c, _)| c == name);
            let column = history.columns.iter().position(|c| c == name);
            let (Some((_, noise)), Some(k)) = (found, column) else {
                figures.peaks.push(None);
                figures.noise.push(None);
                figures.smoothed.push(Vec::new());
                continue;
            };
            let values: Vec<f64> = history.rows.iter().map(|r| r[k]).collect();
            let peak = if window == noise_window {
                *noise
            } else {
                noise_figure(&times, &values, window)
            };
            figures.peak_window = figures.peak_window.max(peak.window);
            figures.peaks.push(Some(peak.smoothed_max));
            figures.noise.push(Some(noise.noise));
            figures.smoothed.push(if impact_time.is_some() {
                moving_mean(&times, &values, peak.window)
            } else {
                Vec::new()
            });
        }
        figures
    }
}

/// Mean, standard error and range of one figure over a group's runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stat {
    /// Runs that have the figure.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean (sample deviation over √n); 0 for one run.
    pub se: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
}

impl Stat {
    /// Of the finite values; `None` if there are none.
    pub fn of(values: impl IntoIterator<Item = f64>) -> Option<Self> {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let se = if n > 1 {
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (var / n as f64).sqrt()
        } else {
            0.0
        };
        Some(Self {
            n,
            mean,
            se,
            min: v.iter().copied().fold(f64::INFINITY, f64::min),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }
}

/// One group: a combination of the non-start values and its runs' figures.
#[derive(Clone, Debug)]
pub struct Group {
    /// The non-start varied values, as labels, in the file's key order.
    pub values: Vec<String>,
    /// Points in the group.
    pub points: usize,
    /// Runs completed (the others are left out of the means).
    pub completed: usize,
    /// The error against the sweep's reference.
    pub error: Option<Stat>,
    /// Wall s per simulated s.
    pub wall_per_simulated: Option<Stat>,
    /// Impact speed, m/s.
    pub impact_speed: Option<Stat>,
    /// Mean force after impact, N/m.
    pub mean_force: Option<Stat>,
    /// Each pressure column's smoothed peak, in `unit`.
    pub peaks: Vec<Option<Stat>>,
    /// Each pressure column's noise, in `unit`.
    pub noise: Vec<Option<Stat>>,
    /// The mean over the runs of each pressure column's smoothed signal
    /// from impact, with its standard error, in `unit`, against the time
    /// after impact scaled to the group's mean impact speed (empty where
    /// a run has no impact, or the runs ask different steps).
    pub series: Vec<Vec<(f64, f64)>>,
    /// Its sampling step, s.
    pub series_step: f64,
}

impl Group {
    /// Each pressure column's largest mean smoothed signal: the peak of the
    /// mean over the starts, which the starts' scatter in time and height
    /// does not lift as it lifts the mean of the runs' own peaks.
    pub fn peaks_of_mean(&self) -> Vec<Option<f64>> {
        self.series
            .iter()
            .map(|s| s.iter().map(|(m, _)| *m).reduce(f64::max))
            .collect()
    }

    /// When each mean signal peaks, s after impact.
    pub fn peak_times_of_mean(&self) -> Vec<Option<f64>> {
        self.series
            .iter()
            .map(|s| {
                let (k, _) = s
                    .iter()
                    .enumerate()
                    .filter(|(_, (m, _))| m.is_finite())
                    .max_by(|a, b| a.1.0.total_cmp(&b.1.0))?;
                Some(k as f64 * self.series_step)
            })
            .collect()
    }
}

/// The groups of a sweep's rows, and the unit their pressures are in.
#[derive(Clone, Debug)]
pub struct Groups {
    /// The non-start keys, in the file's order.
    pub keys: Vec<String>,
    /// In order of each group's first point.
    pub groups: Vec<Group>,
    /// `"q"` (each run's `½ρV²`) where every completed run has one, else `"Pa"`.
    pub unit: &'static str,
    /// The widest window a peak was smoothed over, s.
    pub peak_window: f64,
}

/// The items of `per_key` (one per varied key) whose keys are not starts.
fn non_start<T: Clone>(sweep: &Sweep, per_key: &[T]) -> Vec<T> {
    per_key
        .iter()
        .zip(&sweep.start_keys)
        .filter(|(_, start)| !**start)
        .map(|(x, _)| x.clone())
        .collect()
}

/// Groups `rows` (one per point, in grid order) by their non-start values.
pub fn group(sweep: &Sweep, rows: &[Row], columns: usize) -> Groups {
    let keys = non_start(sweep, &sweep.keys);
    let label = |r: &Row| non_start(sweep, &r.values);
    let completed: Vec<&Row> = rows.iter().filter(|r| r.status == "completed").collect();
    let unit = if completed
        .iter()
        .all(|r| r.figures.as_ref().is_some_and(|f| f.dynamic.is_some()))
    {
        "q"
    } else {
        "Pa"
    };
    let mut order: Vec<Vec<String>> = Vec::new();
    for r in rows {
        let l = label(r);
        if !order.contains(&l) {
            order.push(l);
        }
    }
    let scale = |f: &RunFigures| if unit == "q" { f.dynamic } else { Some(1.0) };
    let groups = order
        .into_iter()
        .map(|values| {
            let members: Vec<&Row> = rows.iter().filter(|r| label(r) == values).collect();
            let done: Vec<&Row> = members
                .iter()
                .copied()
                .filter(|r| r.status == "completed")
                .collect();
            let figures: Vec<&RunFigures> =
                done.iter().filter_map(|r| r.figures.as_ref()).collect();
            let per_column =
                |pick: fn(&RunFigures) -> &Vec<Option<f64>>| -> Vec<Option<Stat>> {
                    (0..columns)
                        .map(|j| {
                            Stat::of(figures.iter().filter_map(|f| {
                                Some(pick(f).get(j).copied().flatten()? / scale(f)?)
                            }))
                        })
                        .collect()
                };
            let series_step = figures.first().map_or(0.0, |f| f.series_step);
            let same_step = figures.iter().all(|f| f.series_step == series_step);
            // A faster run reaches each stage of the entry sooner (Wagner's
            // wetted width grows as V t): its record is read at
            // t = τ V̄ / V for the group's time τ at the mean speed V̄.
            let speed = Stat::of(figures.iter().filter_map(|f| f.impact_speed)).map(|s| s.mean);
            let stretch = |f: &RunFigures| match (speed, f.impact_speed) {
                (Some(mean), Some(v)) if v > 0.0 => mean / v,
                _ => 1.0,
            };
            let series = (0..columns)
                .map(|j| {
                    let runs: Vec<(Vec<f64>, f64)> = figures
                        .iter()
                        .filter_map(|f| {
                            let smoothed = f.smoothed.get(j).filter(|v| !v.is_empty())?;
                            let step = series_step * stretch(f);
                            Some((
                                sample(&f.times_after_impact, smoothed, 0.0, step),
                                scale(f)?,
                            ))
                        })
                        .collect();
                    let len = runs.iter().map(|(v, _)| v.len()).min().unwrap_or(0);
                    if !same_step || runs.len() < figures.len() || len == 0 {
                        return Vec::new();
                    }
                    (0..len)
                        .map(|k| {
                            Stat::of(runs.iter().map(|(v, q)| v[k] / q))
                                .map_or((f64::NAN, f64::NAN), |s| (s.mean, s.se))
                        })
                        .collect()
                })
                .collect();
            Group {
                values,
                points: members.len(),
                series,
                series_step,
                completed: done.len(),
                error: Stat::of(done.iter().filter_map(|r| r.error)),
                wall_per_simulated: Stat::of(done.iter().filter_map(|r| r.wall_per_simulated())),
                impact_speed: Stat::of(figures.iter().filter_map(|f| f.impact_speed)),
                mean_force: Stat::of(figures.iter().filter_map(|f| f.mean_force_after_impact)),
                peaks: per_column(|f| &f.peaks),
                noise: per_column(|f| &f.noise),
            }
        })
        .collect();
    let peak_window = completed
        .iter()
        .filter_map(|r| r.figures.as_ref())
        .map(|f| f.peak_window)
        .fold(0.0, f64::max);
    Groups {
        keys,
        groups,
        unit,
        peak_window,
    }
}

/// How far apart the groups' means lie: largest over smallest, minus one,
/// for each figure that every group has and that is positive.
pub fn spread(means: impl IntoIterator<Item = Option<f64>>) -> Option<f64> {
    let v: Vec<f64> = means.into_iter().collect::<Option<Vec<f64>>>()?;
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (v.len() > 1 && lo > 0.0).then(|| hi / lo - 1.0)
}

/// Column names without their unit: `P1[Pa]` → `P1`.
fn bare(column: &str) -> &str {
    column.split('[').next().unwrap_or(column)
}

/// `starts.csv`: one row per group.
pub fn csv(groups: &Groups, columns: &[String]) -> String {
    let mut header: Vec<String> = groups.keys.clone();
    header.extend(["points", "completed", "unit"].map(String::from));
    for name in [
        "error",
        "wall_s_per_simulated_s",
        "impact_speed",
        "mean_force",
    ] {
        header.push(format!("{name}_mean"));
        header.push(format!("{name}_se"));
    }
    for c in columns {
        let c = bare(c);
        for part in ["mean", "se", "min", "max"] {
            header.push(format!("peak_{c}_{part}"));
        }
        header.push(format!("noise_{c}_mean"));
        header.push(format!("noise_{c}_max"));
        header.push(format!("peak_of_mean_{c}"));
        header.push(format!("peak_of_mean_time_{c}"));
    }
    let mut out = header
        .iter()
        .map(|h| csv_field(h))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for g in &groups.groups {
        let mut f: Vec<String> = g.values.iter().map(|v| csv_field(v)).collect();
        f.push(g.points.to_string());
        f.push(g.completed.to_string());
        f.push(groups.unit.to_string());
        for s in [g.error, g.wall_per_simulated, g.impact_speed, g.mean_force] {
            f.push(number(s.map(|s| s.mean)));
            f.push(number(s.map(|s| s.se)));
        }
        let of_mean = g.peaks_of_mean();
        let at = g.peak_times_of_mean();
        for (((p, n), m), t) in g.peaks.iter().zip(&g.noise).zip(&of_mean).zip(&at) {
            for v in [
                p.map(|s| s.mean),
                p.map(|s| s.se),
                p.map(|s| s.min),
                p.map(|s| s.max),
            ] {
                f.push(number(v));
            }
            f.push(number(n.map(|s| s.mean)));
            f.push(number(n.map(|s| s.max)));
            f.push(number(*m));
            f.push(number(*t));
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

/// `starts/<g>.csv`: group `g`'s mean smoothed signals from impact.
pub fn series_csv(group: &Group, columns: &[String], unit: &str) -> Option<String> {
    let len = group.series.iter().map(Vec::len).max()?;
    if len == 0 {
        return None;
    }
    let mut header = vec!["t_after_impact[s]".to_string()];
    for (c, series) in columns.iter().zip(&group.series) {
        if !series.is_empty() {
            let c = bare(c);
            header.push(format!("{c}_mean[{unit}]"));
            header.push(format!("{c}_se[{unit}]"));
        }
    }
    let mut out = header.join(",");
    out.push('\n');
    for k in 0..len {
        let mut f = vec![format!("{:.6e}", k as f64 * group.series_step)];
        for series in group.series.iter().filter(|s| !s.is_empty()) {
            let (m, e) = series
                .get(k)
                .map_or((None, None), |v| (Some(v.0), Some(v.1)));
            f.push(number(m));
            f.push(number(e));
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    Some(out)
}

/// A list of figures in one cell: `6.31 5.74 5.12`, `–` where missing.
fn cell(values: impl IntoIterator<Item = Option<f64>>, digits: usize) -> String {
    values
        .into_iter()
        .map(|v| v.map_or("–".into(), |x| format!("{x:.digits$}")))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The range of figures in one cell: `0.12–0.40`.
fn range(stats: &[Option<Stat>], digits: usize) -> String {
    let lo = stats
        .iter()
        .flatten()
        .map(|s| s.min)
        .fold(f64::INFINITY, f64::min);
    let hi = stats
        .iter()
        .flatten()
        .map(|s| s.max)
        .fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        format!("{lo:.digits$}–{hi:.digits$}")
    } else {
        "–".into()
    }
}

/// Wagner's Cp_max for a `wagner` sweep whose pressures are in q.
pub fn wagner_cp(sweep: &Sweep, groups: &Groups) -> Option<f64> {
    (sweep.reference == Reference::Wagner && groups.unit == "q")
        .then(|| sweep.points.first().and_then(|p| wedge_entry(&p.case).ok()))
        .flatten()
        .map(|(deadrise, _, _)| wagner_cp_theory(deadrise))
}

/// The plot title of group `g`: the sweep, the group's values, the runs.
pub fn series_title(sweep: &Sweep, groups: &Groups, g: usize) -> String {
    let group = &groups.groups[g];
    let name = std::path::Path::new(&sweep.file)
        .file_stem()
        .map_or(sweep.file.clone(), |n| n.to_string_lossy().into_owned());
    let values: Vec<String> = non_start(sweep, &sweep.short_keys())
        .iter()
        .zip(&group.values)
        .map(|(k, v)| format!("{k} = {v}"))
        .collect();
    let values = if values.is_empty() {
        String::new()
    } else {
        format!(" ({})", values.join(", "))
    };
    format!(
        "{name}{values}: mean over {} starts, ±2 standard errors",
        group.completed
    )
}

/// The section of `starts.md`.
pub fn markdown(sweep: &Sweep, groups: &Groups, columns: &[String]) -> String {
    let mut s = String::new();
    let names: Vec<&str> = columns.iter().map(|c| bare(c)).collect();
    let starts_per_group = groups.groups.iter().map(|g| g.points).max().unwrap_or(0);
    let pattern = match sweep.start_pattern {
        super::StartPattern::Grid => "every combination",
        super::StartPattern::Checkerboard => "a checkerboard of their combinations",
    };
    let _ = writeln!(s, "# Means over starts: `{}`\n", sweep.file);
    let _ = writeln!(
        s,
        "Each group of the other varied values runs from {starts_per_group} starts \
         ({}: {pattern}). Over each group's completed runs: the mean of each pressure \
         probe's smoothed peak (its largest centred moving mean over {}, or over two \
         steps where a run's steps are longer; widest here {:.1} ms) and of its noise \
         figure (RMS of raw minus the centred moving mean over the case's noise \
         window), both in {}; the peak of the mean smoothed signal (the runs' \
         signals averaged at each time after impact, each run's time scaled by its \
         impact speed over the group's mean, t·V/V̄, so that the wetted width, which \
         grows as V t, lines up: `starts/<group>.csv` and `.png`), \
         which the runs' scatter does not lift as it lifts the mean of their own peaks; \
         the standard errors (sample deviation over √n) and ranges over the runs; the \
         mean vertical body force from impact to the end and the impact speed.\n",
        sweep
            .starts
            .iter()
            .map(|n| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(" × "),
        sweep
            .peak_window
            .map_or("the case's noise window".into(), |w| format!(
                "{:.1} ms",
                w * 1e3
            )),
        groups.peak_window * 1e3,
        if groups.unit == "q" {
            "q = ½ρV² of each run's impact"
        } else {
            "Pa"
        },
    );
    let wagner = wagner_cp(sweep, groups);
    let list = names.join(" ");
    let mut header = non_start(sweep, &sweep.short_keys());
    header.push("runs".into());
    header.push(format!("mean peaks {list}, {}", groups.unit));
    if let Some(cp) = wagner {
        header.push(format!("of Wagner's Cp_max {cp:.2}"));
    }
    header.push(format!("peaks of the mean signal, {}", groups.unit));
    if wagner.is_some() {
        header.push("of Wagner's".into());
    }
    header.push("at, ms after impact".into());
    header.extend([
        "standard errors".to_string(),
        "range over runs".into(),
        format!("mean noise, {}", groups.unit),
        "noise range".into(),
        "mean force, N/m".into(),
        "impact speed, m/s".into(),
        "error".into(),
        "wall s / sim s".into(),
    ]);
    let _ = writeln!(s, "| {} |", header.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
    let digits = if groups.unit == "q" { 2 } else { 0 };
    for g in &groups.groups {
        let mut cells = g.values.clone();
        cells.push(format!("{} of {}", g.completed, g.points));
        cells.push(cell(g.peaks.iter().map(|p| p.map(|s| s.mean)), digits));
        if let Some(cp) = wagner {
            cells.push(cell(g.peaks.iter().map(|p| p.map(|s| s.mean / cp)), 3));
        }
        let of_mean = g.peaks_of_mean();
        cells.push(cell(of_mean.iter().copied(), digits));
        if let Some(cp) = wagner {
            cells.push(cell(of_mean.iter().map(|p| p.map(|x| x / cp)), 3));
        }
        cells.push(cell(
            g.peak_times_of_mean().iter().map(|t| t.map(|t| t * 1e3)),
            1,
        ));
        cells.push(cell(g.peaks.iter().map(|p| p.map(|s| s.se)), digits + 1));
        cells.push(range(&g.peaks, digits));
        cells.push(cell(g.noise.iter().map(|p| p.map(|s| s.mean)), digits));
        cells.push(range(&g.noise, digits));
        let pm = |s: Option<Stat>, d: usize| {
            s.map_or("–".into(), |s| format!("{:.d$} ± {:.d$}", s.mean, s.se))
        };
        cells.push(pm(g.mean_force, 1));
        cells.push(short(g.impact_speed.map(|s| s.mean)));
        cells.push(pm(g.error, 4));
        cells.push(short(g.wall_per_simulated.map(|s| s.mean)));
        let _ = writeln!(s, "| {} |", cells.join(" | "));
    }
    if groups.groups.len() > 1 {
        let peaks: Vec<Option<f64>> = (0..columns.len())
            .map(|j| spread(groups.groups.iter().map(|g| g.peaks[j].map(|s| s.mean))))
            .collect();
        let of_mean: Vec<Vec<Option<f64>>> =
            groups.groups.iter().map(Group::peaks_of_mean).collect();
        let signal: Vec<Option<f64>> = (0..columns.len())
            .map(|j| spread(of_mean.iter().map(|g| g.get(j).copied().flatten())))
            .collect();
        let force = spread(groups.groups.iter().map(|g| g.mean_force.map(|s| s.mean)));
        let percent = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.1}", 100.0 * x));
        let _ = writeln!(
            s,
            "\nHow far the groups' means lie apart (largest over smallest, minus one): \
             mean peaks {list} {} %; peaks of the mean signal {} %; mean force {} %.",
            peaks
                .iter()
                .map(|v| percent(*v))
                .collect::<Vec<_>>()
                .join(" "),
            signal
                .iter()
                .map(|v| percent(*v))
                .collect::<Vec<_>>()
                .join(" "),
            percent(force)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stat_has_the_sample_standard_error() {
        let s = Stat::of([1.0, 2.0, 3.0, f64::NAN]).expect("three values");
        assert_eq!((s.n, s.mean, s.min, s.max), (3, 2.0, 1.0, 3.0));
        // Sample deviation 1, over √3.
        assert!((s.se - 1.0 / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(Stat::of([5.0]).expect("one").se, 0.0);
        assert!(Stat::of([]).is_none());
    }

    #[test]
    fn a_record_is_sampled_from_its_start_by_linear_interpolation() {
        let times = [0.0, 1.0, 3.0];
        let values = [0.0, 10.0, 30.0];
        assert_eq!(
            sample(&times, &values, 0.5, 0.5),
            [5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
        );
        // Before the first sample the first value holds; nothing past the end.
        assert_eq!(sample(&times, &values, -1.0, 2.0), [0.0, 10.0, 30.0]);
        assert!(sample(&[], &[], 0.0, 1.0).is_empty());
    }

    /// Two runs whose signals are the wetted stage `V t` itself,
    /// at 1 and 2 m/s: read at `t·V/V̄` they line up, so their mean is the
    /// stage `V̄ τ` with no scatter.
    #[test]
    fn the_mean_signal_reads_each_run_at_its_own_stage() {
        let text = r#"
base = "cases/wedge45_drop.toml"
reference = "fine"
finest = { "wedge.drop_height" = 0.05 }
starts = ["wedge.drop_height"]
[vary]
"wedge.drop_height" = [0.05, 0.2]
"#;
        let sweep = Sweep::parse(text, "s.toml", std::path::Path::new(".")).expect("parses");
        let run = |k: usize, speed: f64| {
            let times: Vec<f64> = (0..=400).map(|i| i as f64 * 1e-4).collect();
            Row {
                index: k,
                values: vec![format!("{k}")],
                status: "completed".into(),
                figures: Some(RunFigures {
                    dynamic: Some(1.0),
                    impact_speed: Some(speed),
                    smoothed: vec![times.iter().map(|t| speed * t).collect()],
                    times_after_impact: times,
                    series_step: 1e-4,
                    ..RunFigures::default()
                }),
                ..Row::default()
            }
        };
        let groups = group(&sweep, &[run(0, 1.0), run(1, 2.0)], 1);
        assert_eq!(groups.groups.len(), 1, "both are starts of one group");
        let series = &groups.groups[0].series[0];
        // The slower run's record (40 ms at 1 m/s) ends at τ = 40 ms / 1.5.
        assert_eq!(series.len(), 267);
        for (k, (mean, se)) in series.iter().enumerate() {
            let stage = 1.5 * k as f64 * 1e-4;
            assert!((mean - stage).abs() < 1e-12, "{k}: {mean}");
            assert!(*se < 1e-12, "{k}: {se}");
        }
    }

    #[test]
    fn the_spread_needs_every_group() {
        assert!((spread([Some(2.0), Some(2.5)]).expect("two") - 0.25).abs() < 1e-15);
        assert_eq!(spread([Some(2.0), None]), None);
        assert_eq!(spread([Some(2.0)]), None);
    }
}
