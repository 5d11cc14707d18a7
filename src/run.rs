//! A run: a simulation with its probes, their history, the streamed CSV
//! file and the end-of-run summary. No Bevy here; the plugin and the
//! headless runner both drive a [`Run`].

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::case::{CaseError, CaseFile, build_scene};
use crate::mps::probes::Probe;
use crate::mps::{ParticleKind, SimError, Simulation, StepStats};
use crate::signal::{NoiseFigure, noise_figure};
use crate::vtk;

/// Why a run could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The case is invalid.
    #[error(transparent)]
    Case(#[from] CaseError),
    /// The simulation failed.
    #[error(transparent)]
    Simulation(#[from] SimError),
    /// A checkpoint could not be read, or is not of this case.
    #[error("cannot resume from {path}: {reason}")]
    Checkpoint {
        /// The checkpoint file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An output file could not be written.
    #[error("cannot write {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// I/O error.
        source: std::io::Error,
    },
}

/// Probe values of every step so far: `rows[k][0]` is the time, then one
/// value per column.
#[derive(Clone, Debug, Default)]
pub struct ProbeHistory {
    /// Column names, `t[s]` first, SI units in brackets.
    pub columns: Vec<String>,
    /// One row per sample.
    pub rows: Vec<Vec<f64>>,
}

impl ProbeHistory {
    /// Column `column` at the row nearest time `t` (rows ascend in time);
    /// `None` without rows.
    pub fn value_at(&self, column: usize, t: f64) -> Option<f64> {
        let rows = &self.rows;
        let k = rows.partition_point(|r| r[0] < t);
        let nearest = match (k.checked_sub(1), rows.get(k)) {
            (Some(before), Some(after)) if t - rows[before][0] < after[0] - t => before,
            (Some(before), None) => before,
            _ => k,
        };
        rows.get(nearest).map(|r| r[column])
    }

    /// Index of the column whose name starts with `prefix`.
    pub fn column(&self, prefix: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.starts_with(prefix))
    }

    /// Writes the header and every row as CSV.
    pub fn write_csv(&self, out: &mut impl Write) -> std::io::Result<()> {
        writeln!(out, "{}", self.columns.join(","))?;
        for row in &self.rows {
            write_row(out, row)?;
        }
        Ok(())
    }

    /// Reads a `probes.csv` back: a header, then rows of numbers. `file`
    /// names it in errors.
    pub fn parse_csv(text: &str, file: &str) -> Result<Self, String> {
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| format!("{file}: empty"))?;
        let columns: Vec<String> = header.split(',').map(str::to_string).collect();
        let mut rows = Vec::new();
        for (k, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let row = line
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<Vec<f64>, _>>()
                .map_err(|e| format!("{file}: line {}: {e}", k + 2))?;
            if row.len() != columns.len() {
                // A row cut short by a stop mid-write: keep what is whole.
                break;
            }
            rows.push(row);
        }
        Ok(Self { columns, rows })
    }

    /// Writes the history as a CSV file.
    pub fn export_csv(&self, path: &Path) -> Result<(), RunError> {
        let io = |source| RunError::Output {
            path: path.to_path_buf(),
            source,
        };
        let mut out = BufWriter::new(File::create(path).map_err(io)?);
        self.write_csv(&mut out).map_err(io)?;
        out.flush().map_err(io)
    }
}

fn write_row(out: &mut impl Write, row: &[f64]) -> std::io::Result<()> {
    let mut first = true;
    for v in row {
        if !first {
            out.write_all(b",")?;
        }
        first = false;
        write!(out, "{v:.9e}")?;
    }
    out.write_all(b"\n")
}

