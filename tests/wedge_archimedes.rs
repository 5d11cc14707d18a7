//! Archimedes: a fixed wedge partly immersed in still water carries, on
//! time average, the weight of the water it displaces,
//! `F_y = ρ g A` per metre of span, `A = Wedge::area_below(h - y_keel)` the
//! cross-section below the still-water level `h`.
//!
//! Case `cases/wedge45_archimedes.toml`: 45° wedge, keel 0.1 m below the
//! nominal level 0.3 m, `l0 = 0.01 m`, 2 s simulated (about 25-40 s of wall
//! time on 2 cores). MPS pressure is noisy step to step (±50 % on the
//! force) and the tank sloshes gently after the start, so force and level
//! are averaged over 0.5..2.0 s, after the start-up transient (the removed
//! particles leave a gap around the wedge that closes in the first 0.3 s).
//!
//! The still-water level is measured, not assumed: MPS water loses its
//! initial lattice order and stands about 2 % higher than the block it was
//! made from (here ~7 mm), and its pressure follows the level it stands at
//! (`y + P/(ρ g)` in open water gives the same level). Against the nominal
//! 0.3 m the force reads about 10 % high (`A ∝ d²`); that figure is
//! printed. The level rise itself is bounded below (3 % of the depth) so a
//! fluid that swells goes noticed.

use std::path::Path;

use mps_lab::case::CaseFile;
use mps_lab::mps::{ParticleKind, probes::point_pressure};
use mps_lab::run::Run;

/// Time from which force and level are averaged, s.
const SETTLED: f64 = 0.5;
/// Allowed relative error of the time-averaged force (the 5 %).
const TOLERANCE: f64 = 0.05;
/// Largest level rise over the nominal level accepted, as a share of the depth.
const LEVEL_RISE: f64 = 0.03;

#[test]
fn fixed_wedge_carries_the_weight_of_the_displaced_water() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/wedge45_archimedes.toml");
    let case = CaseFile::load(&path, &[]).expect("the case file is valid");
    let rho = case.fluid.density;
    let g = case.fluid.gravity;
    let end_time = case.case.end_time;
    let mut run = Run::new(case, "wedge45_archimedes.toml").expect("the scene builds");
    let nominal_level = run.water_level();
    let body = run.sim().body().expect("the case has a wedge").clone();
    let levels: Vec<usize> = (0..run.history().columns.len())
        .filter(|&c| run.history().columns[c].starts_with("level_"))
        .collect();
    assert_eq!(levels.len(), 4, "the case has four water-height probes");

    // A pressure point in open water: the level its pressure implies.
    let open_water = glam::DVec2::new(0.1, 0.1);
    let (mut impulse, mut level_time, mut pressure_level_time, mut duration) =
        (0.0, 0.0, 0.0, 0.0);
    while !run.finished() {
        let stats = run.step().expect("the fixed wedge runs without failure");
        if run.sim().time() <= SETTLED {
            continue;
        }
        impulse += run.sim().body().expect("wedge").fluid_force.y * stats.dt;
        let row = run.history().rows.last().expect("a row per step");
        let level = levels.iter().map(|&c| row[c]).sum::<f64>() / levels.len() as f64;
        level_time += level * stats.dt;
        let p = point_pressure(run.sim(), open_water, |k| k == ParticleKind::Fluid);
        pressure_level_time += (open_water.y + p / (rho * g)) * stats.dt;
        duration += stats.dt;
    }
    assert!(duration > 0.9 * (end_time - SETTLED));
    let mean_force = impulse / duration;
    let level = level_time / duration;
    let pressure_level = pressure_level_time / duration;
    let buoyancy = rho * g * body.wedge.area_below(level - body.keel.y);
    let nominal_buoyancy = rho * g * body.wedge.area_below(nominal_level - body.keel.y);
    let ratio = mean_force / buoyancy;
    println!(
        "Archimedes: mean F_y {mean_force:.2} N/m over {SETTLED}..{end_time} s; \
         still-water level {level:.4} m (nominal {nominal_level:.4} m, from open-water pressure \
         {pressure_level:.4} m); rho g A {buoyancy:.2} N/m, ratio {ratio:.4}; \
         against the nominal level {nominal_buoyancy:.2} N/m, ratio {:.4}",
        mean_force / nominal_buoyancy
    );
    let depth = nominal_level;
    assert!(
        (level - nominal_level).abs() <= LEVEL_RISE * depth,
        "the water stands at {level:.4} m, {:.1} % of its depth off the nominal {nominal_level} m",
        100.0 * (level - nominal_level) / depth
    );
    assert!(
        (ratio - 1.0).abs() <= TOLERANCE,
        "time-averaged force {mean_force:.2} N/m is {ratio:.4} of rho g A = {buoyancy:.2} N/m"
    );
}
