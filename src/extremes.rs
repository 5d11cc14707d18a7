//! The extremes matrix (`mps-lab --extremes-matrix`): the default drop at
//! the corners of what the panel allows (deadrise 5-85°, drop height 0-2 m,
//! mass 1-500 kg/m, coarse and paper `l0`, Courant 0.05-1), in a pairwise
//! design: every pair of levels of any two factors appears in some cell.
//! Each cell either completes or stops with a diagnosis naming the cause;
//! the table records what a user would check (see `docs/extremes.md`).

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::case::{CaseFile, DEFAULT_CASE, DEFAULT_CASE_NAME};
use crate::run::{Run, RunError};

/// Deadrise angles of the design, degrees.
pub const DEADRISE: [f64; 7] = [5.0, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0];
/// Drop heights, m (keel above the still water at the start).
pub const DROP_HEIGHT: [f64; 5] = [0.0, 0.1, 0.5, 1.0, 2.0];
/// Masses, kg per metre of span.
pub const MASS: [f64; 5] = [1.0, 10.0, 36.0, 150.0, 500.0];
/// Particle spacings, m: coarse and the paper's.
pub const L0: [f64; 2] = [0.02, 0.01];
/// Courant numbers.
pub const COURANT: [f64; 4] = [0.05, 0.2, 0.5, 1.0];
/// Simulated time after the keel reaches the water, s.
pub const AFTER_IMPACT: f64 = 0.15;

/// One cell of the matrix.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Cell {
    /// Deadrise, degrees.
    pub deadrise_deg: f64,
    /// Drop height, m.
    pub drop_height: f64,
    /// Mass per metre, kg/m.
    pub mass_per_metre: f64,
    /// Particle spacing, m.
    pub l0: f64,
    /// Courant number.
    pub courant: f64,
}

impl Cell {
    fn levels(&self) -> [usize; 5] {
        let at = |levels: &[f64], v: f64| levels.iter().position(|&x| x == v).unwrap_or(0);
        [
            at(&DEADRISE, self.deadrise_deg),
            at(&DROP_HEIGHT, self.drop_height),
            at(&MASS, self.mass_per_metre),
            at(&L0, self.l0),
            at(&COURANT, self.courant),
        ]
    }

    /// Simulated end time: the fall from rest plus [`AFTER_IMPACT`], s.
    pub fn end_time(&self, gravity: f64) -> f64 {
        (2.0 * self.drop_height / gravity).sqrt() + AFTER_IMPACT
    }

    /// Rough cost: particle-steps of the run (particles ∝ 1/l0², steps
    /// from the Courant step at the impact speed, capped by 1 ms).
    fn cost(&self) -> f64 {
        let speed = (2.0 * 9.81 * self.drop_height).sqrt() + 1.0;
        let dt = (self.courant * self.l0 / speed).min(1e-3);
        self.end_time(9.81) / dt / (self.l0 * self.l0)
    }

    /// The `--set` overrides of this cell on the default case.
    pub fn overrides(&self) -> Vec<String> {
        vec![
            format!("wedge.deadrise_deg={}", self.deadrise_deg),
            format!("wedge.drop_height={}", self.drop_height),
            format!("wedge.mass_per_metre={}", self.mass_per_metre),
            format!("solver.l0={}", self.l0),
            format!("solver.courant={}", self.courant),
            format!("case.end_time={}", self.end_time(9.81)),
        ]
    }
}