/// Extremes of one probe column over the run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ProbeExtremes {
    /// Column name.
    pub column: String,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Time of the largest value, s.
    pub time_of_max: f64,
    /// For pressures and the body force: the noise (RMS of raw minus a
    /// centred moving mean, `output.noise_window` wide) and the extremes
    /// of the moving mean, in the column's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseFigure>,
    /// For a pressure in a scene with a wedge: the wedge's downward speed,
    /// m/s, at `noise.time_of_smoothed_max` (the speed Wagner's `Cp` takes:
    /// a falling wedge speeds up after contact until the water's force
    /// passes its weight, docs/pressure.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wedge_speed_at_smoothed_max: Option<f64>,
    /// For a free-falling wedge's face probe (up to 45° of deadrise): the
    /// largest value, Pa, of Wagner's composite solution along the run's
    /// own record, read as the probe reads the face
    /// ([`crate::validation::FallingTheory`]): the like-for-like theory for
    /// the probe's `noise.smoothed_max`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wagner_peak_along_record: Option<f64>,
}

/// Whether a column is a pressure or a force, whose noise the summary reports.
pub fn is_noisy_quantity(column: &str) -> bool {
    column.ends_with("[Pa]") || column.ends_with("[N/m]")
}

/// Pressure-solve statistics over the run.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct PpeSummary {
    /// Mean iterations per step.
    pub mean_iterations: f64,
    /// Most iterations in one step.
    pub max_iterations: usize,
    /// Largest final relative residual.
    pub max_residual: f64,
    /// Steps that ended at the iteration limit above the tolerance.
    pub unconverged_steps: u64,
}

/// Steps redone with a smaller time step over the run
/// (`solver.max_retries`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct RetrySummary {
    /// Retries in all.
    pub total: usize,
    /// Steps that needed at least one.
    pub steps: u64,
    /// Most retries of one step.
    pub most_in_one_step: usize,
}

/// Wedge figures over the run (free fall and constant velocity).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct WedgeSummary {
    /// Downward speed when the keel reached the still-water level, m/s (null if it did not).
    pub impact_velocity: Option<f64>,
    /// Time the keel reached the still-water level, s.
    pub impact_time: Option<f64>,
    /// Smallest downward speed after impact, m/s.
    pub min_velocity_after_impact: Option<f64>,
    /// Largest vertical fluid force, N/m.
    pub max_force: f64,
}

/// Particle counts by kind.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ParticleCounts {
    /// Fluid particles (at the end).
    pub fluid: usize,
    /// Fluid particles deleted for leaving the domain (`solver.remove_escaped_fluid`).
    pub fluid_removed: usize,
    /// Wall particles.
    pub wall: usize,
    /// Dummy wall particles.
    pub dummy_wall: usize,
    /// Body particles (surface and interior).
    pub body: usize,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Case name.
    pub case: String,
    /// Where the case came from.
    pub case_source: String,
    /// `completed`, or `failed: <reason>`, or `interrupted`.
    pub status: String,
    /// Steps done.
    pub steps: u64,
    /// Simulated time reached, s.
    pub simulated_time: f64,
    /// Wall time of the stepping, s.
    pub wall_time: f64,
    /// Solver threads.
    pub threads: usize,
    /// Particle counts.
    pub particles: ParticleCounts,
    /// Per-probe extremes.
    pub probes: Vec<ProbeExtremes>,
    /// Pressure-solve statistics.
    pub ppe: PpeSummary,
    /// Failed steps redone with a smaller time step (absent from
    /// summaries written before retries existed).
    #[serde(default)]
    pub retries: RetrySummary,
    /// Wedge figures, if the case has a wedge.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wedge: Option<WedgeSummary>,
}

/// Streams probe rows to `probes.csv`, flushing every row.
struct CsvSink {
    path: PathBuf,
    out: BufWriter<File>,
    /// Bytes of whole rows in the file: a row that fails half-written (a
    /// full disk) is cut back to this.
    complete: u64,
}

impl CsvSink {
    /// Appends one row; on failure, cuts a half-written row off and
    /// returns the error (the sink must not be used again).
    fn append(&mut self, row: &[f64]) -> std::io::Result<()> {
        let mut line = Vec::with_capacity(16 * row.len());
        write_row(&mut line, row)?;
        self.out.write_all(&line)?;
        self.out.flush()?;
        self.complete += line.len() as u64;
        Ok(())
    }

