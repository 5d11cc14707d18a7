//! `--no-window`: the simulation plugin under `MinimalPlugins`, stepped as
//! fast as the machine allows on the same solver thread as the window's
//! (`Pacing::Unpaced`), writing `case.toml` (the case as run),
//! `probes.csv` (streamed) and `summary.json` (at the end).

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, Instant};

use bevy::prelude::*;

use super::worker::Frame;
use super::{MpsPlugin, Pacing, SimRun, SimStatus};
use crate::case::CaseFile;
use crate::run::{CHECKPOINT_FILE_NAME, Run, RunError, Summary};

/// What a headless run needs.
#[derive(Clone, Debug)]
pub struct HeadlessOptions {
    /// The validated case.
    pub case: CaseFile,
    /// Where it came from (for messages and the summary).
    pub source: String,
    /// Output folder (created if missing).
    pub out_dir: PathBuf,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// VTK snapshot interval, s (`None`: the case's `output.vtk_interval`).
    pub vtk_interval: Option<f64>,
    /// Install mps-lab's Ctrl-C handler (the CLI does; a library caller may
    /// have its own): Ctrl-C ends the run after the step in progress and
    /// writes `summary.json` with status `interrupted`. A second one while
    /// that is under way changes nothing (`timeout` and a terminal's
    /// process group send two at once); a third exits at once.
    pub handle_ctrl_c: bool,
    /// Write `checkpoint.bin` into the output folder every this many
    /// simulated seconds (`--checkpoint-every`).
    pub checkpoint_every: Option<f64>,
    /// Continue the run whose folder `out_dir` is from its
    /// `checkpoint.bin` (`--resume`): `probes.csv` is cut back to the
    /// checkpoint and continued; the finished run's files are the
    /// uninterrupted run's.
    pub resume: bool,
}

/// How a headless run ended.
#[derive(Debug, thiserror::Error)]
pub enum HeadlessError {
    /// It could not start (bad case, output folder not writable).
    #[error(transparent)]
    Start(#[from] RunError),
    /// It started and failed; the summary was written with the reason.
    #[error("{reason}")]
    Failed {
        /// One-line reason.
        reason: String,
        /// The summary as written.
        summary: Box<Summary>,
    },
    /// Ctrl-C ended it; the summary was written with status `interrupted`.
    #[error(
        "interrupted at t = {:.4} s after {} steps",
        summary.simulated_time,
        summary.steps
    )]
    Interrupted {
        /// The summary as written.
        summary: Box<Summary>,
    },
}

/// Runs a case to its end time without a window.
pub fn run_headless(options: HeadlessOptions) -> Result<Summary, HeadlessError> {
    let out = &options.out_dir;
    std::fs::create_dir_all(out).map_err(|source| RunError::Output {
        path: out.clone(),
        source,
    })?;
    let mut run = Run::new(options.case.clone(), &options.source)?;
    let checkpoint = out.join(CHECKPOINT_FILE_NAME);
    if options.resume {
        run.resume_from(&checkpoint)?;
        run.stream_csv_resumed(&out.join("probes.csv"))?;
    } else {
        let mut as_run = options.case.clone();
        as_run.solver.threads = run.sim().threads();
        write_case(&as_run, &options.source, &out.join("case.toml"))?;
        run.stream_csv(&out.join("probes.csv"))?;
    }
    if let Some(every) = options.checkpoint_every {
        run.checkpoint_to(&checkpoint, every);
    }
    run.summary("running").reserve(&out.join("summary.json"))?;
    let interval = options
        .vtk_interval
        .unwrap_or(options.case.output.vtk_interval);
    if interval > 0.0 {
        run.write_vtk_to(&out.join("vtk"), interval)?;
    }
    let end_time = options.case.case.end_time;

    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(SimRun::new(run))
        .add_plugins(MpsPlugin {
            pacing: Pacing::Unpaced,
        });
    if options.handle_ctrl_c {
        install_ctrl_c_handler();
    }
    app.finish();
    app.cleanup();
    // Nothing to draw but a progress bar: a frame every 50 ms, not every step.
    app.world()
        .resource::<SimRun>()
        .publish_at_most_every(Duration::from_millis(50));

    let started = Instant::now();
    let mut last_draw = Instant::now();
    loop {
        app.update();
        let status = app.world().resource::<SimStatus>();
        let (failed, finished, error) = (status.failed, status.finished, status.error.clone());
        let run = app.world().resource::<SimRun>();
        if options.progress && (last_draw.elapsed().as_millis() >= 200 || finished || failed) {
            last_draw = Instant::now();
            draw_progress(run.frame(), end_time, started);
        }
        let interrupted = app.should_exit().is_some()
            || (options.handle_ctrl_c && CTRL_C.load(Ordering::SeqCst) > 0);
        if failed || finished || interrupted {
            if options.progress {
                eprintln!();
            }
            let status = match &error {
                Some(e) if failed => format!("failed: {e}"),
                _ if finished => "completed".to_string(),
                _ => "interrupted".to_string(),
            };
            // The step in progress ends; the summary is of the run after it.
            run.hold();
            let summary = {
                let status = status.clone();
                run.query(move |run| Box::new(run.summary(&status)))
                    .expect("the solver thread answers")
            };
            summary.write(&out.join("summary.json"))?;
            if finished && (options.checkpoint_every.is_some() || options.resume) {
                // Done: nothing left to resume.
                let _ = std::fs::remove_file(&checkpoint);
            }
            return match error {
                Some(reason) if failed => Err(HeadlessError::Failed { reason, summary }),
                _ if finished => Ok(*summary),
                _ => Err(HeadlessError::Interrupted { summary }),
            };
        }
    }
}