/// The pairwise design: greedily, the cell that covers most factor-level
/// pairs not yet covered, the cheapest among equals, until every pair is
/// covered; then, up to `at_least` cells, the cell that adds most new
/// level triples (of any three factors), again cheapest among equals, so
/// the extra cells vary rather than repeat the cheapest corner.
/// Deterministic.
pub fn design(at_least: usize) -> Vec<Cell> {
    let mut all = Vec::new();
    for &deadrise_deg in &DEADRISE {
        for &drop_height in &DROP_HEIGHT {
            for &mass_per_metre in &MASS {
                for &l0 in &L0 {
                    for &courant in &COURANT {
                        all.push(Cell {
                            deadrise_deg,
                            drop_height,
                            mass_per_metre,
                            l0,
                            courant,
                        });
                    }
                }
            }
        }
    }
    let sizes = [
        DEADRISE.len(),
        DROP_HEIGHT.len(),
        MASS.len(),
        L0.len(),
        COURANT.len(),
    ];
    let mut uncovered = std::collections::BTreeSet::new();
    for a in 0..5 {
        for b in a + 1..5 {
            for la in 0..sizes[a] {
                for lb in 0..sizes[b] {
                    uncovered.insert((a, la, b, lb));
                }
            }
        }
    }
    let pairs_of = |c: &Cell| {
        let l = c.levels();
        let mut out = Vec::with_capacity(10);
        for a in 0..5 {
            for b in a + 1..5 {
                out.push((a, l[a], b, l[b]));
            }
        }
        out
    };
    let mut chosen: Vec<Cell> = Vec::new();
    let mut used = vec![false; all.len()];
    while !uncovered.is_empty() {
        let (best, _) = all
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, c)| {
                let new = pairs_of(c).iter().filter(|p| uncovered.contains(p)).count();
                (k, (new, -c.cost()))
            })
            .max_by(|a, b| a.1.0.cmp(&b.1.0).then(a.1.1.total_cmp(&b.1.1)))
            .expect("cells left while pairs are uncovered");
        used[best] = true;
        for p in pairs_of(&all[best]) {
            uncovered.remove(&p);
        }
        chosen.push(all[best]);
    }
    let triples_of = |c: &Cell| {
        let l = c.levels();
        let mut out = Vec::with_capacity(10);
        for a in 0..5 {
            for b in a + 1..5 {
                for d in b + 1..5 {
                    out.push((a, l[a], b, l[b], d, l[d]));
                }
            }
        }
        out
    };
    let mut seen: std::collections::BTreeSet<_> = chosen.iter().flat_map(triples_of).collect();
    while chosen.len() < at_least {
        let Some((best, _)) = all
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, c)| {
                let new = triples_of(c).iter().filter(|t| !seen.contains(t)).count();
                (k, (new, -c.cost()))
            })
            .max_by(|a, b| a.1.0.cmp(&b.1.0).then(a.1.1.total_cmp(&b.1.1)))
        else {
            break;
        };
        used[best] = true;
        seen.extend(triples_of(&all[best]));
        chosen.push(all[best]);
    }
    chosen
}

/// What one cell did.
#[derive(Clone, Debug, Serialize)]
pub struct CellResult {
    /// The cell.
    #[serde(flatten)]
    pub cell: Cell,
    /// `completed`, or `failed: <diagnosis>`.
    pub status: String,
    /// Simulated time reached, s.
    pub time: f64,
    /// Steps done.
    pub steps: u64,
    /// Failed steps redone with a smaller Δt.
    pub retries: usize,
    /// Downward speed at the keel's crossing of the still-water level, m/s.
    pub impact_speed: Option<f64>,
    /// `√(2 g h)`, m/s.
    pub free_fall_speed: f64,
    /// Least downward speed after impact, m/s (negative: moving up).
    pub least_speed: Option<f64>,
    /// Largest vertical fluid force, N/m.
    pub peak_force: f64,
    /// Fluid particles removed for leaving the domain.
    pub removed: usize,
    /// Largest rise of the body's `½MV² + Mgy` above its start, J/m
    /// (0 or less: never above).
    pub energy_rise: f64,
    /// Wall time, s.
    pub wall_time: f64,
}

/// Runs one cell on the default case with `threads` solver threads.
pub fn run_cell(cell: Cell, threads: usize) -> Result<CellResult, RunError> {
    let mut overrides = cell.overrides();
    overrides.push(format!("solver.threads={threads}"));
    let case = CaseFile::parse(DEFAULT_CASE, DEFAULT_CASE_NAME, &overrides)?;
    let gravity = case.fluid.gravity;
    let mut run = Run::new(case, DEFAULT_CASE_NAME)?;
    let started = Instant::now();
    let mut status = "completed".to_string();
    while !run.finished() {
        if let Err(e) = run.step() {
            status = format!("failed: {e}");
            break;
        }
    }
    let wall_time = started.elapsed().as_secs_f64();
    let summary = run.summary(&status);
    let wedge = summary.wedge.clone();
    let h = run.history();
    let energy_rise = match (h.column("wedge_y"), h.column("wedge_v")) {
        (Some(y), Some(v)) if !h.rows.is_empty() => {
            let m = cell.mass_per_metre;
            let (y0, v0) = (h.rows[0][y], h.rows[0][v]);
            h.rows
                .iter()
                .map(|r| 0.5 * m * (r[v] * r[v] - v0 * v0) + m * gravity * (r[y] - y0))
                .fold(f64::NEG_INFINITY, f64::max)
        }
        _ => 0.0,
    };
    Ok(CellResult {
        cell,
        status,
        time: summary.simulated_time,
        steps: summary.steps,
        retries: summary.retries.total,
        impact_speed: wedge.as_ref().and_then(|w| w.impact_velocity),
        free_fall_speed: (2.0 * gravity * cell.drop_height).sqrt(),
        least_speed: wedge.as_ref().and_then(|w| w.min_velocity_after_impact),
        peak_force: wedge.as_ref().map_or(0.0, |w| w.max_force),
        removed: summary.particles.fluid_removed,
        energy_rise,
        wall_time,
    })
}