    /// Drops whatever is buffered and cuts the file back to its whole rows.
    fn close_after_failure(self) {
        let (file, _unwritten) = self.out.into_parts();
        let _ = file.set_len(self.complete);
    }
}

/// A simulation with its probes and what it records.
pub struct Run {
    case: CaseFile,
    source: String,
    sim: Simulation,
    probes: Vec<Probe>,
    water_level: f64,
    history: ProbeHistory,
    extremes: Vec<ProbeExtremes>,
    csv: Option<CsvSink>,
    vtk_dir: Option<PathBuf>,
    vtk_interval: f64,
    next_vtk_time: f64,
    vtk_files: usize,
    next_vtk_index: usize,
    /// The current series' time index file and its `(time, file)` entries.
    vtk_series: Option<(PathBuf, Vec<(f64, String)>)>,
    ppe_iterations: u64,
    ppe: PpeSummary,
    retries: RetrySummary,
    stepping_time: Duration,
    wedge: Option<WedgeTracker>,
    last_stats: Option<StepStats>,
    /// Checkpoint file and interval (simulated s), and when the next is due.
    checkpoint: Option<(PathBuf, f64)>,
    next_checkpoint_time: f64,
}

/// First bytes of a checkpoint file.
const CHECKPOINT_MAGIC: &[u8; 8] = b"MPSLABCK";
/// Layout version of the checkpoint file (2: the simulation state keeps a
/// viscous case's neighbour list).
const CHECKPOINT_FORMAT: u32 = 2;
/// Name of the checkpoint file in a run folder.
pub const CHECKPOINT_FILE_NAME: &str = "checkpoint.bin";

/// Everything a run needs to go on where it stopped: the simulation's
/// state and what the run has recorded (bincode, after a magic number and
/// a format version). f64s are stored as their bits, so the resumed run
/// repeats the uninterrupted one to the last digit.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    /// The case, as TOML with `solver.threads` set to 0: a checkpoint only
    /// resumes the case it was taken from.
    case: String,
    sim: crate::mps::SimulationState,
    rows: Vec<Vec<f64>>,
    /// Per column: min, max, time of max (bincode cannot skip the
    /// summary's optional fields, so not `ProbeExtremes` itself).
    extremes: Vec<(f64, f64, f64)>,
    ppe_iterations: u64,
    ppe: PpeSummary,
    retries: RetrySummary,
    stepping_time: f64,
    wedge: Option<WedgeTracker>,
    vtk_interval: f64,
    next_vtk_time: f64,
    vtk_files: usize,
    next_vtk_index: usize,
    checkpoint_interval: f64,
    next_checkpoint_time: f64,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct WedgeTracker {
    previous_keel: f64,
    previous_velocity: f64,
    impact_velocity: Option<f64>,
    impact_time: Option<f64>,
    min_speed_after: Option<f64>,
    max_force: f64,
}

impl Run {
    /// Builds the scene of a validated case and samples the probes at t = 0.
    pub fn new(case: CaseFile, source: &str) -> Result<Self, RunError> {
        let scene = build_scene(&case, source)?;
        let sim = Simulation::new(scene.setup)?;
        let mut columns = vec!["t[s]".to_string()];
        columns.extend(scene.probes.iter().flat_map(|p| p.columns()));
        let extremes = columns[1..]
            .iter()
            .map(|c| ProbeExtremes {
                column: c.clone(),
                min: f64::INFINITY,
                max: f64::NEG_INFINITY,
                time_of_max: 0.0,
                noise: None,
                wedge_speed_at_smoothed_max: None,
                wagner_peak_along_record: None,
            })
            .collect();
        let wedge = sim.body().map(|b| WedgeTracker {
            previous_keel: b.keel.y,
            previous_velocity: b.velocity,
            impact_velocity: None,
            impact_time: None,
            min_speed_after: None,
            max_force: 0.0,
        });
        let vtk_interval = case.output.vtk_interval;
        let mut run = Self {
            case,
            source: source.to_string(),
            sim,
            probes: scene.probes,
            water_level: scene.water_level,
            history: ProbeHistory {
                columns,
                rows: Vec::new(),
            },
            extremes,
            csv: None,
            vtk_dir: None,
            vtk_interval,
            next_vtk_time: 0.0,
            vtk_files: 0,
            next_vtk_index: 0,
            vtk_series: None,
            ppe_iterations: 0,
            ppe: PpeSummary::default(),
            retries: RetrySummary::default(),
            stepping_time: Duration::ZERO,
            wedge,
            last_stats: None,
            checkpoint: None,
            next_checkpoint_time: f64::INFINITY,
        };
        run.record();
        Ok(run)
    }

