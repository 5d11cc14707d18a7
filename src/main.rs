//! `mps-lab`: the sandbox window (default), the headless runner
//! (`--no-window`), or a sweep of headless runs (`mps-lab sweep FILE`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use mps_lab::app::headless::{HeadlessError, HeadlessOptions, run_headless};
use mps_lab::app::window::{WindowOptions, run_window};
use mps_lab::case::{CaseFile, DEFAULT_CASE, DEFAULT_CASE_NAME};
use mps_lab::compare::{self, Reference, RunRecord};

/// Exit statuses of `--no-window`, shown after `--help`.
const EXIT_STATUSES: &str = "\
Exit status (--no-window):
  0    completed (with --compare: every check within tolerance)
  1    simulation failed (particle left the domain, NaN, PPE did not converge)
  2    bad input: case or tolerance file, --set, an output that cannot be written,
       a reference folder missing or malformed (the file is named)
  3    --compare: a regression, a check out of tolerance or a column missing
  130  interrupted by Ctrl-C";

/// Interactive MPS sandbox for impact hydrodynamics (wedge water entry).
#[derive(Parser, Debug)]
#[command(
    version,
    about,
    after_help = EXIT_STATUSES,
    args_conflicts_with_subcommands = true
)]
struct Cli {
    /// `sweep`: a grid of headless runs scored against a reference.
    #[command(subcommand)]
    command: Option<Command>,
    /// Case file (TOML). Default: the source paper's 45° wedge drop, embedded.
    #[arg(long)]
    case: Option<PathBuf>,
    /// Run headless, as fast as the machine allows, writing probe data.
    #[arg(long)]
    no_window: bool,
    /// Output folder for `probes.csv`, `summary.json` and VTK snapshots
    /// (headless; default `out`), or for `bench.json` with `--bench`
    /// (`accuracy.json` with `--bench-accuracy`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Simulated end time, s (overrides `case.end_time`).
    #[arg(long)]
    until: Option<f64>,
    /// Speed-versus-accuracy preset, applied before `--set`: `live`,
    /// `balanced`, `paper` or `fine` (l0, Courant number, PPE tolerance and
    /// the time step's cap; Live also the soft surface condition;
    /// docs/benchmarks.md).
    #[arg(long, value_name = "NAME", value_parser = ["live", "balanced", "paper", "fine"])]
    preset: Option<String>,
    /// Override a case value: `--set solver.courant=0.1` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Headless: write `checkpoint.bin` into the output folder every this
    /// many simulated seconds, so that `--resume` can continue a killed run.
    #[arg(long, value_name = "SECONDS", requires = "no_window")]
    checkpoint_every: Option<f64>,
    /// Headless: continue the run in DIR (its `case.toml` and
    /// `checkpoint.bin`) where its last checkpoint left it, to the same
    /// `probes.csv` as a run that was never stopped.
    #[arg(
        long,
        value_name = "DIR",
        requires = "no_window",
        conflicts_with_all = ["case", "set", "until", "out", "preset"]
    )]
    resume: Option<PathBuf>,
    /// Write VTK particle snapshots every this many simulated seconds (headless).
    #[arg(long)]
    vtk_interval: Option<f64>,
    /// No progress bar on stderr.
    #[arg(long)]
    quiet: bool,
    /// After the run, check it against the reference run folder DIR
    /// (`probes.csv`, `summary.json`): values over time, extremes and
    /// summary figures within tolerance; prints the worst deviations, writes
    /// `compare.json` into the `--out` folder, exits 3 on a regression.
    #[arg(
        long,
        value_name = "DIR",
        requires = "no_window",
        conflicts_with = "bless"
    )]
    compare: Option<PathBuf>,
    /// Tolerance file (TOML) for `--compare`; default `DIR/tolerances.toml`
    /// if there is one, else the built-in tolerances (docs/regression.md).
    #[arg(long, value_name = "FILE", requires = "compare")]
    tolerances: Option<PathBuf>,
    /// After a completed run, write it as the reference run folder DIR
    /// (`probes.csv`, `summary.json`, `case.toml`) for `--compare`.
    #[arg(long, value_name = "DIR", requires = "no_window")]
    bless: Option<PathBuf>,
    /// Window: save a PNG screenshot here once simulated time passes `--screenshot-at`.
    #[arg(long, value_name = "PATH")]
    screenshot: Option<PathBuf>,
    /// Window: simulated time of the screenshot, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.2)]
    screenshot_at: f64,
    /// Window: quit once the screenshot is saved.
    #[arg(long)]
    exit_after_screenshot: bool,
    /// Window: initial speed factor (simulated s per real s).
    #[arg(long)]
    speed: Option<f64>,
    /// Window: start paused.
    #[arg(long)]
    paused: bool,
    /// Window: log frames/s, steps/s and the real-time factor to stderr once a second.
    #[arg(long)]
    stats: bool,
    /// Run the solver benchmark (MPS-Basic's 615-particle dam break, the
    /// dam break at two resolutions, a ~6000 particle still tank; 1 and 2
    /// threads) and print medians; with `--out DIR` also write
    /// `DIR/bench.json`.
    #[arg(long)]
    bench: bool,
    /// Measure the sandbox's accuracy presets (Live, Balanced, Paper, Fine:
    /// l0 = 0.02 / 0.015 / 0.01 / 0.005 m) on the 45° drop: wall time per
    /// simulated second and the results' distance from Fine; with `--out DIR`
    /// also write `DIR/accuracy.json`.
    #[arg(long, conflicts_with = "bench")]
    bench_accuracy: bool,
    /// Run the extremes matrix (60 pairwise cells of deadrise, drop height,
    /// mass, l0 and Courant number on the default drop, 1 solver thread;
    /// about an hour) and write `extremes.csv` and `extremes.md` to `--out`
    /// (default `out`) as each cell finishes.
    #[arg(long, conflicts_with_all = ["bench", "bench_accuracy"])]
    extremes_matrix: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run every point of a sweep file (a grid of `--set` values on a base
    /// case), score each against the file's reference, and write
    /// `sweep.csv`, `sweep.md` and `sweep.png`, and with `starts` each
    /// group's means over its starts in `starts.csv` and `starts.md`
    /// (docs/trade.md).
    Sweep(SweepArgs),
}

