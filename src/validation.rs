//! Error measures against the project's references (`docs/validation.md`),
//! computed from what a run records: its probe history and, for the wedge,
//! its summary figures. The validation tests and `mps-lab sweep` share them.
//! No Bevy here.
//!
//! - [`martin_moyce_front`]: the dam-break surge front against Martin &
//!   Moyce (1952), the clock anchored at Z = 1.44, T = 1.19.
//! - [`hydrostatic_error`]: the `hydrostatic_deviation` probe over ρ g H.
//! - [`wagner_force_coefficient`], [`wagner_probe_peaks`]: a constant-speed
//!   wedge entry against Wagner (1932); [`logvinovich_force_theory`]: its
//!   force in the modified Logvinovich model (Korobkin 2004).
//! - [`FineFigures`]: impact speed, mean force after impact and smoothed
//!   probe peaks, compared between two runs of one case.

use std::f64::consts::{FRAC_PI_2, PI};

use glam::DVec2;

use crate::case::CaseFile;
use crate::mps::{ParticleKind, Simulation};
use crate::run::{ProbeHistory, is_noisy_quantity};
use crate::signal::{NoiseFigure, effective_width, noise_figure};

/// Why a measure could not be computed from a run's record.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricError {
    /// The probe history has no column starting with this prefix or ending
    /// with this unit.
    #[error("no `{0}` column in the probe record (the case lacks the probe)")]
    MissingColumn(String),
    /// The case lacks what the reference needs.
    #[error("the case has no {0}")]
    MissingCase(&'static str),
    /// The run stopped before the reference's window was covered.
    #[error("the run did not reach {0}")]
    NotReached(String),
}

/// Martin & Moyce, Table 2 (n² = 2): `(T, Z)`, T = t √(2g/a), Z = x/a.
pub const MARTIN_MOYCE: [(f64, f64); 11] = [
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.51, 3.00),
    (2.65, 3.22),
    (2.83, 3.44),
    (2.98, 3.67),
];

/// The simulated surge front at each tabulated T of [`MARTIN_MOYCE`].
#[derive(Clone, Debug, PartialEq)]
pub struct FrontComparison {
    /// Shift applied to the simulated T so that Z = 1.44 at T = 1.19.
    pub shift: f64,
    /// `(T, simulated Z, relative error Z/Z_exp − 1)` per tabulated point.
    pub points: Vec<(f64, f64, f64)>,
}

impl FrontComparison {
    /// RMS of the relative errors.
    pub fn rms(&self) -> f64 {
        rms(self.points.iter().map(|p| p.2))
    }
    /// Largest relative error in magnitude.
    pub fn max_abs(&self) -> f64 {
        self.points.iter().map(|p| p.2.abs()).fold(0.0, f64::max)
    }
}

/// RMS of a sequence (0 for none).
pub fn rms(values: impl IntoIterator<Item = f64>) -> f64 {
    let (sum, n) = values
        .into_iter()
        .fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}

/// The surge front of a dam break (`surge_front` probe) against Martin &
/// Moyce: column width `a` (m), gravity `g` (m/s²). The simulated clock is
/// shifted so that the front reaches Z = 1.44 at T = 1.19 (their clock's
/// anchor), then Z is interpolated at each tabulated T.
pub fn martin_moyce_front(
    history: &ProbeHistory,
    a: f64,
    g: f64,
) -> Result<FrontComparison, MetricError> {
    let front = history
        .column("front")
        .ok_or_else(|| MetricError::MissingColumn("front".into()))?;
    let scale = (2.0 * g / a).sqrt();
    let samples: Vec<(f64, f64)> = history
        .rows
        .iter()
        .map(|r| (r[0] * scale, r[front] / a))
        .collect();
    let (t_anchor, _) = crossing(&samples, |s| s.1 >= 1.44, |s| s.1, 1.44)
        .ok_or_else(|| MetricError::NotReached("a surge front of Z = 1.44".into()))?;
    let shift = 1.19 - t_anchor;
    let points = MARTIN_MOYCE
        .iter()
        .map(|&(t, z_exp)| {
            let (_, z) = crossing(&samples, |s| s.0 + shift >= t, |s| s.0, t - shift)
                .ok_or_else(|| MetricError::NotReached(format!("T = {t} (anchored)")))?;
            Ok((t, z, z / z_exp - 1.0))
        })
        .collect::<Result<_, MetricError>>()?;
    Ok(FrontComparison { shift, points })
}

/// The first sample where `reached` holds, linearly interpolated with the one
/// before at `along(sample) = target`: `(T, Z)`. None if never, or at the first.
fn crossing(
    samples: &[(f64, f64)],
    reached: impl Fn(&(f64, f64)) -> bool,
    along: impl Fn(&(f64, f64)) -> f64,
    target: f64,
) -> Option<(f64, f64)> {
    let k = samples.iter().position(reached)?;
    if k == 0 {
        return None;
    }
    let (s0, s1) = (samples[k - 1], samples[k]);
    let (a0, a1) = (along(&s0), along(&s1));
    let f = if a1 == a0 {
        1.0
    } else {
        (target - a0) / (a1 - a0)
    };
    Some((s0.0 + f * (s1.0 - s0.0), s0.1 + f * (s1.1 - s0.1)))
}

/// Window over which a still tank is scored, s before the end.
pub const HYDROSTATIC_WINDOW: f64 = 0.2;

/// The mean of the `hydrostatic_deviation` probe (the RMS of
/// `P - ρ g (H - y)` over the interior fluid) over the last
/// [`HYDROSTATIC_WINDOW`] s of the record, over `ρ g H`.
pub fn hydrostatic_error(history: &ProbeHistory, case: &CaseFile) -> Result<f64, MetricError> {
    let column = case
        .probes
        .iter()
        .find(|p| p.kind == crate::case::ProbeType::HydrostaticDeviation)
        .and_then(|p| history.column(&format!("{}[", p.name)))
        .ok_or_else(|| MetricError::MissingColumn("hydrostatic_deviation probe".into()))?;
    let depth = case
        .fluid_blocks
        .iter()
        .map(|b| b.y_max)
        .fold(0.0, f64::max);
    if depth <= 0.0 {
        return Err(MetricError::MissingCase("fluid block"));
    }
    let end = history.rows.last().map_or(0.0, |r| r[0]);
    let window: Vec<f64> = history
        .rows
        .iter()
        .filter(|r| r[0] > end - HYDROSTATIC_WINDOW)
        .map(|r| r[column])
        .collect();
    if window.is_empty() || end <= 0.0 {
        return Err(MetricError::NotReached("any step".into()));
    }
    let mean = window.iter().sum::<f64>() / window.len() as f64;
    Ok(mean / (case.fluid.density * case.fluid.gravity * depth))
}