/// Ctrl-Cs received since the running headless run began.
static CTRL_C: AtomicU8 = AtomicU8::new(0);

/// Counts Ctrl-Cs in [`CTRL_C`] for the headless loop, which stops after
/// the step in progress at the first and writes the summary. Bevy's own
/// handler (`TerminalCtrlCHandlerPlugin`) exits at the second, and
/// `timeout`, or a terminal signalling a whole process group, sends two
/// at once: the summary was then left saying `running` (4 runs in 9
/// under `timeout -s INT`). So a second Ctrl-C only says what is under
/// way, and the third exits at once.
fn install_ctrl_c_handler() {
    CTRL_C.store(0, Ordering::SeqCst);
    // Once per process: a later run keeps the handler the first one set.
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    INSTALLED.call_once(|| {
        let result =
            bevy::app::ctrlc::try_set_handler(|| match CTRL_C.fetch_add(1, Ordering::SeqCst) {
                0 => {}
                1 => eprintln!(
                    "\nmps-lab: stopping after the step in progress to write summary.json; \
                     Ctrl-C once more quits at once without it"
                ),
                _ => std::process::exit(130),
            });
        match result {
            // SIGINT already has a handler, or is ignored (a shell's
            // background job): left as it is, as Bevy's handler does.
            Ok(()) | Err(bevy::app::ctrlc::Error::MultipleHandlers) => {}
            Err(e) => eprintln!("warning: Ctrl-C will not stop the run gracefully: {e}"),
        }
    });
}

/// Writes the case as run (overrides applied, every default filled in, the
/// thread count resolved), so that `--case DIR/case.toml` repeats the run.
fn write_case(case: &CaseFile, source: &str, path: &std::path::Path) -> Result<(), RunError> {
    let text = format!(
        "# The case as run: {source}, with the command line's --set and --until applied\n\
         # and every default written out (solver.threads: the count this run used).\n\
         # `mps-lab --no-window --case {}` repeats the run to the last digit.\n\n{}",
        path.display(),
        case.to_toml()
    );
    crate::run::write_atomically(path, text.as_bytes()).map_err(|source| RunError::Output {
        path: path.to_path_buf(),
        source,
    })
}

fn draw_progress(frame: &Frame, end_time: f64, started: Instant) {
    let t = frame.time;
    let fraction = (t / end_time).clamp(0.0, 1.0);
    let width = 30;
    let filled = (fraction * width as f64).round() as usize;
    let steps = frame.steps.max(1);
    let per_step = frame.stepping_time.as_secs_f64() * 1e3 / steps as f64;
    let mut err = std::io::stderr().lock();
    let _ = write!(
        err,
        "\r[{}{}] {:5.1}%  t = {:.4}/{:.4} s  steps {}  {:.2} ms/step  wall {:.1} s ",
        "#".repeat(filled),
        " ".repeat(width - filled),
        fraction * 100.0,
        t,
        end_time,
        steps,
        per_step,
        started.elapsed().as_secs_f64()
    );
    let _ = err.flush();
}