    /// Streams probe rows to `path` from now on (header and rows so far first).
    pub fn stream_csv(&mut self, path: &Path) -> Result<(), RunError> {
        let io = |source| RunError::Output {
            path: path.to_path_buf(),
            source,
        };
        let mut out = BufWriter::new(File::create(path).map_err(io)?);
        self.history.write_csv(&mut out).map_err(io)?;
        out.flush().map_err(io)?;
        let complete = out.get_ref().metadata().map_err(io)?.len();
        self.csv = Some(CsvSink {
            path: path.to_path_buf(),
            out,
            complete,
        });
        Ok(())
    }

    /// Writes VTK particle snapshots into `dir` every `interval` s of
    /// simulated time (0: the case's `output.vtk_interval`), starting now,
    /// numbered from where this run's numbering stands (0 for a new run).
    pub fn write_vtk_to(&mut self, dir: &Path, interval: f64) -> Result<(), RunError> {
        std::fs::create_dir_all(dir).map_err(|source| RunError::Output {
            path: dir.to_path_buf(),
            source,
        })?;
        if interval > 0.0 {
            self.vtk_interval = interval;
        }
        self.vtk_dir = Some(dir.to_path_buf());
        self.vtk_series = Some((dir.join(vtk::series_name(self.next_vtk_index)), Vec::new()));
        self.next_vtk_time = self.sim.time();
        self.maybe_write_vtk()
    }

    /// As [`Self::write_vtk_to`], numbered after the highest snapshot already
    /// in `dir`, so that an earlier run's series in the same folder (the
    /// sandbox's, before a reset or a drop) is kept, not overwritten.
    pub fn append_vtk_to(&mut self, dir: &Path, interval: f64) -> Result<(), RunError> {
        self.next_vtk_index = self.next_vtk_index.max(vtk::next_free_index(dir));
        self.write_vtk_to(dir, interval)
    }

    /// Stops writing VTK snapshots.
    pub fn stop_vtk(&mut self) {
        self.vtk_dir = None;
    }

    /// Directory VTK snapshots go to, if any.
    pub fn vtk_dir(&self) -> Option<&Path> {
        self.vtk_dir.as_deref()
    }

    /// VTK files written so far.
    pub fn vtk_files(&self) -> usize {
        self.vtk_files
    }

    /// Retries so far.
    pub fn retry_summary(&self) -> &RetrySummary {
        &self.retries
    }

    /// Pressure-solve statistics so far.
    pub fn ppe_summary(&self) -> &PpeSummary {
        &self.ppe
    }

    /// The case this run came from.
    pub fn case(&self) -> &CaseFile {
        &self.case
    }
    /// Where the case came from (file name).
    pub fn source(&self) -> &str {
        &self.source
    }
    /// The simulation.
    pub fn sim(&self) -> &Simulation {
        &self.sim
    }
    /// The simulation, for live settings.
    pub fn sim_mut(&mut self) -> &mut Simulation {
        &mut self.sim
    }
    /// The probes.
    pub fn probes(&self) -> &[Probe] {
        &self.probes
    }
    /// Probe values so far.
    pub fn history(&self) -> &ProbeHistory {
        &self.history
    }
    /// Still-water level, m.
    pub fn water_level(&self) -> f64 {
        self.water_level
    }
    /// The wedge's downward speed when its keel reached the still-water
    /// level, m/s (`None` without a wedge, or before it got there).
    pub fn impact_velocity(&self) -> Option<f64> {
        self.wedge.and_then(|w| w.impact_velocity)
    }
    /// Statistics of the last step.
    pub fn last_stats(&self) -> Option<&StepStats> {
        self.last_stats.as_ref()
    }
    /// Whether the case's end time is reached.
    pub fn finished(&self) -> bool {
        self.sim.time() >= self.case.case.end_time - 1e-12
    }
    /// Wall time spent stepping so far.
    pub fn stepping_time(&self) -> Duration {
        self.stepping_time
    }