/// The RMS of `P - ρ g (depth - y)` over the interior fluid, over `ρ g depth`:
/// the hydrostatic test's per-sample figure (the probe's, relative).
pub fn hydrostatic_rms(sim: &Simulation, density: f64, gravity: f64, depth: f64) -> f64 {
    crate::mps::probes::hydrostatic_deviation(sim, depth, density, gravity)
        / (density * gravity * depth)
}

/// Window of the Wagner comparison, s after the keel touches the water:
/// Wagner's wetted half-width grows from 0.027 to 0.109 m (30°, 1 m/s).
pub const WAGNER_WINDOW: (f64, f64) = (0.01, 0.04);

/// Wagner's force coefficient `F/(ρ V³ t) = (π³/4) cot²β`, β the deadrise (rad).
pub fn wagner_force_theory(deadrise: f64) -> f64 {
    PI.powi(3) / 4.0 / deadrise.tan().powi(2)
}

/// Wagner's peak pressure coefficient `Cp_max = ((π/2) cot β)²`.
pub fn wagner_cp_theory(deadrise: f64) -> f64 {
    (FRAC_PI_2 / deadrise.tan()).powi(2)
}

/// Wagner's pressure coefficient at the keel, the outer solution's
/// `2 ċ/V = π cot β`: at constant speed a face point's pressure, after the
/// spray root has passed it, tends to it. It exceeds the root's
/// [`wagner_cp_theory`] above 38.1° of deadrise (`cot β < 4/π`): 3.14
/// against 2.47 at 45°, 5.44 against 7.40 at 30°.
pub fn wagner_keel_cp_theory(deadrise: f64) -> f64 {
    PI / deadrise.tan()
}

/// The force coefficient `F/(ρ V³ t)` of a wedge entering at constant speed
/// in the modified Logvinovich model (MLM; Korobkin 2004, "Analytical
/// models of water impact", Eur. J. Appl. Math. 15), β the deadrise (rad).
///
/// Wagner's theory keeps only the first of the three terms of Bernoulli's
/// pressure on the body; the MLM keeps all of them, with the flat plate's
/// potential `φ₀ = -V √(c² - x²)` carried from `y = 0` to the body surface
/// `y = f(x) - h(t)` by one Taylor term and Wagner's wetted half-width
/// `c = (π/2) V t cot β`. For constant V (`ḣ = V`, `ḧ = 0`) that gives
///
/// `p = ρ V c ċ / √(c² - x²) - ½ ρ V² [1 + x² / ((c² - x²)(1 + f'²))]`
///
/// ([`logvinovich_pressure`]), integrated over the face where it is
/// positive (it turns negative just inside `c`). For β → 0 the extra terms
/// vanish and the force tends to Wagner's; at 30° it is 15.09, 0.649 of
/// Wagner's 23.26. The derivation is in `docs/validation.md` §3.
pub fn logvinovich_force_theory(deadrise: f64) -> f64 {
    let t2 = deadrise.tan().powi(2);
    let k = FRAC_PI_2 / deadrise.tan();
    let s = logvinovich_zero(deadrise);
    // ∫₀^s p/(ρV²) d(x/c), with u = 1/√(1 - ξ²): ∫u = asin, ∫u² = atanh.
    let integral = k * s.asin() - 0.5 * s - (s.atanh() - s) / (2.0 * (1.0 + t2));
    2.0 * k * integral
}

/// The MLM's pressure on a wedge's face at `ξ = x/c` (`0 ≤ ξ < 1`), over
/// `ρ V²` ([`logvinovich_force_theory`]).
pub fn logvinovich_pressure(deadrise: f64, xi: f64) -> f64 {
    let t2 = deadrise.tan().powi(2);
    let k = FRAC_PI_2 / deadrise.tan();
    let u2 = 1.0 / (1.0 - xi * xi);
    k * u2.sqrt() - 0.5 * (1.0 + (u2 - 1.0) / (1.0 + t2))
}

/// Where the MLM's pressure on the face falls to zero, as `x/c`: the larger
/// root in `u = 1/√(1 - ξ²)` of `u² - 2k(1 + tan²β) u + tan²β = 0`.
fn logvinovich_zero(deadrise: f64) -> f64 {
    let t2 = deadrise.tan().powi(2);
    let a = FRAC_PI_2 / deadrise.tan() * (1.0 + t2);
    let u = a + (a * a - t2).sqrt();
    (1.0 - 1.0 / (u * u)).sqrt()
}

/// Where Wagner's jet-root solution puts its peak, the constant `k` of
/// [`wagner_composite_pressure`]: 5 puts it at the outer solution's `c`.
pub const WAGNER_ROOT_AT_C: f64 = 5.0;

/// Wagner's composite pressure on the face of a wedge entering still water
/// at constant speed `V`, Pa, at horizontal distance `x` (m) from the keel,
/// `t` (s) after contact, β the deadrise (rad), ρ the density.
///
/// The outer solution `ρ V c ċ / √(c² − x²)` (`c = (π/2) V t cot β`) is
/// infinite at the wetted edge; near it Wagner's (1932) jet-root solution
/// holds, given by a parameter `τ > 0`:
///
/// `p = ½ ρ ċ² · 4√τ / (1 + √τ)²` at `(x − c)/δ = −(τ + 4√τ + ln τ − k)/π`,
///
/// with `δ = π V² c / (8 ċ²) = V t tanβ / 4` the jet's thickness, the value
/// at which both solutions share the part `2 ρ ċ² √(δ / (π (c − x)))` near
/// the edge. The composite is outer + inner − common inside `c`, the inner
/// one alone beyond it (the jet, where the pressure falls to 0). The root's
/// peak is `½ ρ ċ²`, Wagner's `Cp_max`. `k` places that peak relative to
/// `c` (at `(k − 5)δ/π`; [`WAGNER_ROOT_AT_C`] puts it at `c`) and sets how
/// far the inner solution's tail departs from the outer one; its value
/// follows from matching at the next order, which is not done here, so
/// the tests that use this composite take two values (5 and −1) and ask
/// the same of both. At 30° (`δ/c = tan²β/2π = 0.053`, not small) the
/// composite carries 0.76–0.81 of the outer solution's force. It is the
/// signal without noise the face probes' noise figure is calibrated
/// against (docs/pressure.md, "What Wagner's own pressure reads as").
pub fn wagner_composite_pressure(
    deadrise: f64,
    speed: f64,
    density: f64,
    x: f64,
    t: f64,
    k: f64,
) -> f64 {
    wagner_entry_pressure(deadrise, Entry::constant(speed, t), density, x, k)
}

