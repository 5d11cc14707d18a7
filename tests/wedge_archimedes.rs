//! Archimedes: a fixed wedge partly immersed in still water carries, on
//! time average, the weight of the water it displaces,
//! `F_y = ρ g A` per metre of span, `A = Wedge::area_below(h - y_keel)` the
//! cross-section below the still-water level `h`.
//!
//! Case `cases/wedge45_archimedes.toml`: 45° wedge, keel 0.1 m below the
//! nominal level 0.3 m, `l0 = 0.01 m`, 2 s simulated (about 30-60 s of wall
//! time on 2 cores). MPS pressure is noisy step to step (±50 % on the
//! force) and the tank sloshes gently after the start, so force and level
//! are averaged over 0.5..2.0 s, after the start-up transient (the removed
//! particles leave a gap around the wedge that closes in the first 0.3 s).
//!
//! The still-water level is measured, not assumed: MPS water loses its
//! initial lattice order and stands about 2 % higher than the block it was
//! made from (here ~7 mm), and its pressure follows the level it stands at.
//! `h` is the hydrostatic level of the open water, `y + P/(ρ g)` averaged
//! over twelve points 0.25 m or more from the wedge: the level the pressure
//! field, which is what loads the wedge, corresponds to. The free-surface
//! probes (`max y + l0/2`, ±l0/2 by construction) agree within about 1 mm,
//! and bound the rise (3 % of the depth) so a fluid that swells goes
//! noticed. Against the nominal 0.3 m the force reads about 10 % high
//! (`A ∝ d²`); all three ratios are printed.

mod common;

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

/// Measured 0.990 of ρ g A against the open water's level (earlier builds 1.005
/// and 0.997: round-off through the slow sloshing; 0.954 with the
/// paper's plain gradient, `solver.gradient_correction = false`, half a
/// percent inside the band). Before wall and wedge-surface particles got
/// their own free-surface threshold (0.90 instead of 0.97), 2.3 % of the
/// submerged surface particles carried P = 0 and the plain-gradient ratio
/// read 0.937-0.960 from build to build (round-off through the sloshing
/// moves the last digit). The force formula alone is checked by the unit
/// test `hydrostatic_pressure_integrates_to_the_displaced_weight`.
#[test]
fn fixed_wedge_carries_the_weight_of_the_displaced_water() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/wedge45_archimedes.toml");
    let case =
        CaseFile::load(&path, &[common::TWO_THREADS.to_string()]).expect("the case file is valid");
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

    // Points in open water, left and right of the wedge: the level their
    // pressure implies.
    let open_water: Vec<glam::DVec2> = [0.05, 0.1, 0.7, 0.75]
        .iter()
        .flat_map(|&x| [0.05, 0.1, 0.15].map(|y| glam::DVec2::new(x, y)))
        .collect();
    let (mut impulse, mut level_time, mut pressure_level_time, mut duration) = (0.0, 0.0, 0.0, 0.0);
    while !run.finished() {
        let stats = run.step().expect("the fixed wedge runs without failure");
        if run.sim().time() <= SETTLED {
            continue;
        }
        impulse += run.sim().body().expect("wedge").fluid_force.y * stats.dt;
        let row = run.history().rows.last().expect("a row per step");
        let level = levels.iter().map(|&c| row[c]).sum::<f64>() / levels.len() as f64;
        level_time += level * stats.dt;
        let pressure_level = open_water
            .iter()
            .map(|&x| x.y + point_pressure(run.sim(), x, |k| k == ParticleKind::Fluid) / (rho * g))
            .sum::<f64>()
            / open_water.len() as f64;
        pressure_level_time += pressure_level * stats.dt;
        duration += stats.dt;
    }
    assert!(duration > 0.9 * (end_time - SETTLED));
    let mean_force = impulse / duration;
    let level = level_time / duration;
    let pressure_level = pressure_level_time / duration;
    let buoyancy_at = |h: f64| rho * g * body.wedge.area_below(h - body.keel.y);
    let buoyancy = buoyancy_at(pressure_level);
    let ratio = mean_force / buoyancy;
    println!(
        "Archimedes: mean F_y {mean_force:.2} N/m over {SETTLED}..{end_time} s; \
         hydrostatic level of the open water {pressure_level:.4} m: rho g A {buoyancy:.2} N/m, \
         ratio {ratio:.4}; free-surface probes {level:.4} m: ratio {:.4}; \
         nominal level {nominal_level:.4} m: ratio {:.4}",
        mean_force / buoyancy_at(level),
        mean_force / buoyancy_at(nominal_level)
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