    /// One step, then probes sampled, recorded and streamed.
    pub fn step(&mut self) -> Result<StepStats, RunError> {
        let started = Instant::now();
        let stats = self.sim.step();
        self.stepping_time += started.elapsed();
        self.retries.total = self.sim.retries();
        let stats = stats?;
        if stats.retries > 0 {
            self.retries.steps += 1;
            self.retries.most_in_one_step = self.retries.most_in_one_step.max(stats.retries);
        }
        self.ppe_iterations += stats.ppe.iterations as u64;
        self.ppe.max_iterations = self.ppe.max_iterations.max(stats.ppe.iterations);
        self.ppe.max_residual = self.ppe.max_residual.max(stats.ppe.relative_residual);
        if !stats.ppe.converged {
            self.ppe.unconverged_steps += 1;
        }
        self.ppe.mean_iterations = self.ppe_iterations as f64 / self.sim.steps() as f64;
        self.last_stats = Some(stats);
        self.track_wedge();
        self.record();
        if let Some(sink) = &mut self.csv {
            let row = self.history.rows.last().expect("a row was just recorded");
            if let Err(source) = sink.append(row) {
                // Stop streaming, keeping the whole rows written so far.
                let sink = self.csv.take().expect("the sink just failed");
                let path = sink.path.clone();
                sink.close_after_failure();
                return Err(RunError::Output { path, source });
            }
        }
        self.maybe_write_vtk()?;
        self.maybe_write_checkpoint()?;
        Ok(stats)
    }

    fn record(&mut self) {
        let mut row = Vec::with_capacity(self.history.columns.len());
        row.push(self.sim.time());
        for p in &self.probes {
            p.sample(&self.sim, &mut row);
        }
        let t = row[0];
        for (e, v) in self.extremes.iter_mut().zip(&row[1..]) {
            e.min = e.min.min(*v);
            if *v > e.max {
                e.max = *v;
                e.time_of_max = t;
            }
        }
        self.history.rows.push(row);
    }

    fn track_wedge(&mut self) {
        let (Some(w), Some(body)) = (&mut self.wedge, self.sim.body()) else {
            return;
        };
        let level = self.water_level;
        if w.impact_time.is_none() && w.previous_keel > level && body.keel.y <= level {
            // Linear interpolation of time and velocity at the crossing.
            let f = (w.previous_keel - level) / (w.previous_keel - body.keel.y);
            let dt = self.last_stats.map_or(0.0, |s| s.dt);
            w.impact_time = Some(self.sim.time() - dt + f * dt);
            w.impact_velocity =
                Some(-(w.previous_velocity + f * (body.velocity - w.previous_velocity)));
        } else if w.impact_time.is_none() && self.sim.steps() == 1 && w.previous_keel <= level {
            w.impact_time = Some(0.0);
            w.impact_velocity = Some(-w.previous_velocity);
        }
        if w.impact_time.is_some() {
            let speed = -body.velocity;
            w.min_speed_after = Some(w.min_speed_after.map_or(speed, |m: f64| m.min(speed)));
        }
        w.max_force = w.max_force.max(body.fluid_force.y);
        w.previous_keel = body.keel.y;
        w.previous_velocity = body.velocity;
    }

    /// Writes a checkpoint to `path` every `interval` s of simulated time
    /// from now on (the first after one interval), replacing the last one
    /// atomically: `--resume` continues from it.
    pub fn checkpoint_to(&mut self, path: &Path, interval: f64) {
        self.checkpoint = Some((path.to_path_buf(), interval));
        self.next_checkpoint_time = self.sim.time() + interval;
    }

    fn case_key(&self) -> String {
        let mut case = self.case.clone();
        case.solver.threads = 0;
        case.to_toml()
    }