/// A wedge's entry at one instant, for Wagner's solution with a speed that
/// changes (a free fall): its downward speed `V` (m/s), its rate `dV/dt`
/// (m/s², positive while it speeds up) and the keel's depth below the
/// still-water level `h` (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Entry {
    /// Downward speed, m/s.
    pub speed: f64,
    /// `dV/dt`, m/s².
    pub acceleration: f64,
    /// Keel depth below the still-water level, m.
    pub penetration: f64,
}

impl Entry {
    /// Constant speed `V`, `t` s after contact: `h = V t`.
    pub fn constant(speed: f64, t: f64) -> Entry {
        Entry {
            speed,
            acceleration: 0.0,
            penetration: speed * t,
        }
    }

    /// The wetted half-width `c = (π/2) h cot β` and its rate
    /// `ċ = (π/2) V cot β` (Wagner's, for any history of `V`).
    pub fn wetted(&self, deadrise: f64) -> (f64, f64) {
        (
            FRAC_PI_2 * self.penetration / deadrise.tan(),
            wagner_width_slope(self.speed, deadrise),
        )
    }
}

/// [`wagner_composite_pressure`] for an entry whose speed changes: the
/// flat plate's potential `φ = −V √(c² − x²)` gives the outer pressure
/// `−ρ ∂φ/∂t = ρ (V c ċ / √(c² − x²) + V̇ √(c² − x²))`, the second term the
/// added mass's share (negative while the wedge slows); the jet root takes
/// the instant's `ċ`, and `δ = h tanβ/4` as before. At constant speed it is
/// the constant-speed composite.
pub fn wagner_entry_pressure(deadrise: f64, entry: Entry, density: f64, x: f64, k: f64) -> f64 {
    if entry.penetration <= 0.0 {
        return 0.0;
    }
    let (c, c_dot) = entry.wetted(deadrise);
    let delta = entry.penetration * deadrise.tan() / 4.0;
    // τ from (x − c)/δ: u = ln τ, and τ + 4√τ + ln τ rises with u.
    let target = k - PI * (x - c) / delta;
    // Far out on the jet τ underflows: the pressure there is 0.
    if target < -60.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (-60.0f64, 60.0f64);
    for _ in 0..64 {
        let u = 0.5 * (lo + hi);
        let value = u.exp() + 4.0 * (0.5 * u).exp() + u;
        if value < target { lo = u } else { hi = u }
    }
    let root = (0.5 * (lo + hi)).exp().sqrt();
    let inner = 0.5 * density * c_dot * c_dot * 4.0 * root / (1.0 + root).powi(2);
    if x >= c {
        return inner;
    }
    let half_chord = (c * c - x * x).sqrt();
    let outer = density * (entry.speed * c * c_dot / half_chord + entry.acceleration * half_chord);
    let common = 2.0 * density * c_dot * c_dot * (delta / (PI * (c - x))).sqrt();
    outer + inner - common
}

/// Wagner's vertical force on a wedge whose speed changes, N/m: the
/// flat plate's added mass `m = ρ π c²/2` gives `F = d(m V)/dt =
/// ρ π c ċ V + ρ π c² V̇ / 2`; at constant speed Wagner's `(π³/4) cot²β ρ V³ t`.
pub fn wagner_entry_force(deadrise: f64, entry: Entry, density: f64) -> f64 {
    if entry.penetration <= 0.0 {
        return 0.0;
    }
    let (c, c_dot) = entry.wetted(deadrise);
    density * PI * (c * c_dot * entry.speed + 0.5 * c * c * entry.acceleration)
}

/// What a face probe `distance` (m) along the face from the keel reads of
/// [`wagner_composite_pressure`], Pa, `t` s after contact: the probe's
/// `(1 - r/radius)²`-weighted mean ([`crate::mps::probes::probe_weight`])
/// over points `l0` apart along the face, where the body's surface
/// particles lie. (Their exact layout, `l0` apart from the keel and half a
/// spacing inside the face, reads within 1 % of this at the 30° case's
/// probes, and its noise figure within 0.01 q.)
#[allow(clippy::too_many_arguments)]
pub fn wagner_probe_reading(
    deadrise: f64,
    speed: f64,
    density: f64,
    l0: f64,
    radius: f64,
    distance: f64,
    t: f64,
    k: f64,
) -> f64 {
    wagner_entry_probe_reading(
        deadrise,
        Entry::constant(speed, t),
        density,
        (l0, radius),
        distance,
        k,
    )
}

/// [`wagner_probe_reading`] of [`wagner_entry_pressure`]: what a face probe
/// reads of Wagner's pressure for an entry whose speed changes;
/// `(l0, radius)` the spacing and the probe's reach.
pub fn wagner_entry_probe_reading(
    deadrise: f64,
    entry: Entry,
    density: f64,
    (l0, radius): (f64, f64),
    distance: f64,
    k: f64,
) -> f64 {
    let first = ((distance - radius) / l0).floor().max(0.0) as usize;
    let last = ((distance + radius) / l0).ceil().max(0.0) as usize;
    let (mut sum, mut weights) = (0.0, 0.0);
    for j in first..=last {
        let along = (j as f64 + 0.5) * l0;
        let w = crate::mps::probes::probe_weight((along - distance).abs(), radius);
        if w > 0.0 {
            let x = along * deadrise.cos();
            sum += w * wagner_entry_pressure(deadrise, entry, density, x, k);
            weights += w;
        }
    }
    if weights > 0.0 { sum / weights } else { 0.0 }
}

/// Wagner's wetted half-width growth `dc/dt = (π/2) V cot β`, m/s.
pub fn wagner_width_slope(speed: f64, deadrise: f64) -> f64 {
    FRAC_PI_2 * speed / deadrise.tan()
}

/// The largest deadrise the window draws Wagner's theories for, degrees:
/// his is a small-deadrise theory, indicative at 45° (its jet, `tan²β/2π`
/// of the wetted half-width, is 0.16 of it there and as wide as it at 68°).
pub const MAX_THEORY_DEADRISE_DEG: f64 = 45.0;

/// Wagner's solution along a free fall's own record: the face probes'
/// reading ([`wagner_entry_probe_reading`]) and the force
/// ([`wagner_entry_force`]) at the recorded keel depth, speed
/// and its rate, from contact until the wetted half-width reaches the
/// chine, up to 45° of deadrise. A free fall's theory depends on how the
/// run goes, so it grows with the record: [`Self::update`] reads only the
/// rows added since its last call, a point every [`Self::SPACING`] s.
#[derive(Clone, Debug, Default)]
pub struct FallingTheory {
    /// The run (its frame's generation) the curves are of.
    generation: Option<u64>,
    /// History rows read so far.
    rows: usize,
    /// Time of the next point, s.
    next_time: f64,
    /// The chine has been reached: no more points.
    ended: bool,
    /// `(history column, [t, Pa])` per face probe.
    pub probes: Vec<(usize, Vec<[f64; 2]>)>,
    /// `[t, N/m]`.
    pub force: Vec<[f64; 2]>,
}

