//! The solver benchmark (`mps-lab --bench`, also `cargo bench`): median
//! wall time per step and per phase, and particle-steps per second, for
//! MPS-Basic's dam break (615 particles), the dam break at two resolutions
//! and a still tank of the paper's size, on 1 and 2 solver threads. No
//! Bevy: it times the solver alone.
//!
//! `mps-lab --bench-accuracy` measures the sandbox's accuracy presets on the
//! paper's 45° drop: what each costs and how far its results lie from the
//! finest preset's.

use std::time::Duration;

use serde::Serialize;

use crate::case::{CaseError, CaseFile, PRESETS, Preset, build_scene};
use crate::mps::{PhaseTimes, SimError, Simulation};
use crate::run::{ProbeHistory, Run, RunError};
use crate::validation::{FineReference, mean_over};

/// One benchmark scene.
#[derive(Clone, Debug)]
pub struct BenchCase {
    /// Name in the report.
    pub name: String,
    /// Case text (TOML).
    pub text: &'static str,
    /// Overrides applied to it.
    pub overrides: Vec<String>,
    /// Steps run before timing.
    pub warmup_steps: usize,
    /// Steps timed.
    pub timed_steps: usize,
}

/// The measured figures of one scene on one thread count.
#[derive(Clone, Debug, Serialize)]
pub struct BenchResult {
    /// Scene name.
    pub case: String,
    /// Solver threads.
    pub threads: usize,
    /// Particles of every kind.
    pub particles: usize,
    /// Steps timed.
    pub steps: usize,
    /// Median wall time per step, ms.
    pub median_step_ms: f64,
    /// Median per phase, ms: neighbours, explicit, PPE assembly, PPE solve, correction.
    pub median_phase_ms: [f64; 5],
    /// Mean pressure-solve iterations per step.
    pub mean_ppe_iterations: f64,
    /// Particles × steps per wall second at the median step time.
    pub particle_steps_per_second: f64,
}

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Its case is invalid.
    #[error(transparent)]
    Case(#[from] CaseError),
    /// The simulation failed.
    #[error(transparent)]
    Simulation(#[from] SimError),
    /// A run (with its probes) failed.
    #[error(transparent)]
    Run(#[from] RunError),
}

const DAM_BREAK: &str = include_str!("../cases/dam_break.toml");
const WEDGE45: &str = include_str!("../cases/wedge45_drop.toml");
const HYDROSTATIC: &str = include_str!("../cases/hydrostatic.toml");
const PEER_DAM_BREAK: &str = include_str!("../benches/peer_dam_break.toml");

/// The standard scenes: MPS-Basic's dam break (the smallest, where thread
/// overhead weighs most), the dam break at a/l0 = 20 and 40, and a still tank
/// 1.0 m × 0.52 m at l0 = 0.01 m with the paper's settings (Δt ≤ 1 ms), about 6000 particles.
pub fn standard_cases() -> Vec<BenchCase> {
    let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        BenchCase {
            name: "MPS-Basic's dam break".into(),
            text: PEER_DAM_BREAK,
            overrides: vec![],
            warmup_steps: 20,
            timed_steps: 400,
        },
        BenchCase {
            name: "dam_break a/l0=20".into(),
            text: DAM_BREAK,
            overrides: vec![],
            warmup_steps: 20,
            timed_steps: 200,
        },
        BenchCase {
            name: "dam_break a/l0=40".into(),
            text: DAM_BREAK,
            overrides: set(&["solver.l0=0.00142875"]),
            warmup_steps: 20,
            timed_steps: 100,
        },
        BenchCase {
            name: "still tank ~6000 (paper's settings)".into(),
            text: HYDROSTATIC,
            overrides: set(&[
                "tank.width=1.0",
                "tank.height=0.6",
                "fluid_block.0.x_max=1.0",
                "fluid_block.0.y_max=0.52",
                "probe.0.position=[0.5, 0.0]",
                "probe.1.position=[0.5, 0.26]",
                "probe.2.x=0.5",
                "solver.max_dt=1e-3",
                // The paper's schemes (the case file ships the mixed source).
                "solver.pressure_source=density",
                "solver.radius_laplacian=4.0",
                "solver.surface_detection=number_density",
            ]),
            warmup_steps: 50,
            timed_steps: 100,
        },
    ]
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Runs one scene on `threads` solver threads.
pub fn run_case(case: &BenchCase, threads: usize) -> Result<BenchResult, BenchError> {
    let mut overrides = case.overrides.clone();
    overrides.push(format!("solver.threads={threads}"));
    let file = CaseFile::parse(case.text, &case.name, &overrides)?;
    let scene = build_scene(&file, &case.name)?;
    let mut sim = Simulation::new(scene.setup)?;
    for _ in 0..case.warmup_steps {
        sim.step()?;
    }
    let mut phases: Vec<PhaseTimes> = Vec::with_capacity(case.timed_steps);
    let mut iterations = 0usize;
    for _ in 0..case.timed_steps {
        let stats = sim.step()?;
        iterations += stats.ppe.iterations;
        phases.push(stats.phases);
    }
    let step = median(phases.iter().map(|p| ms(p.total())).collect());
    let phase = |f: fn(&PhaseTimes) -> Duration| median(phases.iter().map(|p| ms(f(p))).collect());
    let particles = sim.particles().len();
    Ok(BenchResult {
        case: case.name.clone(),
        threads,
        particles,
        steps: case.timed_steps,
        median_step_ms: step,
        median_phase_ms: [
            phase(|p| p.neighbours),
            phase(|p| p.explicit),
            phase(|p| p.ppe_assembly),
            phase(|p| p.ppe_solve),
            phase(|p| p.correction),
        ],
        mean_ppe_iterations: iterations as f64 / case.timed_steps as f64,
        particle_steps_per_second: particles as f64 / (step * 1e-3),
    })
}

/// Wall seconds per simulated second of the paper's 45° drop.
#[derive(Clone, Debug, Serialize)]
pub struct RealTimeResult {
    /// Scene name.
    pub case: String,
    /// Solver threads.
    pub threads: usize,
    /// Simulated time run, s.
    pub simulated: f64,
    /// Median over windows of 0.05 s simulated time of wall s per simulated s.
    pub median_wall_per_simulated: f64,
    /// The same ratio over the whole run.
    pub overall_wall_per_simulated: f64,
}

/// Runs `cases/wedge45_drop.toml` for `until` s of simulated time (the fall
/// and the impact) on `threads` threads.
pub fn wedge45_real_time(threads: usize, until: f64) -> Result<RealTimeResult, BenchError> {
    let overrides = vec![format!("solver.threads={threads}")];
    let file = CaseFile::parse(WEDGE45, "wedge45_drop", &overrides)?;
    let scene = build_scene(&file, "wedge45_drop")?;
    let mut sim = Simulation::new(scene.setup)?;
    let window = 0.05;
    let mut ratios = Vec::new();
    let (mut window_wall, mut window_start) = (0.0, 0.0);
    let mut total_wall = 0.0;
    while sim.time() < until {
        let stats = sim.step()?;
        let wall = stats.phases.total().as_secs_f64();
        window_wall += wall;
        total_wall += wall;
        if sim.time() - window_start >= window {
            ratios.push(window_wall / (sim.time() - window_start));
            window_wall = 0.0;
            window_start = sim.time();
        }
    }
    Ok(RealTimeResult {
        case: "wedge45_drop".into(),
        threads,
        simulated: sim.time(),
        median_wall_per_simulated: median(ratios),
        overall_wall_per_simulated: total_wall / sim.time(),
    })
}

/// Runs every standard scene on 1 and 2 threads, printing a table as it goes.
pub fn run_standard(mut print: impl FnMut(&str)) -> Result<Vec<BenchResult>, BenchError> {
    print(&format!(
        "{:<38} {:>3} {:>6} {:>9} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6} {:>12}",
        "case",
        "thr",
        "parts",
        "step ms",
        "neigh",
        "expl",
        "asm",
        "solve",
        "corr",
        "iters",
        "part-step/s"
    ));
    let mut results = Vec::new();
    for case in standard_cases() {
        for threads in [1, 2] {
            let r = run_case(&case, threads)?;
            let [a, b, c, d, e] = r.median_phase_ms;
            print(&format!(
                "{:<38} {:>3} {:>6} {:>9.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>6.1} {:>12.3e}",
                r.case,
                r.threads,
                r.particles,
                r.median_step_ms,
                a,
                b,
                c,
                d,
                e,
                r.mean_ppe_iterations,
                r.particle_steps_per_second
            ));
            results.push(r);
        }
    }
    Ok(results)
}

/// Everything `--bench` measures (`bench.json`).
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Per-step figures of the standard scenes.
    pub steps: Vec<BenchResult>,
    /// The 45° drop's real-time ratio.
    pub wedge45: RealTimeResult,
}

/// The standard scenes, then the 45° drop's real-time ratio on 2 threads.
pub fn run_all(mut print: impl FnMut(&str)) -> Result<BenchReport, BenchError> {
    let steps = run_standard(&mut print)?;
    let rt = wedge45_real_time(2, 0.3)?;
    print(&format!(
        "wedge45_drop, 2 threads, 0 to {:.2} s: {:.1} wall s per simulated s (median of 0.05 s windows; {:.1} overall)",
        rt.simulated, rt.median_wall_per_simulated, rt.overall_wall_per_simulated
    ));
    Ok(BenchReport { steps, wedge45: rt })
}

/// Simulated time each accuracy preset runs: the fall (impact at 0.101 s)
/// and 0.4 s after it (the span the Live preset's real-time target names).
pub const ACCURACY_UNTIL: f64 = 0.5;

/// One accuracy preset on the 45° drop, 0 to [`ACCURACY_UNTIL`] s, 2 threads.
#[derive(Clone, Debug, Serialize)]
pub struct PresetResult {
    /// Preset name.
    pub preset: String,
    /// Particle spacing, m.
    pub l0: f64,
    /// Particles of every kind.
    pub particles: usize,
    /// Steps taken.
    pub steps: u64,
    /// Wall seconds of stepping per simulated second.
    pub wall_per_simulated: f64,
    /// Mean pressure-solve iterations per step.
    pub mean_ppe_iterations: f64,
    /// Most iterations in one step.
    pub max_ppe_iterations: usize,
    /// Solves that stopped at `solver.ppe_max_iterations` above the tolerance.
    pub unconverged_solves: u64,
    /// Downward wedge speed at t = 0.20 s and 0.25 s, m/s.
    pub speed: [f64; 2],
    /// Keel depth below the still water at the end, m.
    pub depth: f64,
    /// Mean vertical fluid force over 0.15..0.25 s, N/m.
    pub mean_force: f64,
    /// Mean pressure at P1..P5 over 0.12..0.22 s, Pa.
    pub mean_pressure: [f64; 5],
    /// Speed at which the keel crossed the still water, m/s.
    pub impact_speed: f64,
    /// Mean vertical fluid force from impact to the end, N/m.
    pub mean_force_after_impact: f64,
    /// Largest value of each probe's moving mean (`output.noise_window`), Pa.
    pub smoothed_peak: [f64; 5],
    /// Each probe's noise figure (RMS of raw minus the moving mean), Pa.
    pub noise: [f64; 5],
    /// Wagner's largest pressure at each probe along the run's own fall
    /// (`summary.json`'s `wagner_peak_along_record`), Pa: the theory to set
    /// beside `smoothed_peak`; NaN where the summary has none.
    pub wagner_peak: [f64; 5],
    /// `½ρV²` at the impact speed, Pa: the scale the noise is quoted in.
    pub pressure_scale: f64,
    /// Width the peaks were smoothed over, s: the case's noise window or
    /// twice the median step, whichever is wider.
    pub peak_window: f64,
    /// Each smoothed peak's relative difference from the finest preset's,
    /// that one smoothed over this preset's `peak_window`
    /// ([`FineReference`]); filled in by [`run_accuracy`].
    pub peak_difference_from_finest: Option<[f64; 5]>,
    /// The run's record, to compare the others with when this is the finest.
    #[serde(skip)]
    pub record: FineReference,
}

/// Linear interpolation of column `col` at time `t`.
fn value_at(h: &ProbeHistory, col: usize, t: f64) -> f64 {
    let k = h
        .rows
        .iter()
        .position(|r| r[0] >= t)
        .unwrap_or(h.rows.len() - 1);
    if k == 0 {
        return h.rows[0][col];
    }
    let (a, b) = (&h.rows[k - 1], &h.rows[k]);
    a[col] + (b[col] - a[col]) * (t - a[0]) / (b[0] - a[0])
}

/// Runs `cases/wedge45_drop.toml` with a preset on 2 threads.
pub fn run_preset(preset: &Preset) -> Result<PresetResult, BenchError> {
    let mut overrides = preset.overrides();
    overrides.push("solver.threads=2".to_string());
    overrides.push(format!("case.end_time={ACCURACY_UNTIL}"));
    let name = preset.label;
    let file = CaseFile::parse(WEDGE45, "wedge45_drop", &overrides)?;
    let mut run = Run::new(file, "wedge45_drop")?;
    while !run.finished() {
        run.step()?;
    }
    let h = run.history();
    let col = |prefix: &str| {
        h.column(prefix)
            .unwrap_or_else(|| panic!("the 45° drop records {prefix}"))
    };
    let (v, y, f) = (col("wedge_v"), col("wedge_y"), col("wedge_fy"));
    let end = h.rows.last().expect("rows")[0];
    let ppe = run.ppe_summary();
    let summary = run.summary("completed");
    let wedge = summary.wedge.as_ref();
    let record = FineReference::new(
        h.clone(),
        wedge.and_then(|w| w.impact_time),
        wedge.and_then(|w| w.impact_velocity),
        run.case().output.noise_window,
    );
    let figures = record.figures();
    let impact_speed = figures.impact_speed.unwrap_or(f64::NAN);
    let probes = [1, 2, 3, 4, 5].map(|k| {
        figures
            .probes
            .iter()
            .find(|(c, _)| c.starts_with(&format!("P{k}[")))
            .map(|(_, f)| *f)
            .unwrap_or_else(|| panic!("the 45° drop records P{k}"))
    });
    let wagner_peak = [1, 2, 3, 4, 5].map(|k| {
        summary
            .probes
            .iter()
            .find(|e| e.column.starts_with(&format!("P{k}[")))
            .and_then(|e| e.wagner_peak_along_record)
            .unwrap_or(f64::NAN)
    });
    Ok(PresetResult {
        preset: name.to_string(),
        l0: preset.l0,
        particles: run.sim().particles().len(),
        steps: run.sim().steps(),
        wall_per_simulated: run.stepping_time().as_secs_f64() / run.sim().time(),
        mean_ppe_iterations: ppe.mean_iterations,
        max_ppe_iterations: ppe.max_iterations,
        unconverged_solves: ppe.unconverged_steps,
        speed: [0.20, 0.25].map(|t| -value_at(h, v, t)),
        depth: run.water_level() - value_at(h, y, end),
        mean_force: mean_over(h, f, 0.15, 0.25),
        mean_pressure: [1, 2, 3, 4, 5].map(|k| mean_over(h, col(&format!("P{k}[")), 0.12, 0.22)),
        impact_speed,
        mean_force_after_impact: figures.mean_force_after_impact.unwrap_or(f64::NAN),
        smoothed_peak: probes.map(|f| f.smoothed_max),
        noise: probes.map(|f| f.noise),
        wagner_peak,
        pressure_scale: 0.5 * run.case().fluid.density * impact_speed * impact_speed,
        peak_window: figures.window,
        peak_difference_from_finest: None,
        record,
    })
}

/// Every accuracy preset, coarse to fine, then each one's deviation from
/// the finest, printing as it goes.
pub fn run_accuracy(mut print: impl FnMut(&str)) -> Result<Vec<PresetResult>, BenchError> {
    print(&format!(
        "45° drop (cases/wedge45_drop.toml), 0 to {ACCURACY_UNTIL} s, 2 threads"
    ));
    print(&format!(
        "{:<26} {:>6} {:>6} {:>10} {:>14} {:>7} {:>7} {:>7} {:>7} {:>30}",
        "preset",
        "parts",
        "steps",
        "wall s/s",
        "iters mean/max",
        "v0.20",
        "v0.25",
        "depth",
        "F",
        "P1..P5 mean, Pa"
    ));
    let mut results = Vec::new();
    for preset in &PRESETS {
        let r = run_preset(preset)?;
        print(&format!(
            "{:<26} {:>6} {:>6} {:>10.1} {:>9.1}/{:<4} {:>7.3} {:>7.3} {:>7.4} {:>7.0} {:>30}",
            r.preset,
            r.particles,
            r.steps,
            r.wall_per_simulated,
            r.mean_ppe_iterations,
            r.max_ppe_iterations,
            r.speed[0],
            r.speed[1],
            r.depth,
            r.mean_force,
            r.mean_pressure.map(|p| format!("{p:.0}")).join(" ")
        ));
        if r.unconverged_solves > 0 {
            print(&format!(
                "  {} of {} solves stopped at solver.ppe_max_iterations",
                r.unconverged_solves, r.steps
            ));
        }
        results.push(r);
    }
    let fine = results.last().expect("presets").clone();
    for r in &mut results {
        let d = fine.record.differences(r.record.figures());
        r.peak_difference_from_finest = Some([1, 2, 3, 4, 5].map(|k| {
            d.iter()
                .find(|x| x.0 == format!("peak_P{k}"))
                .map_or(f64::NAN, |x| x.1)
        }));
    }
    let pct = |a: f64, b: f64| format!("{:+.1}%", 100.0 * (a / b - 1.0));
    print(&format!("relative to {}:", fine.preset));
    for r in &results[..results.len() - 1] {
        print(&format!(
            "{:<26} wall time x{:.3}  v0.20 {}  v0.25 {}  depth {}  F {}  P1..P5 {}",
            r.preset,
            r.wall_per_simulated / fine.wall_per_simulated,
            pct(r.speed[0], fine.speed[0]),
            pct(r.speed[1], fine.speed[1]),
            pct(r.depth, fine.depth),
            pct(r.mean_force, fine.mean_force),
            (0..5)
                .map(|k| pct(r.mean_pressure[k], fine.mean_pressure[k]))
                .collect::<Vec<_>>()
                .join(" ")
        ));
    }
    print(
        "impact speed, mean force after impact, P1..P5 smoothed peaks (noise), against the finest \
         (its peaks smoothed over the same window):",
    );
    for r in &results {
        let peak_difference = r.peak_difference_from_finest.unwrap_or([f64::NAN; 5]);
        print(&format!(
            "{:<10} impact {:.3} m/s ({})  force {:.0} N/m ({})  peaks over {:.1} ms {}",
            r.preset.split(':').next().unwrap_or(&r.preset),
            r.impact_speed,
            pct(r.impact_speed, fine.impact_speed),
            r.mean_force_after_impact,
            pct(r.mean_force_after_impact, fine.mean_force_after_impact),
            r.peak_window * 1e3,
            (0..5)
                .map(|k| format!(
                    "{:.0} Pa ({:+.1}%; noise {:.2} q)",
                    r.smoothed_peak[k],
                    100.0 * peak_difference[k],
                    r.noise[k] / r.pressure_scale
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    print(
        "P1..P5 smoothed peaks over Wagner's largest pressure along the same fall \
         (summary.json's wagner_peak_along_record), noise in q:",
    );
    for r in &results {
        print(&format!(
            "{:<10} {}",
            r.preset.split(':').next().unwrap_or(&r.preset),
            (0..5)
                .map(|k| format!(
                    "{:.2} ({:.0} of {:.0} Pa; noise {:.2} q)",
                    r.smoothed_peak[k] / r.wagner_peak[k],
                    r.smoothed_peak[k],
                    r.wagner_peak[k],
                    r.noise[k] / r.pressure_scale
                ))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// t = 0, 1, 3 with a column equal to 2t + 1.
    fn history() -> ProbeHistory {
        ProbeHistory {
            columns: vec!["t[s]".into(), "x[m]".into()],
            rows: [0.0, 1.0, 3.0]
                .iter()
                .map(|&t| vec![t, 2.0 * t + 1.0])
                .collect(),
        }
    }

    #[test]
    fn value_at_interpolates_between_samples() {
        let h = history();
        assert_eq!(value_at(&h, 1, 0.0), 1.0);
        assert_eq!(value_at(&h, 1, 0.5), 2.0);
        assert_eq!(value_at(&h, 1, 2.0), 5.0);
    }

    #[test]
    fn mean_over_weights_each_step_by_its_length() {
        // Steps ending at t = 1 (value 3, 1 s long) and t = 3 (value 7, 2 s long).
        let h = history();
        assert_eq!(mean_over(&h, 1, 0.5, 3.0), (3.0 + 2.0 * 7.0) / 3.0);
        assert_eq!(mean_over(&h, 1, 2.0, 3.0), 7.0);
    }
}