#[derive(Args, Debug)]
struct SweepArgs {
    /// The sweep file (TOML).
    file: PathBuf,
    /// Output folder: `points/<k>/` per point and the tables (default
    /// `out/<sweep file name>`); with `--collect`, where the tables go
    /// (default: the collected folder).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one `mps-lab --no-window ...` command line per point (for GNU
    /// parallel, `xargs -P`, a Slurm array) instead of running them; writes
    /// `OUT/base.toml`, which they run.
    #[arg(long, conflicts_with = "collect")]
    print_commands: bool,
    /// Build the tables from the point folders under DIR (the commands'
    /// outputs) without running anything.
    #[arg(long, value_name = "DIR")]
    collect: Option<PathBuf>,
    /// No line per point on stderr.
    #[arg(long)]
    quiet: bool,
}

fn sweep(args: &SweepArgs) -> ExitCode {
    use mps_lab::sweep::{Sweep, collect, run_sweep};
    let sweep = match Sweep::load(&args.file) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let default_out = || {
        let stem = args
            .file
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
        Path::new("out").join(stem)
    };
    let result = if let Some(dir) = &args.collect {
        let out = args.out.clone().unwrap_or_else(|| dir.clone());
        collect(&sweep, dir, &out)
    } else {
        let dir = args.out.clone().unwrap_or_else(default_out);
        if args.print_commands {
            let exe = match std::env::current_exe() {
                Ok(p) => p,
                Err(e) => {
                    eprintln!("error: cannot find this program's path: {e}");
                    return ExitCode::from(2);
                }
            };
            if let Err(e) = sweep.prepare(&dir) {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
            // A reader that stops early (`| head`) closes the pipe: stop
            // quietly then, as other filters do, instead of panicking.
            let mut stdout = std::io::stdout().lock();
            for k in 0..sweep.points.len() {
                if let Err(e) = writeln!(stdout, "{}", sweep.command(&exe, &dir, k)) {
                    if e.kind() == std::io::ErrorKind::BrokenPipe {
                        return ExitCode::SUCCESS;
                    }
                    eprintln!("error: cannot write the commands: {e}");
                    return ExitCode::from(2);
                }
            }
            return ExitCode::SUCCESS;
        }
        let quiet = args.quiet;
        run_sweep(&sweep, &dir, &mut |line| {
            if !quiet {
                eprintln!("{line}");
            }
        })
    };
    match result {
        Ok(outcome) => {
            if !args.quiet {
                let failed = outcome
                    .rows
                    .iter()
                    .filter(|r| r.status != "completed")
                    .count();
                let front: Vec<String> = outcome
                    .rows
                    .iter()
                    .filter(|r| r.pareto)
                    .map(|r| r.index.to_string())
                    .collect();
                eprintln!(
                    "{} points ({} run now, {} from earlier runs, {failed} not completed); \
                     Pareto front: {}; wrote {}",
                    outcome.rows.len(),
                    outcome.ran,
                    outcome.reused,
                    front.join(", "),
                    outcome
                        .files
                        .iter()
                        .map(|f| f.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Runs a benchmark that prints as it goes, then writes its figures to
/// `out/file_name` when `out` is given.
fn bench<T: serde::Serialize>(
    out: Option<&std::path::Path>,
    file_name: &str,
    measure: impl FnOnce(&mut dyn FnMut(&str)) -> Result<T, mps_lab::bench::BenchError>,
) -> ExitCode {
    // A folder that can't be made fails now, not after minutes of benchmark.
    if let Some(dir) = out
        && let Err(e) = std::fs::create_dir_all(dir)
    {
        eprintln!("error: cannot write {}: {e}", dir.display());
        return ExitCode::from(2);
    }
    let results = match measure(&mut |line| println!("{line}")) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: benchmark failed: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(dir) = out {
        let path = dir.join(file_name);
        let written = serde_json::to_string_pretty(&results)
            .map_err(std::io::Error::other)
            .and_then(|text| std::fs::write(&path, text));
        if let Err(e) = written {
            eprintln!("error: cannot write {}: {e}", path.display());
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

fn load_case(cli: &Cli) -> Result<(CaseFile, String), String> {
    if let Some(dir) = &cli.resume {
        let path = dir.join("case.toml");
        let case = CaseFile::load(&path, &[]).map_err(|e| e.to_string())?;
        return Ok((case, path.display().to_string()));
    }
    let mut overrides = cli
        .preset
        .as_deref()
        .and_then(mps_lab::case::Preset::named)
        .map(|p| p.overrides())
        .unwrap_or_default();
    overrides.extend(cli.set.iter().cloned());
    if let Some(t) = cli.until {
        overrides.push(format!("case.end_time={t}"));
    }
    match &cli.case {
        Some(path) => {
            let case = CaseFile::load(path, &overrides).map_err(|e| e.to_string())?;
            Ok((case, path.display().to_string()))
        }
        None => {
            let case = CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &overrides)
                .map_err(|e| e.to_string())?;
            Ok((case, DEFAULT_CASE_NAME.to_string()))
        }
    }
}

/// Whether two paths name the same existing folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// What a failed or interrupted run did not do: compare or bless.
fn not_checked(cli: &Cli) -> &'static str {
    if cli.compare.is_some() {
        "; not compared"
    } else if cli.bless.is_some() {
        "; not blessed: only a completed run can be a reference"
    } else {
        ""
    }
}

/// Checks the completed run in `out_dir` against `reference`: prints the
/// worst deviations and the verdict, writes `compare.json` into `out_dir`.
fn compare_run(reference: &Reference, out_dir: &Path) -> ExitCode {
    let run = match RunRecord::load(out_dir) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: cannot read the run back: {e}");
            return ExitCode::from(2);
        }
    };
    let comparison = reference.compare(&run);
    print!("{}", comparison.table(10));
    println!("{}", comparison.verdict_line());
    let path = out_dir.join(compare::COMPARE_FILE_NAME);
    if let Err(e) = comparison.write(&path) {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    if comparison.passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(compare::REGRESSION_EXIT_STATUS)
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(Command::Sweep(args)) = &cli.command {
        return sweep(args);
    }
    if cli.bench {
        return bench(cli.out.as_deref(), "bench.json", |print| {
            mps_lab::bench::run_all(print)
        });
    }
    if cli.bench_accuracy {
        return bench(cli.out.as_deref(), "accuracy.json", |print| {
            mps_lab::bench::run_accuracy(print)
        });
    }
    if cli.extremes_matrix {
        let dir = cli.out.clone().unwrap_or_else(|| PathBuf::from("out"));
        return match mps_lab::extremes::run_matrix(&dir, 1, |line| println!("{line}")) {
            Ok(_) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        };
    }
    let (case, source) = match load_case(&cli) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if cli.no_window {
        let out_dir = cli
            .resume
            .clone()
            .or_else(|| cli.out.clone())
            .unwrap_or_else(|| PathBuf::from("out"));
        if let Some(every) = cli.checkpoint_every
            && !(every > 0.0 && every.is_finite())
        {
            eprintln!(
                "error: --checkpoint-every must be a positive number of seconds, not {every}"
            );
            return ExitCode::from(2);
        }
        // A bad reference or tolerance file fails now, not after the run.
        let reference = match &cli.compare {
            Some(dir) => match Reference::load(dir, cli.tolerances.as_deref()) {
                Ok(r) => Some(r),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            },
            None => None,
        };
        if let Some(dir) = &cli.compare
            && same_folder(dir, &out_dir)
        {
            eprintln!(
                "error: --out {} is the reference folder: the run would overwrite its reference",
                out_dir.display()
            );
            return ExitCode::from(2);
        }
        if let Some(dir) = &cli.bless
            && let Err(e) = std::fs::create_dir_all(dir)
        {
            eprintln!("error: cannot write {}: {e}", dir.display());
            return ExitCode::from(2);
        }
        let case_as_given = case.clone();
        let (max_iterations, tolerance) =
            (case.solver.ppe_max_iterations, case.solver.ppe_tolerance);
        let options = HeadlessOptions {
            case,
            source,
            out_dir: out_dir.clone(),
            progress: !cli.quiet,
            vtk_interval: cli.vtk_interval,
            handle_ctrl_c: true,
            checkpoint_every: cli.checkpoint_every,
            resume: cli.resume.is_some(),
        };
        return match run_headless(options) {
            Ok(summary) => {
                if summary.ppe.unconverged_steps > 0 {
                    // Not a failure (each residual stayed below
                    // solver.ppe_failure_residual), but the pressures are
                    // less accurate than the case asked for.
                    eprintln!(
                        "warning: {} of {} pressure solves stopped at solver.ppe_max_iterations = {} \
                         above solver.ppe_tolerance = {:e} (largest residual {:.1e}); \
                         raise solver.ppe_max_iterations for converged pressures",
                        summary.ppe.unconverged_steps,
                        summary.steps,
                        max_iterations,
                        tolerance,
                        summary.ppe.max_residual
                    );
                }
                if !cli.quiet {
                    eprintln!(
                        "completed {} steps, t = {:.4} s in {:.2} s wall; wrote {}",
                        summary.steps,
                        summary.simulated_time,
                        summary.wall_time,
                        out_dir.display()
                    );
                }
                if let Some(reference) = &reference {
                    return compare_run(reference, &out_dir);
                }
                if let Some(dir) = &cli.bless {
                    if let Err(e) = compare::bless(&out_dir, &case_as_given, dir) {
                        eprintln!("error: not blessed: {e}");
                        return ExitCode::from(2);
                    }
                    eprintln!("blessed {} as a reference run", dir.display());
                }
                ExitCode::SUCCESS
            }
            Err(HeadlessError::Failed { reason, .. }) => {
                eprintln!(
                    "error: simulation failed: {reason} (probes.csv and summary.json keep what was computed){}",
                    not_checked(&cli)
                );
                ExitCode::from(1)
            }
            Err(e @ HeadlessError::Interrupted { .. }) => {
                eprintln!(
                    "{e}; probes.csv and summary.json keep what was computed{}",
                    not_checked(&cli)
                );
                // 128 + SIGINT, as a shell reports a process that Ctrl-C ended.
                ExitCode::from(130)
            }
            Err(HeadlessError::Start(e)) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        };
    }
    let options = WindowOptions {
        screenshot: cli.screenshot.clone(),
        screenshot_at: cli.screenshot_at,
        exit_after_screenshot: cli.exit_after_screenshot,
        stats: cli.stats,
        speed: cli.speed,
        paused: cli.paused,
    };
    match run_window(case, &source, options) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