impl FallingTheory {
    /// Simulated time between two points, s.
    pub const SPACING: f64 = 2.5e-4;

    /// Takes in the rows of `history` added since the last call (all of
    /// them for a new `generation`); empty curves for anything but a
    /// free-falling wedge of at most 45° deadrise.
    pub fn update(
        &mut self,
        generation: u64,
        case: &CaseFile,
        history: &ProbeHistory,
        (l0, water_level): (f64, f64),
    ) {
        if self.generation != Some(generation) || history.rows.len() < self.rows {
            *self = FallingTheory {
                generation: Some(generation),
                ..FallingTheory::default()
            };
        }
        let Some(wedge) = case.wedge.as_ref() else {
            return;
        };
        let deadrise = wedge.deadrise_deg.to_radians();
        if wedge.motion != crate::case::MotionType::FreeFall
            || deadrise > MAX_THEORY_DEADRISE_DEG.to_radians() + 1e-12
            || self.ended
        {
            return;
        }
        let (Some(keel), Some(v), Some(a)) = (
            history.column("wedge_y"),
            history.column("wedge_v"),
            history.column("wedge_a"),
        ) else {
            return;
        };
        if self.probes.is_empty() {
            self.probes = (0..wedge.probe_distances.len())
                .filter_map(|i| Some((history.column(&format!("P{}[", i + 1))?, Vec::new())))
                .collect();
        }
        let radius = case.solver.radius_number_density * l0;
        let density = case.fluid.density;
        for row in &history.rows[self.rows..] {
            let entry = Entry {
                speed: -row[v],
                acceleration: -row[a],
                penetration: water_level - row[keel],
            };
            if entry.penetration <= 0.0 || row[0] < self.next_time {
                continue;
            }
            if entry.wetted(deadrise).0 >= 0.5 * wedge.breadth {
                self.ended = true;
                break;
            }
            self.next_time = row[0] + Self::SPACING;
            for ((_, points), &distance) in self.probes.iter_mut().zip(&wedge.probe_distances) {
                let p = wagner_entry_probe_reading(
                    deadrise,
                    entry,
                    density,
                    (l0, radius),
                    distance,
                    WAGNER_ROOT_AT_C,
                );
                points.push([row[0], p]);
            }
            self.force
                .push([row[0], wagner_entry_force(deadrise, entry, density)]);
        }
        self.rows = history.rows.len();
    }
}

/// A constant-velocity wedge's entry: `(deadrise rad, speed m/s, contact
/// time s)` from its case (the keel starts `drop_height` above the water).
pub fn wedge_entry(case: &CaseFile) -> Result<(f64, f64, f64), MetricError> {
    let w = case
        .wedge
        .as_ref()
        .ok_or(MetricError::MissingCase("[wedge]"))?;
    let speed = w.velocity.unwrap_or_default();
    if w.motion != crate::case::MotionType::ConstantVelocity || speed <= 0.0 {
        return Err(MetricError::MissingCase(
            "wedge with motion = \"constant_velocity\" and velocity > 0",
        ));
    }
    Ok((w.deadrise_deg.to_radians(), speed, w.drop_height / speed))
}

/// Least-squares fit of `F_y = C_F ρ V³ t` through the origin over
/// `window` (s after `contact`), each sample weighted by its time step, from
/// the body-force column (`…_fy[N/m]`): `C_F`.
pub fn wagner_force_coefficient(
    history: &ProbeHistory,
    contact: f64,
    density: f64,
    speed: f64,
    window: (f64, f64),
) -> Result<f64, MetricError> {
    let force = history
        .columns
        .iter()
        .position(|c| c.ends_with("_fy[N/m]"))
        .ok_or_else(|| MetricError::MissingColumn("_fy[N/m]".into()))?;
    let end = history.rows.last().map_or(0.0, |r| r[0]);
    if end + 1e-9 < contact + window.1 {
        return Err(MetricError::NotReached(format!(
            "t = {:.4} s (contact + {} s)",
            contact + window.1,
            window.1
        )));
    }
    let (mut force_t, mut t_t) = (0.0, 0.0);
    for pair in history.rows.windows(2) {
        let dt = pair[1][0] - pair[0][0];
        let t = pair[1][0] - contact;
        // Every step that starts before the window's end and ends inside
        // or past its start (a run stepped while t < window end).
        if t < window.0 || pair[0][0] - contact >= window.1 {
            continue;
        }
        force_t += pair[1][force] * t * dt;
        t_t += t * t * dt;
    }
    if t_t <= 0.0 {
        return Err(MetricError::NotReached("the Wagner window".into()));
    }
    Ok(force_t / t_t / (density * speed.powi(3)))
}

/// The smoothed peak (largest centred moving mean, `noise_window` s wide)
/// of each wedge face probe `P1…` over `½ρV²`, for the probes whose point
/// Wagner's wetted half-width passes before the record ends: `(column,
/// distance m, Cp)`.
pub fn wagner_probe_peaks(
    history: &ProbeHistory,
    case: &CaseFile,
    noise_window: f64,
) -> Result<Vec<(String, f64, f64)>, MetricError> {
    let (deadrise, speed, contact) = wedge_entry(case)?;
    let distances = &case.wedge.as_ref().expect("checked").probe_distances;
    let end = history.rows.last().map_or(0.0, |r| r[0]);
    let times: Vec<f64> = history.rows.iter().map(|r| r[0]).collect();
    let dynamic = 0.5 * case.fluid.density * speed * speed;
    let slope = wagner_width_slope(speed, deadrise);
    let mut peaks = Vec::new();
    for (i, d) in distances.iter().enumerate() {
        let name = format!("P{}[", i + 1);
        let column = history
            .column(&name)
            .ok_or_else(|| MetricError::MissingColumn(name.clone()))?;
        // Wagner's wetted region reaches the point at x = d cos β; allow
        // the smoothing window after it for the peak to be seen.
        let passes = contact + d * deadrise.cos() / slope;
        if passes + noise_window > end {
            continue;
        }
        let values: Vec<f64> = history.rows.iter().map(|r| r[column]).collect();
        let figure = noise_figure(&times, &values, noise_window);
        peaks.push((
            history.columns[column].clone(),
            *d,
            figure.smoothed_max / dynamic,
        ));
    }
    if peaks.is_empty() {
        return Err(MetricError::NotReached(
            "Wagner's wetted width at any face probe".into(),
        ));
    }
    Ok(peaks)
}