/// CSV header of [`CellResult::csv_row`].
pub const CSV_HEADER: &str = "deadrise_deg,drop_height_m,mass_kg_per_m,l0_m,courant,status,time_s,steps,retries,impact_speed_m_s,free_fall_speed_m_s,least_speed_m_s,peak_force_n_per_m,removed,energy_rise_j_per_m,wall_s";

impl CellResult {
    /// One CSV line (the status quoted).
    pub fn csv_row(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        let c = &self.cell;
        format!(
            "{},{},{},{},{},\"{}\",{:.4},{},{},{},{:.4},{},{:.1},{},{:.4},{:.1}",
            c.deadrise_deg,
            c.drop_height,
            c.mass_per_metre,
            c.l0,
            c.courant,
            self.status.replace('"', "'"),
            self.time,
            self.steps,
            self.retries,
            opt(self.impact_speed),
            self.free_fall_speed,
            opt(self.least_speed),
            self.peak_force,
            self.removed,
            self.energy_rise,
            self.wall_time
        )
    }

    /// One Markdown table row.
    pub fn markdown_row(&self) -> String {
        let c = &self.cell;
        let impact = match self.impact_speed {
            Some(v) if self.free_fall_speed > 0.0 => {
                format!("{v:.3} ({:+.1}%)", 100.0 * (v / self.free_fall_speed - 1.0))
            }
            Some(v) => format!("{v:.3}"),
            None => "—".into(),
        };
        let status = if self.status == "completed" {
            "completed".to_string()
        } else {
            self.status.replace('|', "/")
        };
        format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {:.3} |",
            c.deadrise_deg,
            c.drop_height,
            c.mass_per_metre,
            c.l0,
            c.courant,
            status,
            self.retries,
            impact,
            self.least_speed.map_or("—".into(), |v| format!("{v:.3}")),
            self.peak_force,
            self.removed,
            self.energy_rise
        )
    }
}

/// Markdown table header of [`CellResult::markdown_row`].
pub const MARKDOWN_HEADER: &str = "| deadrise ° | drop m | mass kg/m | l0 m | Courant | status | retries | impact m/s (vs √(2gh)) | least m/s | peak force N/m | removed | energy rise J/m |\n|---|---|---|---|---|---|---|---|---|---|---|---|";

/// Runs the whole design, appending each cell to `DIR/extremes.csv` and
/// `DIR/extremes.md` as it finishes (a stopped matrix keeps the cells done).
pub fn run_matrix(
    dir: &Path,
    threads: usize,
    mut print: impl FnMut(&str),
) -> Result<Vec<CellResult>, RunError> {
    let cells = design(60);
    let output = |path: &Path| {
        let p = path.to_path_buf();
        move |source| RunError::Output {
            path: p.clone(),
            source,
        }
    };
    std::fs::create_dir_all(dir).map_err(output(dir))?;
    let csv_path = dir.join("extremes.csv");
    let md_path = dir.join("extremes.md");
    let mut csv = std::fs::File::create(&csv_path).map_err(output(&csv_path))?;
    let mut md = std::fs::File::create(&md_path).map_err(output(&md_path))?;
    writeln!(csv, "{CSV_HEADER}").map_err(output(&csv_path))?;
    writeln!(md, "{MARKDOWN_HEADER}").map_err(output(&md_path))?;
    print(&format!("{} cells", cells.len()));
    let mut results = Vec::new();
    for (k, cell) in cells.into_iter().enumerate() {
        let r = run_cell(cell, threads)?;
        writeln!(csv, "{}", r.csv_row()).map_err(output(&csv_path))?;
        writeln!(md, "{}", r.markdown_row()).map_err(output(&md_path))?;
        csv.flush().map_err(output(&csv_path))?;
        md.flush().map_err(output(&md_path))?;
        print(&format!(
            "{:>2} {} ({:.0} s)",
            k + 1,
            r.markdown_row(),
            r.wall_time
        ));
        results.push(r);
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_design_covers_every_pair_of_levels_in_at_least_60_cells() {
        let cells = design(60);
        assert!(cells.len() >= 60, "{}", cells.len());
        let sizes = [7, 5, 5, 2, 4];
        for a in 0..5 {
            for b in a + 1..5 {
                for la in 0..sizes[a] {
                    for lb in 0..sizes[b] {
                        assert!(
                            cells.iter().any(|c| {
                                let l = c.levels();
                                l[a] == la && l[b] == lb
                            }),
                            "factors {a}/{b} levels {la}/{lb} uncovered"
                        );
                    }
                }
            }
        }
        // No cell twice.
        for (i, c) in cells.iter().enumerate() {
            assert!(!cells[i + 1..].contains(c), "{c:?} twice");
        }
    }
}