    fn maybe_write_checkpoint(&mut self) -> Result<(), RunError> {
        let Some((path, interval)) = self.checkpoint.clone() else {
            return Ok(());
        };
        if self.sim.time() + 1e-12 < self.next_checkpoint_time {
            return Ok(());
        }
        while self.next_checkpoint_time <= self.sim.time() + 1e-12 {
            self.next_checkpoint_time += interval;
        }
        self.write_checkpoint(&path, interval)
    }

    /// Writes a checkpoint of the run as it stands to `path`, atomically.
    pub fn write_checkpoint(&self, path: &Path, interval: f64) -> Result<(), RunError> {
        let checkpoint = Checkpoint {
            case: self.case_key(),
            sim: self.sim.state(),
            rows: self.history.rows.clone(),
            extremes: self
                .extremes
                .iter()
                .map(|e| (e.min, e.max, e.time_of_max))
                .collect(),
            ppe_iterations: self.ppe_iterations,
            ppe: self.ppe.clone(),
            retries: self.retries.clone(),
            stepping_time: self.stepping_time.as_secs_f64(),
            wedge: self.wedge,
            vtk_interval: self.vtk_interval,
            next_vtk_time: self.next_vtk_time,
            vtk_files: self.vtk_files,
            next_vtk_index: self.next_vtk_index,
            checkpoint_interval: interval,
            next_checkpoint_time: self.next_checkpoint_time,
        };
        let mut bytes = CHECKPOINT_MAGIC.to_vec();
        bytes.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        bincode::serialize_into(&mut bytes, &checkpoint).map_err(|e| RunError::Output {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
        write_atomically(path, &bytes).map_err(|source| RunError::Output {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Continues from the checkpoint at `path`, taken from a run of this
    /// same case: the simulation, the probe history and every figure the
    /// summary needs are restored; checkpoints go on at the stored
    /// interval into the same file. Call before streaming the CSV
    /// ([`Self::stream_csv_resumed`]).
    pub fn resume_from(&mut self, path: &Path) -> Result<(), RunError> {
        let bad = |reason: String| RunError::Checkpoint {
            path: path.to_path_buf(),
            reason,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
        let header = CHECKPOINT_MAGIC.len() + 4;
        if bytes.len() < header || &bytes[..CHECKPOINT_MAGIC.len()] != CHECKPOINT_MAGIC {
            return Err(bad("not an mps-lab checkpoint".into()));
        }
        let format = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if format != CHECKPOINT_FORMAT {
            return Err(bad(format!(
                "checkpoint format {format}, this build reads {CHECKPOINT_FORMAT}"
            )));
        }
        let c: Checkpoint =
            bincode::deserialize(&bytes[header..]).map_err(|e| bad(format!("damaged: {e}")))?;
        if c.case != self.case_key() {
            return Err(bad(
                "it was taken from another case (or the case file was edited since)".into(),
            ));
        }
        if c.rows.is_empty()
            || c.rows.iter().any(|r| r.len() != self.history.columns.len())
            || c.extremes.len() != self.extremes.len()
        {
            return Err(bad("its probe rows do not match the case's probes".into()));
        }
        self.sim.restore(c.sim);
        self.history.rows = c.rows;
        for (e, (min, max, time_of_max)) in self.extremes.iter_mut().zip(c.extremes) {
            (e.min, e.max, e.time_of_max) = (min, max, time_of_max);
        }
        self.ppe_iterations = c.ppe_iterations;
        self.ppe = c.ppe;
        self.retries = c.retries;
        self.stepping_time = Duration::from_secs_f64(c.stepping_time.max(0.0));
        self.wedge = c.wedge;
        self.vtk_interval = c.vtk_interval;
        self.next_vtk_time = c.next_vtk_time;
        self.vtk_files = c.vtk_files;
        self.next_vtk_index = c.next_vtk_index;
        self.checkpoint = Some((path.to_path_buf(), c.checkpoint_interval));
        self.next_checkpoint_time = c.next_checkpoint_time;
        Ok(())
    }

    /// Streams probe rows to the `path` a resumed run wrote before: the file
    /// is cut back to its header and the rows the checkpoint holds (the
    /// rows after it are recomputed, to the same bits), then appended to.
    pub fn stream_csv_resumed(&mut self, path: &Path) -> Result<(), RunError> {
        let io = |source| RunError::Output {
            path: path.to_path_buf(),
            source,
        };
        let text = std::fs::read(path).map_err(io)?;
        let keep_lines = 1 + self.history.rows.len();
        let cut = text
            .iter()
            .enumerate()
            .filter(|(_, b)| **b == b'\n')
            .nth(keep_lines - 1)
            .map(|(k, _)| k + 1)
            .ok_or_else(|| RunError::Checkpoint {
                path: path.to_path_buf(),
                reason: format!(
                    "it holds fewer than the checkpoint's {} rows",
                    self.history.rows.len()
                ),
            })?;
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io)?;
        file.set_len(cut as u64).map_err(io)?;
        drop(file);
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io)?;
        self.csv = Some(CsvSink {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            complete: cut as u64,
        });
        Ok(())
    }

    fn maybe_write_vtk(&mut self) -> Result<(), RunError> {
        let Some(dir) = &self.vtk_dir else {
            return Ok(());
        };
        if self.vtk_interval <= 0.0 || self.sim.time() + 1e-12 < self.next_vtk_time {
            return Ok(());
        }
        let path = dir.join(vtk::snapshot_name(self.next_vtk_index));
        vtk::write_particles(&path, &self.sim).map_err(|source| RunError::Output {
            path: path.clone(),
            source,
        })?;
        if let Some((index, entries)) = &mut self.vtk_series {
            entries.push((self.sim.time(), vtk::snapshot_name(self.next_vtk_index)));
            vtk::write_series(index, entries).map_err(|source| RunError::Output {
                path: index.clone(),
                source,
            })?;
        }
        self.vtk_files += 1;
        self.next_vtk_index += 1;
        self.next_vtk_time += self.vtk_interval;
        Ok(())
    }

    /// Each column's extremes, with the noise figure of pressures and forces.
    pub fn probe_extremes(&self) -> Vec<ProbeExtremes> {
        let rows = &self.history.rows;
        let times: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        let window = self.case.output.noise_window;
        let speed = self.wedge.and(self.history.column("wedge_v"));
        let mut wagner = crate::validation::FallingTheory::default();
        wagner.update(
            0,
            &self.case,
            &self.history,
            (self.sim.l0(), self.water_level),
        );
        self.extremes
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let mut e = e.clone();
                if is_noisy_quantity(&e.column) {
                    let values: Vec<f64> = rows.iter().map(|r| r[k + 1]).collect();
                    let figure = noise_figure(&times, &values, window);
                    if e.column.ends_with("[Pa]") {
                        e.wedge_speed_at_smoothed_max = speed.and_then(|c| {
                            self.history
                                .value_at(c, figure.time_of_smoothed_max)
                                .map(|v| -v)
                        });
                        e.wagner_peak_along_record = wagner
                            .probes
                            .iter()
                            .find(|(column, _)| *column == k + 1)
                            .and_then(|(_, points)| points.iter().map(|p| p[1]).reduce(f64::max));
                    }
                    e.noise = Some(figure);
                }
                e
            })
            .collect()
    }

    /// The summary of the run so far, with `status`.
    pub fn summary(&self, status: &str) -> Summary {
        let p = self.sim.particles();
        Summary {
            case: self.case.case.name.clone(),
            case_source: self.source.clone(),
            status: status.to_string(),
            steps: self.sim.steps(),
            simulated_time: self.sim.time(),
            wall_time: self.stepping_time.as_secs_f64(),
            threads: self.sim.threads(),
            particles: ParticleCounts {
                fluid: p.count(ParticleKind::Fluid),
                fluid_removed: self.sim.removed_fluid(),
                wall: p.count(ParticleKind::Wall),
                dummy_wall: p.count(ParticleKind::DummyWall),
                body: p.count(ParticleKind::BodySurface) + p.count(ParticleKind::BodyInterior),
            },
            probes: self.probe_extremes(),
            ppe: self.ppe.clone(),
            retries: self.retries.clone(),
            wedge: self.wedge.map(|w| WedgeSummary {
                impact_velocity: w.impact_velocity,
                impact_time: w.impact_time,
                min_velocity_after_impact: w.min_speed_after,
                max_force: w.max_force,
            }),
        }
    }
}

impl Summary {
    /// Writes the summary as pretty JSON.
    pub fn write(&self, path: &Path) -> Result<(), RunError> {
        let io = |source| RunError::Output {
            path: path.to_path_buf(),
            source,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| io(std::io::Error::other(e)))?;
        let bytes = (text + "\n").into_bytes();
        write_atomically(path, &bytes).or_else(|first| {
            // A full disk has no room for the temporary copy: write over
            // the file in place, into the room `reserve` kept for it.
            if path.is_file() {
                write_in_place(path, &bytes).map_err(|_| io(first))
            } else {
                Err(io(first))
            }
        })
    }

    /// Writes this summary (of a run just started: status `running`)
    /// padded with spaces to twice its size, so that the final one still
    /// fits if the disk fills up during the run.
    pub fn reserve(&self, path: &Path) -> Result<(), RunError> {
        let io = |source| RunError::Output {
            path: path.to_path_buf(),
            source,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| io(std::io::Error::other(e)))?;
        let mut bytes = (text + "\n").into_bytes();
        bytes.resize(2 * bytes.len(), b' ');
        write_atomically(path, &bytes).map_err(io)
    }
}

/// Overwrites `path` from its start and cuts it to `bytes`, without
/// freeing its blocks first (so it fits where the old content was).
fn write_in_place(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut file = std::fs::OpenOptions::new().write(true).open(path)?;
    file.write_all(bytes)?;
    file.set_len(bytes.len() as u64)?;
    file.sync_all()
}

/// Writes `bytes` to `path` so that a reader sees the old file or the new
/// one, never a part: into a sibling `.NAME.tmp`, synced, then renamed over
/// `path`. A failure leaves any earlier `path` as it was.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let temporary = path.with_file_name(format!(".{name}.tmp"));
    let result = (|| {
        let mut file = File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    if result.is_err() {
        // Best effort: the error that matters is the write's.
        let _ = std::fs::remove_file(&temporary);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_at_a_time_is_the_nearest_rows() {
        let h = ProbeHistory {
            columns: vec!["t[s]".into(), "v[m/s]".into()],
            rows: [0.0, 0.1, 0.2, 0.3]
                .iter()
                .zip([-1.0, -1.1, -1.2, -1.3])
                .map(|(&t, v)| vec![t, v])
                .collect(),
        };
        assert_eq!(h.value_at(1, 0.14), Some(-1.1));
        assert_eq!(h.value_at(1, 0.16), Some(-1.2));
        assert_eq!(h.value_at(1, 0.2), Some(-1.2));
        assert_eq!(h.value_at(1, -1.0), Some(-1.0));
        assert_eq!(h.value_at(1, 9.0), Some(-1.3));
        let empty = ProbeHistory {
            columns: h.columns.clone(),
            rows: Vec::new(),
        };
        assert_eq!(empty.value_at(1, 0.1), None);
    }

    #[test]
    fn an_atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("summary.json");
        std::fs::write(&path, "old").expect("write");
        write_atomically(&path, b"new").expect("atomic write");
        assert_eq!(std::fs::read_to_string(&path).expect("read"), "new");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name())
            .collect();
        assert_eq!(names, ["summary.json"]);
    }

    #[test]
    fn a_failed_atomic_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("summary.json");
        std::fs::write(&path, "old").expect("write");
        // A folder in the temporary's place makes its creation fail.
        std::fs::create_dir(dir.path().join(".summary.json.tmp")).expect("mkdir");
        assert!(write_atomically(&path, b"new").is_err());
        assert_eq!(std::fs::read_to_string(&path).expect("read"), "old");
    }
}