/// Time-averaged pressure on the wedge's right face binned by
/// `ξ = x / c_Wagner(t)`: the peak pressure measure of
/// `tests/wedge_wagner.rs`, which reads the particles every step (a probe
/// record does not hold them).
#[derive(Clone, Debug)]
pub struct FacePressureBins {
    width_slope: f64,
    bin: f64,
    right_normal: DVec2,
    sums: Vec<(f64, f64)>,
}

impl FacePressureBins {
    /// `bins` bins `bin` wide in ξ, for a wedge of `deadrise` (rad) at `speed` (m/s).
    pub fn new(deadrise: f64, speed: f64, bin: f64, bins: usize) -> Self {
        Self {
            width_slope: wagner_width_slope(speed, deadrise),
            bin,
            right_normal: DVec2::new(deadrise.sin(), -deadrise.cos()),
            sums: vec![(0.0, 0.0); bins],
        }
    }

    /// Adds the right face's surface pressures at `t` s after contact,
    /// weighted by the step `dt`.
    pub fn sample(&mut self, sim: &Simulation, t: f64, dt: f64) {
        let Some(body) = sim.body() else { return };
        let c = self.width_slope * t;
        let p = sim.particles();
        for (k, i) in body.particle_range().enumerate() {
            if p.kind[i] != ParticleKind::BodySurface || body.shape.normals[k] != self.right_normal
            {
                continue;
            }
            let pressure = p.pressure[i];
            let xi = (p.position[i].x - body.keel.x) / c;
            let bin = (xi / self.bin) as usize;
            if let Some(b) = self.sums.get_mut(bin) {
                b.0 += pressure * dt;
                b.1 += dt;
            }
        }
    }

    /// The largest bin mean over `dynamic` (½ρV²) and the ξ of its bin centre.
    pub fn peak(&self, dynamic: f64) -> (f64, f64) {
        let (bin, cp) = self
            .sums
            .iter()
            .map(|(sum, time)| {
                if *time > 0.0 {
                    sum / time / dynamic
                } else {
                    0.0
                }
            })
            .enumerate()
            .fold(
                (0, 0.0),
                |best, (i, cp)| if cp > best.1 { (i, cp) } else { best },
            );
        (cp, (bin as f64 + 0.5) * self.bin)
    }
}

/// Least-squares line through `(t, c)`: slope and R².
pub fn linear_fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let mean_t = points.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_c = points.iter().map(|p| p.1).sum::<f64>() / n;
    let (mut stc, mut stt, mut scc) = (0.0, 0.0, 0.0);
    for (t, c) in points {
        stc += (t - mean_t) * (c - mean_c);
        stt += (t - mean_t).powi(2);
        scc += (c - mean_c).powi(2);
    }
    (stc / stt, stc * stc / (stt * scc))
}

/// A wedge run's figures that a finer run of the same case is expected to
/// converge: the `fine` reference of `mps-lab sweep`.
#[derive(Clone, Debug, PartialEq)]
pub struct FineFigures {
    /// Downward speed at impact, m/s (the summary's `wedge.impact_velocity`).
    pub impact_speed: Option<f64>,
    /// Time-weighted mean vertical fluid force from impact to the end, N/m
    /// ([`mean_over`]).
    pub mean_force_after_impact: Option<f64>,
    /// Peak of the vertical fluid force's moving mean (over the noise
    /// window), N/m.
    pub peak_force: Option<f64>,
    /// Each pressure column's noise figure (its smoothed peak, noise and
    /// window), Pa: `(column, figure)`.
    pub probes: Vec<(String, NoiseFigure)>,
    /// The width the peaks were smoothed over, s: the case's noise window,
    /// or twice the record's median step where that is wider
    /// ([`crate::signal::effective_width`]).
    pub window: f64,
}

/// The finest run of a comparison, kept whole so that each coarser run is
/// compared with it smoothed alike.
///
/// A smoothed peak depends on the smoothing width, and the width a record
/// is smoothed over widens with its time step: the Live preset's 4 ms step
/// is smoothed over 8 ms, the Fine preset's 0.4 ms one over the case's
/// 2 ms. Compared as they are, Live's 8 ms peaks stood against Fine's 2 ms
/// ones, which are 10–28 % higher on the 45° drop (docs/benchmarks.md,
/// "Live against Fine"). So the reference's peaks are taken again over the
/// compared run's width when that is wider.
#[derive(Clone, Debug)]
pub struct FineReference {
    history: ProbeHistory,
    impact_time: Option<f64>,
    figures: FineFigures,
}

impl FineReference {
    /// The finest run's record, impact time and speed, and the case's
    /// noise window, s.
    pub fn new(
        history: ProbeHistory,
        impact_time: Option<f64>,
        impact_speed: Option<f64>,
        noise_window: f64,
    ) -> Self {
        let figures = FineFigures::from_record(&history, impact_time, impact_speed, noise_window);
        Self {
            history,
            impact_time,
            figures,
        }
    }

    /// The finest run's figures at its own smoothing width.
    pub fn figures(&self) -> &FineFigures {
        &self.figures
    }

    /// The finest run's figures smoothed over `window` s, or over its own
    /// width where that is wider.
    pub fn figures_at(&self, window: f64) -> FineFigures {
        if window > self.figures.window * (1.0 + 1e-9) {
            FineFigures::from_record(
                &self.history,
                self.impact_time,
                self.figures.impact_speed,
                window,
            )
        } else {
            self.figures.clone()
        }
    }

    /// `run`'s relative differences from this reference ([`FineFigures::differences`]),
    /// the reference smoothed over `run`'s width where that is the wider.
    pub fn differences(&self, run: &FineFigures) -> Vec<(String, f64)> {
        run.differences(&self.figures_at(run.window))
    }
}

/// Time-weighted mean of column `col` over the steps ending in `from..=to`
/// (NaN if none does): steps vary in length, and each sample stands for
/// the step that ends at it.
pub fn mean_over(h: &ProbeHistory, col: usize, from: f64, to: f64) -> f64 {
    let (mut sum, mut weight) = (0.0, 0.0);
    for w in h.rows.windows(2) {
        if (from..=to).contains(&w[1][0]) {
            let dt = w[1][0] - w[0][0];
            sum += w[1][col] * dt;
            weight += dt;
        }
    }
    sum / weight
}

impl FineFigures {
    /// From a probe record, the impact time and speed (None if the keel
    /// never reached the water) and the smoothing width, s.
    pub fn from_record(
        history: &ProbeHistory,
        impact_time: Option<f64>,
        impact_speed: Option<f64>,
        noise_window: f64,
    ) -> Self {
        let force = history.columns.iter().position(|c| c.ends_with("_fy[N/m]"));
        let end = history.rows.last().map_or(0.0, |r| r[0]);
        let mean_force_after_impact = force
            .zip(impact_time)
            .map(|(f, t0)| mean_over(history, f, t0, end))
            .filter(|m| m.is_finite());
        let times: Vec<f64> = history.rows.iter().map(|r| r[0]).collect();
        let peak_force = force.map(|f| {
            let values: Vec<f64> = history.rows.iter().map(|r| r[f]).collect();
            noise_figure(&times, &values, noise_window).smoothed_max
        });
        let probes = history
            .columns
            .iter()
            .enumerate()
            .filter(|(_, c)| c.ends_with("[Pa]") && is_noisy_quantity(c))
            .map(|(k, c)| {
                let values: Vec<f64> = history.rows.iter().map(|r| r[k]).collect();
                (c.clone(), noise_figure(&times, &values, noise_window))
            })
            .collect();
        Self {
            impact_speed,
            mean_force_after_impact,
            peak_force,
            probes,
            window: effective_width(&times, noise_window),
        }
    }

    /// Relative differences `self/finest − 1`: `(figure, difference)` for
    /// the impact speed, the mean force after impact, the smoothed force's
    /// peak and each probe peak that both have (a zero reference is
    /// skipped).
    pub fn differences(&self, finest: &FineFigures) -> Vec<(String, f64)> {
        let relative = |a: f64, b: f64| (b != 0.0).then(|| a / b - 1.0);
        let mut out = Vec::new();
        if let (Some(a), Some(b)) = (self.impact_speed, finest.impact_speed)
            && let Some(d) = relative(a, b)
        {
            out.push(("impact_speed".to_string(), d));
        }
        if let (Some(a), Some(b)) = (self.mean_force_after_impact, finest.mean_force_after_impact)
            && let Some(d) = relative(a, b)
        {
            out.push(("mean_force".to_string(), d));
        }
        if let (Some(a), Some(b)) = (self.peak_force, finest.peak_force)
            && let Some(d) = relative(a, b)
        {
            out.push(("peak_force".to_string(), d));
        }
        for (column, a) in &self.probes {
            if let Some((_, b)) = finest.probes.iter().find(|(c, _)| c == column)
                && let Some(d) = relative(a.smoothed_max, b.smoothed_max)
            {
                let name = column.split('[').next().unwrap_or(column);
                out.push((format!("peak_{name}"), d));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn history(columns: &[&str], rows: Vec<Vec<f64>>) -> ProbeHistory {
        ProbeHistory {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows,
        }
    }

    #[test]
    fn a_front_on_the_table_scores_zero() {
        // A front that follows Martin & Moyce's table exactly (piecewise
        // linear through it, in T and Z units with a = 1, 2g/a = 1).
        let g = 0.5;
        let mut rows = vec![vec![0.0, 1.0]];
        rows.extend(MARTIN_MOYCE.iter().map(|&(t, z)| vec![t, z]));
        rows.push(vec![3.2, 3.9]);
        let h = history(&["t[s]", "front[m]"], rows);
        let c = martin_moyce_front(&h, 1.0, g).expect("scores");
        assert!(c.shift.abs() < 1e-12);
        assert!(c.rms() < 1e-12, "{c:?}");
    }

    #[test]
    fn a_front_that_stops_early_is_not_reached() {
        let h = history(&["t[s]", "front[m]"], vec![vec![0.0, 1.0], vec![1.0, 1.2]]);
        assert!(matches!(
            martin_moyce_front(&h, 1.0, 0.5),
            Err(MetricError::NotReached(_))
        ));
    }

    #[test]
    fn a_force_growing_as_wagner_fits_its_coefficient() {
        let (rho, v, contact, cf): (f64, f64, f64, f64) = (1000.0, 1.0, 0.005, 23.0);
        let rows: Vec<Vec<f64>> = (0..=500)
            .map(|k| {
                let t = k as f64 * 1e-4;
                vec![t, cf * rho * v.powi(3) * (t - contact).max(0.0)]
            })
            .collect();
        let h = history(&["t[s]", "wedge_fy[N/m]"], rows);
        let fitted = wagner_force_coefficient(&h, contact, rho, v, WAGNER_WINDOW).expect("fits");
        assert!((fitted / cf - 1.0).abs() < 1e-9, "{fitted}");
    }

    #[test]
    fn logvinovich_force_is_the_integral_of_its_pressure() {
        for degrees in [10.0f64, 30.0, 45.0] {
            let beta = degrees.to_radians();
            let zero = logvinovich_zero(beta);
            assert!(logvinovich_pressure(beta, zero).abs() < 1e-9);
            assert!(logvinovich_pressure(beta, 0.999 * zero) > 0.0);
            assert!(logvinovich_pressure(beta, zero + 0.1 * (1.0 - zero)) < 0.0);
            // Midpoint rule over ξ in (0, zero); the integrand's peak near
            // the zero needs a fine grid.
            let n = 400_000;
            let h = zero / n as f64;
            let integral: f64 = (0..n)
                .map(|i| logvinovich_pressure(beta, (i as f64 + 0.5) * h) * h)
                .sum();
            let k = FRAC_PI_2 / beta.tan();
            let closed = logvinovich_force_theory(beta);
            assert!(
                (2.0 * k * integral / closed - 1.0).abs() < 1e-6,
                "{degrees}: {} vs {closed}",
                2.0 * k * integral
            );
        }
    }

    #[test]
    fn logvinovich_force_tends_to_wagners_at_small_deadrise() {
        let ratio = |degrees: f64| {
            let beta = degrees.to_radians();
            logvinovich_force_theory(beta) / wagner_force_theory(beta)
        };
        // Below Wagner's, and closer the flatter the wedge.
        let ratios: Vec<f64> = [45.0, 30.0, 10.0, 1.0, 0.1].map(ratio).to_vec();
        assert!(ratios.windows(2).all(|w| w[0] < w[1]), "{ratios:?}");
        assert!(ratios[4] < 1.0 && ratios[4] > 0.99, "{ratios:?}");
        // The figure the 30° test compares with.
        let thirty = logvinovich_force_theory(30f64.to_radians());
        assert!((thirty - 15.086).abs() < 1e-3, "{thirty}");
    }

    #[test]
    fn the_mean_force_after_impact_weights_each_step_by_its_length() {
        // Impact at 1.5 s; then a 1 s step ending at 100 N/m and two 0.1 s
        // steps at 400: time-weighted 150, not the rows' plain mean 300.
        let h = history(
            &["t[s]", "wedge_fy[N/m]", "P1[Pa]"],
            vec![
                vec![0.0, 0.0, 0.0],
                vec![1.0, 0.0, 0.0],
                vec![2.0, 100.0, 5.0],
                vec![2.1, 400.0, 5.0],
                vec![2.2, 400.0, 5.0],
            ],
        );
        let f = FineFigures::from_record(&h, Some(1.5), Some(1.0), 1e-3);
        let mean = f.mean_force_after_impact.expect("a mean");
        assert!((mean - 150.0).abs() < 1e-9, "{mean}");
        assert_eq!(f.probes.len(), 1);
        assert_eq!(f.probes[0].1.smoothed_max, 5.0);
        // No impact: no mean.
        let none = FineFigures::from_record(&h, None, None, 1e-3);
        assert_eq!(none.mean_force_after_impact, None);
    }

    #[test]
    fn fine_differences_are_relative() {
        let peak = |smoothed_max| NoiseFigure {
            smoothed_max,
            ..NoiseFigure::default()
        };
        let a = FineFigures {
            impact_speed: Some(1.1),
            mean_force_after_impact: Some(90.0),
            peak_force: Some(300.0),
            probes: vec![("P1[Pa]".into(), peak(200.0))],
            window: 2e-3,
        };
        let b = FineFigures {
            impact_speed: Some(1.0),
            mean_force_after_impact: Some(100.0),
            peak_force: Some(400.0),
            probes: vec![("P1[Pa]".into(), peak(100.0))],
            window: 2e-3,
        };
        let d = a.differences(&b);
        let names: Vec<&str> = d.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(
            names,
            ["impact_speed", "mean_force", "peak_force", "peak_P1"]
        );
        assert!((d[0].1 - 0.1).abs() < 1e-12 && (d[1].1 + 0.1).abs() < 1e-12);
        assert!((d[2].1 + 0.25).abs() < 1e-12);
        assert!((d[3].1 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_coarse_run_is_compared_with_the_reference_smoothed_alike() {
        // The reference: samples every 1 ms, a spike of 10 on 0, smoothed
        // over the case's 2 ms. The coarse run: samples every 4 ms, so
        // smoothed over 8 ms.
        let times: Vec<f64> = (0..=40).map(|k| k as f64 * 1e-3).collect();
        let values: Vec<f64> = (0..=40).map(|k| if k == 20 { 10.0 } else { 0.0 }).collect();
        let rows = times
            .iter()
            .zip(&values)
            .map(|(&t, &v)| vec![t, v])
            .collect();
        let reference = FineReference::new(history(&["t[s]", "P1[Pa]"], rows), None, None, 2e-3);
        assert!((reference.figures().window - 2e-3).abs() < 1e-15);
        let coarse_rows = (0..=10)
            .map(|k| vec![k as f64 * 4e-3, if k == 5 { 3.0 } else { 0.0 }])
            .collect();
        let coarse =
            FineFigures::from_record(&history(&["t[s]", "P1[Pa]"], coarse_rows), None, None, 2e-3);
        assert!((coarse.window - 8e-3).abs() < 1e-15);
        // The reference's peak is taken again over 8 ms: lower than its own.
        let own = reference.figures().probes[0].1.smoothed_max;
        let alike = reference.figures_at(coarse.window).probes[0].1.smoothed_max;
        assert_eq!(alike, noise_figure(&times, &values, 8e-3).smoothed_max);
        assert!(alike < 0.5 * own, "{alike} against {own}");
        let d = reference.differences(&coarse);
        let peak = d.iter().find(|x| x.0 == "peak_P1").expect("P1").1;
        assert_eq!(peak, coarse.probes[0].1.smoothed_max / alike - 1.0);
        // A narrower window than the reference's own leaves it as it is.
        assert_eq!(reference.figures_at(1e-3), *reference.figures());
    }

    #[test]
    fn wagners_composite_peaks_near_cp_max_and_joins_the_outer_solution() {
        let (beta, v, rho, t) = (30f64.to_radians(), 1.0, 1000.0, 0.02);
        let q = 0.5 * rho * v * v;
        let c_dot = wagner_width_slope(v, beta);
        let c = c_dot * t;
        let delta = v * t * beta.tan() / 4.0;
        for k in [WAGNER_ROOT_AT_C, -1.0] {
            let p = |x: f64| wagner_composite_pressure(beta, v, rho, x, t, k);
            // The jet root's own peak is Wagner's Cp_max; the outer
            // solution's remainder just inside c adds 1.4 % (k = 5) to
            // 4.4 % (k = -1) at 30°.
            let peak = (0..=4000)
                .map(|i| p(c * (0.8 + 0.4 * i as f64 / 4000.0)))
                .fold(0.0, f64::max);
            let cp = peak / q / wagner_cp_theory(beta);
            assert!((1.0..1.05).contains(&cp), "k {k}: peak {cp:.4} of Cp_max");
            if k == WAGNER_ROOT_AT_C {
                assert!((p(c) / q / wagner_cp_theory(beta) - 1.0).abs() < 1e-9);
            }
            // At the keel, the outer solution's Cp = 2 ċ/V within 5 %
            // (δ/c = 0.053 at 30° is not small).
            let keel = p(0.0) / q / (2.0 * c_dot / v);
            assert!((0.95..1.0).contains(&keel), "k {k}: keel {keel:.3}");
            // On the jet, beyond the root, it falls towards 0.
            assert!(p(c + 30.0 * delta) < 0.05 * peak);
        }
    }

    /// Wagner with a speed that changes: at constant speed it is the
    /// constant-speed solution; a rate `V̇` adds the added mass's
    /// `ρ V̇ √(c² − x²)` inside the wetted width (nothing on the jet) and
    /// `ρ π c² V̇ / 2` to the force, whose other part is the outer
    /// pressure's integral `ρ π c ċ V`.
    #[test]
    fn wagner_with_a_changing_speed_adds_the_added_mass_term() {
        let (beta, rho) = (45f64.to_radians(), 1000.0);
        let steady = Entry::constant(1.2, 0.03);
        let wagner = wagner_force_theory(beta) * rho * 1.2f64.powi(3) * 0.03;
        assert!((wagner_entry_force(beta, steady, rho) / wagner - 1.0).abs() < 1e-12);
        let x = 0.02;
        assert!(
            (wagner_entry_pressure(beta, steady, rho, x, WAGNER_ROOT_AT_C)
                / wagner_composite_pressure(beta, 1.2, rho, x, 0.03, WAGNER_ROOT_AT_C)
                - 1.0)
                .abs()
                < 1e-12
        );
        let speeding = Entry {
            acceleration: 5.0,
            ..steady
        };
        let (c, _) = steady.wetted(beta);
        for x in [0.0, 0.3 * c, 0.9 * c] {
            let added = wagner_entry_pressure(beta, speeding, rho, x, WAGNER_ROOT_AT_C)
                - wagner_entry_pressure(beta, steady, rho, x, WAGNER_ROOT_AT_C);
            let expected = rho * 5.0 * (c * c - x * x).sqrt();
            assert!(
                (added / expected - 1.0).abs() < 1e-9,
                "x {x}: {added} against {expected}"
            );
        }
        let on_the_jet = 1.01 * c;
        assert_eq!(
            wagner_entry_pressure(beta, speeding, rho, on_the_jet, WAGNER_ROOT_AT_C),
            wagner_entry_pressure(beta, steady, rho, on_the_jet, WAGNER_ROOT_AT_C)
        );
        let force_added =
            wagner_entry_force(beta, speeding, rho) - wagner_entry_force(beta, steady, rho);
        assert!((force_added / (rho * PI * c * c * 5.0 / 2.0) - 1.0).abs() < 1e-12);
        // Not in the water yet: nothing.
        let dry = Entry {
            penetration: 0.0,
            ..steady
        };
        assert_eq!(
            wagner_entry_pressure(beta, dry, rho, 0.0, WAGNER_ROOT_AT_C),
            0.0
        );
        assert_eq!(wagner_entry_force(beta, dry, rho), 0.0);
    }

    /// A free fall's Wagner curves follow its own record: from contact,
    /// each probe's peaking near the face's largest Wagner pressure at the
    /// speed of the moment,
    /// the force beginning as Wagner's constant-speed force at the impact's
    /// speed; read in two parts or at once, the same; nothing for a
    /// constant-speed entry (its curves come once per run) or a fixed body.
    #[test]
    fn a_free_falls_wagner_curves_follow_its_record() {
        let run_of = |text: &str, sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            let case = CaseFile::parse(text, "case", &sets).expect("valid");
            crate::run::Run::new(case, "case").expect("builds")
        };
        let mut run = run_of(
            include_str!("../cases/wedge45_drop.toml"),
            &["solver.l0=0.02", "case.end_time=0.25"],
        );
        let (l0, level) = (run.sim().l0(), run.water_level());
        let mut grown = FallingTheory::default();
        while run.sim().time() < 0.25 - 1e-9 {
            run.step().expect("steps");
            if run.history().rows.len().is_multiple_of(40) {
                grown.update(0, run.case(), run.history(), (l0, level));
            }
        }
        grown.update(0, run.case(), run.history(), (l0, level));
        let mut at_once = FallingTheory::default();
        at_once.update(0, run.case(), run.history(), (l0, level));
        assert_eq!(grown.probes, at_once.probes);
        assert_eq!(grown.force, at_once.force);
        assert_eq!(at_once.probes.len(), 5, "P1..P5");
        let h = run.history();
        let v = h.column("wedge_v").expect("speed");
        let speed_at = |t: f64| {
            -h.rows
                .iter()
                .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
                .expect("rows")[v]
        };
        // At 45° the face's largest Wagner pressure is the keel's π cot β
        // (3.14), not the root's (π/2 cot β)² (2.47).
        let largest =
            wagner_keel_cp_theory(45f64.to_radians()).max(wagner_cp_theory(45f64.to_radians()));
        for (k, (column, points)) in at_once.probes.iter().enumerate() {
            assert_eq!(h.columns[*column], format!("P{}[Pa]", k + 1));
            let peak = points
                .iter()
                .copied()
                .fold([0.0, 0.0], |m, p| if p[1] > m[1] { p } else { m });
            let cp = peak[1] / (500.0 * speed_at(peak[0]).powi(2)) / largest;
            assert!(
                (0.7..1.15).contains(&cp),
                "P{}: peak {cp:.2} of Wagner's largest face Cp",
                k + 1
            );
        }
        // Early on the speed has hardly changed: Wagner's constant-speed force.
        let impact = run.impact_velocity().expect("impact");
        let contact = at_once.force[0][0];
        let early = at_once
            .force
            .iter()
            .find(|p| p[0] > contact + 0.005)
            .expect("points");
        let constant = wagner_force_theory(45f64.to_radians())
            * 1000.0
            * impact.powi(3)
            * (early[0] - contact);
        assert!(
            (early[1] / constant - 1.0).abs() < 0.25,
            "{} against {constant}",
            early[1]
        );
        let mut constant_speed = FallingTheory::default();
        let wedge30 = run_of(
            include_str!("../cases/wedge30_constant_velocity.toml"),
            &["solver.l0=0.01"],
        );
        constant_speed.update(0, wedge30.case(), wedge30.history(), (0.01, 0.3));
        assert!(constant_speed.probes.is_empty() && constant_speed.force.is_empty());
    }

    /// The face probes' noise figure, applied to Wagner's own pressure:
    /// what it reads for a signal with no noise in it. The probe's
    /// `(1 - r/r_e)²` average over body particles `l0` apart along the face
    /// (r_e = 2.1 l0) and the summary's 2 ms window, at the 30° case's
    /// probes (0.02 to 0.10 m along the face), to 45 ms after contact.
    #[test]
    fn wagners_own_pressure_reads_as_quiet_through_a_face_probe() {
        let (beta, v, rho) = (30f64.to_radians(), 1.0, 1000.0);
        let q = 0.5 * rho * v * v;
        let cp_max = wagner_cp_theory(beta);
        for l0 in [0.005, 0.0025] {
            for k in [WAGNER_ROOT_AT_C, -1.0] {
                let radius = 2.1 * l0;
                let dt = 2.5e-4;
                let times: Vec<f64> = (0..=180).map(|i| i as f64 * dt).collect();
                for s in [0.02, 0.04, 0.06, 0.08, 0.10] {
                    let values: Vec<f64> = times
                        .iter()
                        .map(|&t| wagner_probe_reading(beta, v, rho, l0, radius, s, t, k))
                        .collect();
                    let f = noise_figure(&times, &values, 2e-3);
                    let (noise, peak) = (f.noise / q, f.smoothed_max / q / cp_max);
                    println!(
                        "l0 {l0}, k {k}, probe at {s} m: noise {noise:.3} q, smoothed peak {peak:.3} of Cp_max"
                    );
                    assert!(
                        noise < 0.2,
                        "l0 {l0}, k {k}, probe at {s} m: noise {noise:.3} q"
                    );
                    assert!(
                        (peak - 1.0).abs() < 0.15,
                        "l0 {l0}, k {k}, probe at {s} m: smoothed peak {peak:.3} of Cp_max"
                    );
                }
            }
        }
    }
}
