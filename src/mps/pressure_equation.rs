//! Assembly of the pressure Poisson equation (the paper's step 4) over the
//! particle slices: which particles are unknowns, the matrix of the chosen
//! Laplacian model, the chosen source term, and the compressibility term.
//!
//! The equation of an interior particle `i` is written with the matrix
//! positive definite:
//! `Σ_j a_ij (P_i - P_j) + P_i/(c² Δt²) = -b_i`, where `<∇²P>_i = b_i` and
//! `a_ij` is the Laplacian's coefficient ([`LaplacianModel`]); free-surface
//! neighbours enter with `P_j = 0` (their `a_ij` stays on the diagonal:
//! Dirichlet), and particles outside the equation (dummies, cut-off
//! groups) do not enter at all. With [`SurfaceCondition::Soft`] the
//! free-surface particles are unknowns too, each with an air term
//! ([`SurfaceAir`]) on its diagonal.

use glam::DVec2;
use rayon::prelude::*;

use super::kernel::KernelConstants;
use super::kernel::weight;
use super::neighbours::NeighbourList;
use super::operators::{
    HigherOrderCoefficient, Reach, Segments, StandardCoefficient, density_rate_and_divergence,
    higher_order_laplacian_coefficient, pair_mean, standard_laplacian_coefficient,
};
use super::particles::{ParticleKind, PressureCondition};
use super::ppe::{BlockOrder, SparseSymmetric};
use super::settings::{LaplacianModel, PressureSource, SolverSettings, SurfaceCondition};

/// Marks a particle that is not an unknown.
pub const NOT_UNKNOWN: u32 = u32::MAX;

/// What the assembly reads: the particles at the predicted state `r*`,
/// `u*` and their neighbours.
#[derive(Clone, Copy)]
pub struct EquationInput<'a> {
    /// Positions `r*`, m.
    pub positions: &'a [DVec2],
    /// Velocities `u*`, m/s.
    pub velocities: &'a [DVec2],
    /// Particle kinds.
    pub kinds: &'a [ParticleKind],
    /// Boundary conditions of this solve.
    pub conditions: &'a [PressureCondition],
    /// Number density `n*` at the number-density radius.
    pub number_density: &'a [f64],
    /// The warm start, Pa: the last solves' own pressures (extrapolated
    /// by the simulation).
    pub solved_pressure: &'a [f64],
    /// The equation of state's pressures after the last step (`P^n`,
    /// clamped where the settings clamp), Pa: the compressibility term's
    /// memory for the rate-form sources. Without an acoustic damping time
    /// they are the pressures the last step moved the particles with.
    pub previous_pressure: &'a [f64],
    /// Neighbours at the largest radius.
    pub neighbours: &'a NeighbourList,
    /// The body's surface particles as segments, or none
    /// ([`Segments`]): the source's pairs and the Laplacian's coefficients.
    pub segments: Segments<'a>,
    /// Particle indices in the neighbour grid's cell order.
    pub cell_order: &'a [u32],
    /// `n0`, `λ` and radii.
    pub constants: &'a KernelConstants,
    /// The schemes and their coefficients.
    pub settings: &'a SolverSettings,
    /// Fluid density ρ, kg/m³.
    pub density: f64,
    /// Time step Δt, s.
    pub dt: f64,
}

/// The assembled equation and its work space.
#[derive(Clone, Debug, Default)]
pub struct PressureEquation {
    /// The matrix, rows in the preconditioner's block order.
    pub matrix: SparseSymmetric,
    /// Right-hand side `-b_i`, Pa/m².
    pub rhs: Vec<f64>,
    /// Solution, Pa: the warm start on return from [`assemble`].
    pub solution: Vec<f64>,
    /// Unknown (row) of each particle, [`NOT_UNKNOWN`] for the others.
    pub unknown_of: Vec<u32>,
    /// The unknowns' order for the parallel preconditioner.
    pub order: BlockOrder,
}

/// The air term of [`SurfaceCondition::Soft`]: the diagonal coefficient
/// (m⁻²) a free-surface particle gets for the neighbours it lacks, taken as
/// air at `P = 0`.
///
/// `A_i = A_top (β - f_i)/(β - f_top)` for `f_i = n*_i/n0 < β` (β the
/// particle kind's threshold), 0 above: it vanishes at the threshold, so a
/// particle's row changes continuously as it crosses it. Both constants
/// come from the lattice, for a particle in the top row of still water
/// (every neighbour in its own row or below): `f_top` is its fill, and
/// `A_top = 2 Σ_j a_ij |y_ij|/l0` is the coefficient with which its row,
/// `Σ_j a_ij (P_i - P_j) + A_top P_i = 0`, gives it the hydrostatic
/// pressure `ρ g l0/2` of a surface half a spacing above it. Nothing is
/// tuned: `A_top` = 1.91/l0² and `f_top` = 0.676 at `r_e` = 2.1 l0 with the
/// standard Laplacian.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceAir {
    /// `A_top`, m⁻².
    pub top_coefficient: f64,
    /// `f_top`, the top-row particle's `n/n0` at the number-density radius.
    pub top_fill: f64,
}

impl SurfaceAir {
    /// The constants for spacing `l0` (m), radii and Laplacian model.
    pub fn new(model: LaplacianModel, constants: &KernelConstants, l0: f64) -> Self {
        let reach = (constants.max_radius() / l0).ceil() as i64 + 1;
        let mut fill = 0.0;
        let mut coefficient = 0.0;
        for i in -reach..=reach {
            for j in -reach..=0 {
                if i == 0 && j == 0 {
                    continue;
                }
                let r = l0 * ((i * i + j * j) as f64).sqrt();
                fill += weight(r, constants.number_density.radius);
                if r < constants.laplacian.radius {
                    coefficient += 2.0 * laplacian_coefficient(model, r, constants) * (-j) as f64;
                }
            }
        }
        Self {
            top_coefficient: coefficient,
            top_fill: fill / constants.number_density.n0,
        }
    }

    /// `A_i` for a particle of fill `n*_i/n0` under threshold β, m⁻².
    pub fn coefficient(&self, threshold: f64, fill: f64) -> f64 {
        if fill >= threshold {
            0.0
        } else if threshold > self.top_fill {
            self.top_coefficient * (threshold - fill) / (threshold - self.top_fill)
        } else {
            // A threshold at or under the top row's fill: the top row is
            // interior, and whatever falls under it is more exposed still.
            self.top_coefficient
        }
    }
}

/// Laplacian coefficient `a_ij` of a pair at distance `distance` (m), m⁻².
#[inline]
pub fn laplacian_coefficient(model: LaplacianModel, distance: f64, c: &KernelConstants) -> f64 {
    match model {
        LaplacianModel::Standard => standard_laplacian_coefficient(distance, &c.laplacian),
        LaplacianModel::HigherOrder => higher_order_laplacian_coefficient(distance, &c.laplacian),
    }
}

/// The segment's mean of `a_ij` (out of line: few pairs take it, and the
/// point pairs' loop stays tight).
#[inline(never)]
fn segment_coefficient(r_ij: DVec2, a: DVec2, radius: f64, point: impl Fn(f64) -> f64) -> f64 {
    pair_mean(r_ij, Some(a), radius, |r| [point(r.length())])[0]
}

/// The source `b_i` of `<∇²P>_i = b_i` for particle `i` (Pa/m²), by the
/// settings' [`PressureSource`]; neighbours of every kind count (walls and
/// dummies at rest, bodies with their velocity).
pub fn source_term(i: usize, input: &EquationInput) -> f64 {
    let s = input.settings;
    let c = &input.constants.number_density;
    let rho = input.density;
    let dt = input.dt;
    let mut deviation = (input.number_density[i] - c.n0) / c.n0;
    if s.surface_condition == SurfaceCondition::Soft
        && input.conditions[i] != PressureCondition::Interior
    {
        // A surface particle's deficit is missing neighbours, not expansion.
        deviation = deviation.max(0.0);
    }
    let rates = || {
        density_rate_and_divergence(
            i,
            input.positions,
            input.velocities,
            input.neighbours,
            c,
            input.segments,
            |_| true,
        )
    };
    match s.pressure_source {
        // Eq. 12: `b = -r (ρ/Δt²) (n* - n0)/n0`.
        PressureSource::Density => -s.source_relaxation * rho / (dt * dt) * deviation,
        // Khayyer & Gotoh (2009): `b = -(ρ/(n0 Δt)) Dn*/Dt`; with ECS
        // (Khayyer & Gotoh 2011) the error-compensating part
        // `-(ρ/Δt) [|(n*-n0)/n0| (1/n0) Dn*/Dt + |(Δt/n0) Dn*/Dt| (1/Δt) (n*-n0)/n0]`,
        // which pulls a compressed (expanded) neighbourhood back towards
        // `n0` in proportion to both its deviation and its rate.
        PressureSource::HigherOrder => {
            let (rate, _) = rates();
            let mut b = -rho / (c.n0 * dt) * rate;
            if s.error_compensation {
                let relative_rate = rate / c.n0;
                b -= rho / dt
                    * (deviation.abs() * relative_rate
                        + (dt * relative_rate).abs() / dt * deviation);
            }
            b
        }
        // Tanaka & Masunaga (2010): `b = (1-γ) (ρ/Δt) ∇·u* - γ (ρ/Δt²) (n*-n0)/n0`.
        PressureSource::Mixed => {
            let (_, divergence) = rates();
            let gamma = s.mixed_source_weight;
            (1.0 - gamma) * rho / dt * divergence - gamma * rho / (dt * dt) * deviation
        }
    }
}

/// The compressibility term of an artificial sound speed `c`, as
/// `(s, m)`: `s P_i` on the diagonal and `m P_i^n` on the right-hand
/// side, with `k = 1/(c² Δt²)`.
///
/// Each source gets the form its own continuity statement implies.
/// - The density source states `n^{n+1} = n0`; made compressible, the
///   target becomes `n0 (1 + P/(ρc²))` (the equation of state
///   `ρ - ρ0 = P/c²`), so with the relaxation `r` the term is
///   `r k P_i` with no memory: `s = r k`, `m = 0`.
/// - The velocity-divergence (and higher-order `Dn/Dt`) source states
///   `∇·u^{n+1} = 0`; made compressible it is
///   `(P^{n+1} - P^n)/(ρc²Δt) = -∇·u^{n+1}`, whose discrete form adds
///   `k (P_i - P_i^n)`: `s = k`, `m = k`. Without `P^n` the term would pull
///   the pressure towards 0 every step instead of towards its last value.
/// - The mixed source weighs the two by `1-γ` and `γ`.
///
/// With an acoustic damping time `T_d > Δt` (rate-form sources only), the
/// step adds a bulk viscosity `μ_b = ρc²τ`, `τ = T_d - Δt`
/// ([`bulk_viscosity_time`]). The pressure the step solves for and moves
/// the particles with is then `Π = P + μ_b D`, `D = -∇·u^{n+1}`, the sum of
/// the equation of state's pressure `P` and the bulk-viscous stress; `P`
/// itself still grows by `ρc²Δt D`, so `P^{n+1} = (τ P^n + Δt Π)/(Δt + τ)`
/// ([`equation_of_state_pressure`]). Put into the rate form,
/// `-∇·u^{n+1} = (Π - P^n)/(ρc²(Δt + τ))`: `k` becomes
/// `k' = 1/(c² Δt (Δt + τ))`, with the memory `P^n` the equation of
/// state's. The mixed source's density part aims at `n0 (1 + P^{n+1}/(ρc²))`,
/// which adds `γ k P^{n+1} = γ k' (Π + (τ/Δt) P^n)`. So `s = k'` for both
/// forms, `m = k'` for the higher-order source and
/// `m = k' ((1-γ) - γ τ/Δt)` for the mixed one. At `τ = 0` these are the
/// forms above, to the bit.
///
/// `c = 0` is incompressible.
pub fn compressibility(settings: &SolverSettings, dt: f64) -> (f64, f64) {
    if settings.sound_speed <= 0.0 {
        return (0.0, 0.0);
    }
    let tau = bulk_viscosity_time(settings, dt);
    // The undamped form as it always was, so that τ = 0 keeps its bits.
    let k = if tau > 0.0 {
        1.0 / (settings.sound_speed.powi(2) * dt * (dt + tau))
    } else {
        1.0 / (settings.sound_speed * dt).powi(2)
    };
    match settings.pressure_source {
        PressureSource::Density => (settings.source_relaxation * k, 0.0),
        PressureSource::HigherOrder => (k, k),
        PressureSource::Mixed => {
            // At τ = 0 the memory is `(1-γ) k` exactly.
            let gamma = settings.mixed_source_weight;
            (k, k * ((1.0 - gamma) - gamma * tau / dt))
        }
    }
}

/// `τ = T_d - Δt` of the acoustic damping's bulk viscosity `ρc²τ`, s
/// (see [`compressibility`]): 0 without a damping time, at or above it,
/// without a sound speed, and for the density source, which has no rate
/// form to damp (the case refuses that combination).
pub fn bulk_viscosity_time(settings: &SolverSettings, dt: f64) -> f64 {
    if !super::acoustic_damping_can_act(settings.pressure_source, settings.sound_speed) {
        return 0.0;
    }
    (settings.acoustic_damping_time - dt).max(0.0)
}

/// The equation of state's pressure after a step that solved for `total`
/// (`Π`, the pressure the particles moved with) from `last` (`P^n`):
/// `(τ P^n + Δt Π)/(Δt + τ)`, which is `total` itself when `τ = 0` (see
/// [`compressibility`]).
pub fn equation_of_state_pressure(last: f64, total: f64, dt: f64, tau: f64) -> f64 {
    if tau > 0.0 {
        (tau * last + dt * total) / (dt + tau)
    } else {
        total
    }
}

/// Numbers the unknowns (interior particles, and with
/// [`SurfaceCondition::Soft`] free-surface ones too, in cell order, then put in
/// the preconditioner's block order for at most `max_blocks` blocks) and
/// assembles the matrix, the right-hand side and the warm start.
pub fn assemble(input: &EquationInput, max_blocks: usize, eq: &mut PressureEquation) {
    let n = input.positions.len();
    let conditions = input.conditions;
    let positions = input.positions;
    let list = input.neighbours;
    let model = input.settings.laplacian;
    let constants = input.constants;
    eq.unknown_of.clear();
    eq.unknown_of.resize(n, NOT_UNKNOWN);
    // Unknowns first numbered in the grid's cell order, the order of every
    // neighbour row (so each row's columns come out ascending, and the
    // preconditioner's blocks are spatial slabs), then put in the
    // preconditioner's block order, in which the matrix is assembled.
    let air = (input.settings.surface_condition == SurfaceCondition::Soft)
        .then(|| SurfaceAir::new(model, constants, input.settings.l0));
    let is_unknown = |c: PressureCondition| {
        c == PressureCondition::Interior || (air.is_some() && c == PressureCondition::FreeSurface)
    };
    let mut rows = 0u32;
    for &i in input.cell_order {
        if is_unknown(conditions[i as usize]) {
            eq.unknown_of[i as usize] = rows;
            rows += 1;
        }
    }
    let rows = rows as usize;
    let (diagonal_shift, memory) = compressibility(input.settings, input.dt);
    let cell_rows: Vec<u32> = input
        .cell_order
        .iter()
        .copied()
        .filter(|&i| eq.unknown_of[i as usize] != NOT_UNKNOWN)
        .collect();

    // Entries per row: its unknown neighbours at `0 < r < r_e` plus the
    // diagonal, and its last column in cell order. The fill applies exactly
    // this test (no square root), and keeps an entry whose coefficient
    // rounds to 0 at `r` within an ulp of `r_e`: a row counted longer than
    // it is filled would leave column-0 entries behind.
    let radius = constants.laplacian.radius;
    let radius2 = radius * radius;
    let segments = input.segments;
    let active = segments.is_active();
    let reach = |i: usize, j: usize, r2: f64| {
        if r2 <= 0.0 {
            Reach::Beyond
        } else if !active {
            if r2 < radius2 {
                Reach::Point
            } else {
                Reach::Beyond
            }
        } else {
            segments.reach(i, j, r2, radius)
        }
    };
    let (counts, last_column): (Vec<usize>, Vec<u32>) = {
        let unknown_of = &eq.unknown_of;
        cell_rows
            .par_iter()
            .map(|&i| {
                let i = i as usize;
                let xi = positions[i];
                let mut count = 1;
                let mut last = unknown_of[i];
                for &j in list.of(i) {
                    let col = unknown_of[j as usize];
                    let r2 = (positions[j as usize] - xi).length_squared();
                    if col != NOT_UNKNOWN && reach(i, j as usize, r2) != Reach::Beyond {
                        count += 1;
                        last = last.max(col);
                    }
                }
                (count, last)
            })
            .unzip()
    };
    eq.order.compute(&last_column, max_blocks);
    let order = &eq.order;
    let new_of = order.new_of();
    eq.unknown_of
        .par_iter_mut()
        .with_min_len(super::CHEAP_MIN_LEN)
        .for_each(|u| {
            if *u != NOT_UNKNOWN {
                *u = new_of[*u as usize];
            }
        });
    let unknown_of = &eq.unknown_of;
    // Particle of each row, in block order.
    let row_particles: Vec<u32> = order
        .order()
        .iter()
        .map(|&old| cell_rows[old as usize])
        .collect();

    let m = &mut eq.matrix;
    m.row_offsets.clear();
    m.row_offsets.push(0);
    let mut total = 0;
    for &old in order.order() {
        total += counts[old as usize];
        m.row_offsets.push(total);
    }
    // The fill below writes every entry (each row holds exactly the
    // entries counted above), so last step's values may stay until then:
    // zeroing the arrays first was a serial pass over the whole matrix.
    m.columns.resize(total, 0);
    m.values.resize(total, 0.0);
    m.diagonal.resize(rows, 0);
    eq.rhs.resize(rows, 0.0);

    let mut row_slices: Vec<(&mut [u32], &mut [f64])> = Vec::with_capacity(rows);
    let mut cols_rest = m.columns.as_mut_slice();
    let mut vals_rest = m.values.as_mut_slice();
    for w in m.row_offsets.windows(2) {
        let (ch, ct) = cols_rest.split_at_mut(w[1] - w[0]);
        let (vh, vt) = vals_rest.split_at_mut(w[1] - w[0]);
        row_slices.push((ch, vh));
        cols_rest = ct;
        vals_rest = vt;
    }
    let fill = Fill {
        input,
        unknown_of,
        order,
        air: air.as_ref(),
        diagonal_shift,
        memory,
        reach: &reach,
    };
    // The model is chosen once, outside the pair loop: with the match
    // inside, the compiler evaluated both models' divisions for every pair.
    let rows = (
        row_slices,
        &mut m.diagonal[..],
        &mut eq.rhs[..],
        &row_particles[..],
    );
    match model {
        LaplacianModel::Standard => {
            let point = StandardCoefficient::new(&constants.laplacian);
            fill.rows(|d| point.at(d), rows);
        }
        LaplacianModel::HigherOrder => {
            let point = HigherOrderCoefficient::new(&constants.laplacian);
            fill.rows(|d| point.at(d), rows);
        }
    }
    // Convert each row's local diagonal position into a global one.
    for (r, d) in m.diagonal.iter_mut().enumerate() {
        *d += m.row_offsets[r];
    }
    // Warm start from the last solve's own solution: the clamped pressure
    // would put back the negative values it cut (24% more iterations while
    // a still tank settles).
    eq.solution.clear();
    eq.solution.extend(
        row_particles
            .iter()
            .map(|&i| input.solved_pressure[i as usize]),
    );
}

/// What the matrix fill writes, row by row: each row's columns and values,
/// its diagonal's position, its right-hand side, and the particle it is.
type FillRows<'a> = (
    Vec<(&'a mut [u32], &'a mut [f64])>,
    &'a mut [usize],
    &'a mut [f64],
    &'a [u32],
);

/// What the matrix fill reads besides the rows it writes ([`assemble`]).
struct Fill<'a, R> {
    input: &'a EquationInput<'a>,
    unknown_of: &'a [u32],
    order: &'a BlockOrder,
    air: Option<&'a SurfaceAir>,
    diagonal_shift: f64,
    memory: f64,
    /// Whether, and how, a pair at `r_ij` (squared distance given) enters.
    reach: &'a R,
}

impl<R: Fn(usize, usize, f64) -> Reach + Sync> Fill<'_, R> {
    /// Fills `rows` in parallel; `point(r)` is a point pair's `a_ij` at
    /// distance `r`.
    fn rows(&self, point: impl Fn(f64) -> f64 + Sync, rows: FillRows<'_>) {
        let (row_slices, diagonal, rhs, row_particles) = rows;
        let Self {
            input,
            unknown_of,
            order,
            air,
            diagonal_shift,
            memory,
            reach,
        } = *self;
        let (positions, kinds, conditions, list) = (
            input.positions,
            input.kinds,
            input.conditions,
            input.neighbours,
        );
        let constants = input.constants;
        // `a_ij` of a pair within reach (`r2` is `|r_ij|²`): the point
        // pair's, or its mean over the body segment ([`Segments`]); the
        // same from either row, so the matrix stays symmetric.
        let pair = |r: DVec2, r2: f64, how: Reach| match how {
            Reach::Segment(a) => segment_coefficient(r, a, constants.laplacian.radius, &point),
            _ => point(r2.sqrt()),
        };
        row_slices
            .into_par_iter()
            .zip(diagonal.par_iter_mut())
            .zip(rhs.par_iter_mut())
            .zip(row_particles.par_iter())
            .for_each(|((((cols, vals), diag_pos), b), &i)| {
                let i = i as usize;
                let row = unknown_of[i];
                let xi = positions[i];
                let mut diag = diagonal_shift;
                let mut k = 0;
                let mut diag_placed = false;
                let mut place = |col: u32, value: f64, k: &mut usize| {
                    if !diag_placed && col > row {
                        *diag_pos = *k;
                        cols[*k] = row;
                        *k += 1;
                        diag_placed = true;
                    }
                    cols[*k] = col;
                    vals[*k] = value;
                    *k += 1;
                };
                // Columns ascend in block order when the block-interior ones
                // (in cell order) come before the separator ones.
                let mut separators = false;
                for &j in list.of(i) {
                    let ju = j as usize;
                    if !kinds[ju].in_pressure_equation() {
                        continue;
                    }
                    let r = positions[ju] - xi;
                    let r2 = r.length_squared();
                    let a = match reach(i, ju, r2) {
                        Reach::Beyond => continue,
                        how => pair(r, r2, how),
                    };
                    diag += a;
                    let col = unknown_of[ju];
                    if col != NOT_UNKNOWN {
                        if order.is_separator(col) {
                            separators = true;
                        } else {
                            place(col, -a, &mut k);
                        }
                    }
                }
                if separators {
                    for &j in list.of(i) {
                        let col = unknown_of[j as usize];
                        if col == NOT_UNKNOWN || !order.is_separator(col) {
                            continue;
                        }
                        let r = positions[j as usize] - xi;
                        let r2 = r.length_squared();
                        let how = reach(i, j as usize, r2);
                        if how != Reach::Beyond {
                            place(col, -pair(r, r2, how), &mut k);
                        }
                    }
                }
                if let Some(air) = &air
                    && conditions[i] == PressureCondition::FreeSurface
                {
                    diag += air.coefficient(
                        input.settings.surface_threshold_for(kinds[i]),
                        input.number_density[i] / constants.number_density.n0,
                    );
                }
                if !diag_placed {
                    *diag_pos = k;
                    cols[k] = row;
                }
                vals[*diag_pos] = diag;
                *b = -source_term(i, input) + memory * input.previous_pressure[i];
            });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mps::neighbours::grid_and_list_for_test;
    use crate::mps::operators::laplacian_at;

    /// A 24×16 block of fluid on the lattice, its top row free surface.
    struct Block {
        positions: Vec<DVec2>,
        velocities: Vec<DVec2>,
        kinds: Vec<ParticleKind>,
        conditions: Vec<PressureCondition>,
        number_density: Vec<f64>,
        solved: Vec<f64>,
        list: NeighbourList,
        cell_order: Vec<u32>,
        constants: KernelConstants,
    }

    fn block(l0: f64) -> Block {
        let (nx, ny) = (24, 16);
        let positions: Vec<DVec2> = (0..ny)
            .flat_map(|j| (0..nx).map(move |i| DVec2::new(i as f64 * l0, j as f64 * l0)))
            .collect();
        let n = positions.len();
        let constants = KernelConstants::new(l0, 2.1 * l0, 4.0 * l0);
        let (grid, list) = grid_and_list_for_test(&positions, constants.max_radius());
        let conditions = positions
            .iter()
            .map(|p| {
                if p.y > (ny as f64 - 1.5) * l0 {
                    PressureCondition::FreeSurface
                } else {
                    PressureCondition::Interior
                }
            })
            .collect();
        // A gentle compression field: every source term is nonzero.
        let velocities = positions
            .iter()
            .map(|p| DVec2::new(-p.x, -p.y) * 0.1)
            .collect();
        Block {
            number_density: (0..n)
                .map(|k| constants.number_density.n0 * (1.0 + 1e-3 * (k % 7) as f64))
                .collect(),
            velocities,
            kinds: vec![ParticleKind::Fluid; n],
            conditions,
            solved: vec![0.0; n],
            cell_order: grid.sorted().to_vec(),
            positions,
            list,
            constants,
        }
    }

    fn input<'a>(b: &'a Block, settings: &'a SolverSettings) -> EquationInput<'a> {
        EquationInput {
            positions: &b.positions,
            velocities: &b.velocities,
            kinds: &b.kinds,
            conditions: &b.conditions,
            number_density: &b.number_density,
            solved_pressure: &b.solved,
            previous_pressure: &b.solved,
            neighbours: &b.list,
            segments: Segments::NONE,
            cell_order: &b.cell_order,
            constants: &b.constants,
            settings,
            density: 1000.0,
            dt: 1e-3,
        }
    }

    fn entry(m: &SparseSymmetric, row: usize, col: u32) -> Option<f64> {
        let range = m.row_offsets[row]..m.row_offsets[row + 1];
        m.columns[range.clone()]
            .iter()
            .position(|&c| c == col)
            .map(|k| m.values[range.start + k])
    }

    #[test]
    fn the_matrix_is_symmetric_with_ascending_columns_for_every_scheme() {
        let b = block(0.01);
        for laplacian in [LaplacianModel::Standard, LaplacianModel::HigherOrder] {
            for blocks in [1, 2, 3] {
                let settings = SolverSettings {
                    laplacian,
                    ..SolverSettings::default()
                };
                let mut eq = PressureEquation::default();
                assemble(&input(&b, &settings), blocks, &mut eq);
                let m = &eq.matrix;
                assert_eq!(m.rows(), 24 * 15);
                for r in 0..m.rows() {
                    let range = m.row_offsets[r]..m.row_offsets[r + 1];
                    let cols = &m.columns[range.clone()];
                    assert!(cols.windows(2).all(|w| w[0] < w[1]), "row {r}: {cols:?}");
                    assert_eq!(m.columns[m.diagonal[r]] as usize, r);
                    for (k, &c) in cols.iter().enumerate() {
                        let back = entry(m, c as usize, r as u32).expect("mirror entry");
                        assert_eq!(back, m.values[range.start + k], "{laplacian:?} ({r}, {c})");
                    }
                }
            }
        }
    }

    /// With the bottom row a body face seen as segments, the matrix stays
    /// symmetric to the bit, and the face's pairs take the segment means.
    #[test]
    fn body_segments_keep_the_matrix_symmetric() {
        let l0 = 0.01;
        let mut b = block(l0);
        let n = b.positions.len();
        let mut along = vec![DVec2::ZERO; n];
        let mut body = vec![false; n];
        for k in 0..24 {
            b.kinds[k] = ParticleKind::BodySurface;
            along[k] = DVec2::new(l0, 0.0);
            body[k] = true;
        }
        for laplacian in [LaplacianModel::Standard, LaplacianModel::HigherOrder] {
            let settings = SolverSettings {
                laplacian,
                ..SolverSettings::default()
            };
            let points = input(&b, &settings);
            let with = EquationInput {
                segments: Segments::new(&along, &body),
                ..input(&b, &settings)
            };
            let (mut eq, mut eq_points) =
                (PressureEquation::default(), PressureEquation::default());
            assemble(&with, 2, &mut eq);
            assemble(&points, 2, &mut eq_points);
            let m = &eq.matrix;
            for r in 0..m.rows() {
                let range = m.row_offsets[r]..m.row_offsets[r + 1];
                for (k, &c) in m.columns[range.clone()].iter().enumerate() {
                    let back = entry(m, c as usize, r as u32).expect("mirror entry");
                    assert_eq!(back, m.values[range.start + k], "{laplacian:?} ({r}, {c})");
                }
            }
            // A face particle and the fluid particle right above it (one
            // spacing): the segment's mean is not the point's value.
            let (face, above) = (eq.unknown_of[5] as usize, eq.unknown_of[24 + 5]);
            let seg = entry(m, face, above).expect("pair");
            let (face_p, above_p) = (
                eq_points.unknown_of[5] as usize,
                eq_points.unknown_of[24 + 5],
            );
            let point = entry(&eq_points.matrix, face_p, above_p).expect("pair");
            assert!(
                (seg / point - 1.0).abs() > 1e-3,
                "{laplacian:?}: {seg} against {point}"
            );
        }
    }

    /// A free-surface neighbour is a Dirichlet `P = 0`: no column, but its
    /// coefficient stays on the diagonal, so rows next to the surface are
    /// strictly diagonally dominant and interior rows sum to zero. For each
    /// Laplacian model: the fill picks the model's coefficient outside its
    /// pair loop, so each arm is checked against the shared per-pair one.
    #[test]
    fn surface_neighbours_stay_on_the_diagonal_only() {
        let b = block(0.01);
        for laplacian in [LaplacianModel::Standard, LaplacianModel::HigherOrder] {
            let settings = SolverSettings {
                sound_speed: 0.0,
                laplacian,
                ..SolverSettings::default()
            };
            let mut eq = PressureEquation::default();
            assemble(&input(&b, &settings), 1, &mut eq);
            let m = &eq.matrix;
            for (i, &u) in eq.unknown_of.iter().enumerate() {
                if b.conditions[i] != PressureCondition::Interior {
                    assert_eq!(u, NOT_UNKNOWN);
                    continue;
                }
                let u = u as usize;
                let range = m.row_offsets[u]..m.row_offsets[u + 1];
                let row_sum: f64 = m.values[range].iter().sum();
                let surface_weight: f64 = b
                    .list
                    .of(i)
                    .iter()
                    .filter(|&&j| b.conditions[j as usize] == PressureCondition::FreeSurface)
                    .map(|&j| {
                        let r = (b.positions[j as usize] - b.positions[i]).length();
                        laplacian_coefficient(laplacian, r, &b.constants)
                    })
                    .sum();
                assert!(
                    (row_sum - surface_weight).abs() <= 1e-9 * m.values[m.diagonal[u]],
                    "{laplacian:?}, particle {i}: row sum {row_sum}, surface neighbours {surface_weight}"
                );
            }
        }
    }

    /// `A P` equals `-<∇²P>` of the operators module for any pressure with
    /// the surface at zero.
    #[test]
    fn the_matrix_applies_the_operators_laplacian() {
        let b = block(0.01);
        let settings = SolverSettings {
            sound_speed: 0.0,
            ..SolverSettings::default()
        };
        let mut eq = PressureEquation::default();
        assemble(&input(&b, &settings), 2, &mut eq);
        let pressure: Vec<f64> = b
            .positions
            .iter()
            .zip(&b.conditions)
            .map(|(p, c)| {
                if *c == PressureCondition::Interior {
                    1000.0 + 3e4 * p.y + 5e4 * (p.x * 30.0).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let x: Vec<f64> = {
            let mut x = vec![0.0; eq.matrix.rows()];
            for (i, &u) in eq.unknown_of.iter().enumerate() {
                if u != NOT_UNKNOWN {
                    x[u as usize] = pressure[i];
                }
            }
            x
        };
        let mut y = vec![0.0; x.len()];
        eq.matrix.multiply(&x, &mut y);
        for (i, &u) in eq.unknown_of.iter().enumerate() {
            if u == NOT_UNKNOWN {
                continue;
            }
            let lap = laplacian_at(
                i,
                &b.positions,
                &pressure,
                &b.list,
                &b.constants.laplacian,
                |_| true,
            );
            let scale = y[u as usize].abs().max(lap.abs()).max(1.0);
            assert!(
                (y[u as usize] + lap).abs() < 1e-9 * scale,
                "particle {i}: A P = {}, Laplacian {lap}",
                y[u as usize]
            );
        }
    }

    #[test]
    fn sources_have_the_sign_of_compression() {
        // Uniform compression u = -0.1 (x, y): ∇·u = -0.2 1/s, so every
        // velocity source gives positive pressure (`-b > 0`) inside.
        let b = block(0.01);
        let interior = (0..b.positions.len())
            .find(|&i| {
                let p = b.positions[i] / 0.01;
                (p.x - 12.0).abs() < 0.1 && (p.y - 6.0).abs() < 0.1
            })
            .expect("an interior particle");
        for source in [PressureSource::HigherOrder, PressureSource::Mixed] {
            let settings = SolverSettings {
                pressure_source: source,
                error_compensation: false,
                mixed_source_weight: 0.0,
                ..SolverSettings::default()
            };
            let b_i = source_term(interior, &input(&b, &settings));
            // The divergence model is exact on the lattice: ∇·u = -0.2.
            // HS: `Dn/Dt = 0.1 Σ r_e/r = 0.1 (n0 + N)` (N = 12 neighbours),
            // so its source is `(n0 + N)/(2 n0)` = 1.42 times that.
            let nd = &b.constants.number_density;
            let expected = 1000.0 / 1e-3
                * -0.2
                * match source {
                    PressureSource::HigherOrder => {
                        (nd.n0 + nd.neighbour_count as f64) / (2.0 * nd.n0)
                    }
                    _ => 1.0,
                };
            assert!(
                (b_i / expected - 1.0).abs() < 1e-9,
                "{source:?}: b = {b_i}, expected {expected}"
            );
        }
    }

    /// The rate-form sources remember the last pressure: with the mixed
    /// source the right-hand side gains `(1-γ) P_i^n/(c²Δt²)` and the
    /// diagonal the full `1/(c²Δt²)`; the density source's equation of
    /// state has no memory.
    #[test]
    fn the_rate_form_remembers_the_last_pressure() {
        let b = block(0.01);
        let mixed = |c: f64| SolverSettings {
            pressure_source: PressureSource::Mixed,
            sound_speed: c,
            ..SolverSettings::default()
        };
        let previous: Vec<f64> = (0..b.positions.len()).map(|i| 100.0 + i as f64).collect();
        let (mut a, mut c) = (PressureEquation::default(), PressureEquation::default());
        assemble(&input(&b, &mixed(0.0)), 1, &mut a);
        let k = 1.0 / (20.0f64 * 1e-3).powi(2);
        let compressible = mixed(20.0);
        {
            let mut inp = input(&b, &compressible);
            inp.previous_pressure = &previous;
            assemble(&inp, 1, &mut c);
        }
        assert_eq!(compressibility(&mixed(20.0), 1e-3), (k, 0.99 * k));
        let mut rows = 0;
        for (i, &row) in c.unknown_of.iter().enumerate() {
            if row == NOT_UNKNOWN {
                continue;
            }
            let r = row as usize;
            let expected = a.rhs[r] + 0.99 * k * previous[i];
            assert!(
                (c.rhs[r] - expected).abs() <= 1e-9 * expected.abs(),
                "row {r}"
            );
            let d = c.matrix.diagonal[r];
            let expected = a.matrix.values[a.matrix.diagonal[r]] + k;
            assert!((c.matrix.values[d] - expected).abs() <= 1e-12 * expected);
            rows += 1;
        }
        assert!(rows > 100);
        // The density source: `r k` on the diagonal, nothing remembered.
        let density = SolverSettings {
            sound_speed: 20.0,
            ..SolverSettings::default()
        };
        assert_eq!(compressibility(&density, 1e-3), (0.2 * k, 0.0));
    }

    /// The acoustic damping: no change at or above the damping time (to
    /// the bit), `k' = 1/(c² Δt T_d)` below it, and the solved pressure's
    /// excess over the equation of state's is `ρc²τ` times the
    /// compression rate the equation of state sees, a bulk viscosity.
    #[test]
    fn the_acoustic_damping_is_a_bulk_viscosity() {
        let settings = |source, damping| SolverSettings {
            pressure_source: source,
            sound_speed: 20.0,
            acoustic_damping_time: damping,
            ..SolverSettings::default()
        };
        for source in [PressureSource::Mixed, PressureSource::HigherOrder] {
            for dt in [1e-3, 2e-3] {
                assert_eq!(
                    compressibility(&settings(source, 1e-3), dt),
                    compressibility(&settings(source, 0.0), dt),
                    "{source:?} at {dt} s"
                );
                assert_eq!(bulk_viscosity_time(&settings(source, 1e-3), dt), 0.0);
            }
        }
        let (dt, damping, c, gamma) = (1e-4, 1e-3, 20.0, 0.01);
        let tau = damping - dt;
        let k = 1.0 / (c * c * dt * damping);
        let (s, m) = compressibility(&settings(PressureSource::Mixed, damping), dt);
        assert!((s / k - 1.0).abs() < 1e-12, "{s} vs {k}");
        let expected = k * ((1.0 - gamma) - gamma * tau / dt);
        assert!((m / expected - 1.0).abs() < 1e-12, "{m} vs {expected}");
        let (s, m) = compressibility(&settings(PressureSource::HigherOrder, damping), dt);
        assert!((s / k - 1.0).abs() < 1e-12 && (m / k - 1.0).abs() < 1e-12);
        // The density source has no rate form: nothing is added.
        let density = settings(PressureSource::Density, damping);
        assert_eq!(bulk_viscosity_time(&density, dt), 0.0);
        assert_eq!(
            compressibility(&density, dt),
            compressibility(&settings(PressureSource::Density, 0.0), dt)
        );
        // Π - P^{n+1} = ρc²τ D with D = (P^{n+1} - P^n)/(ρc²Δt).
        let rho = 1000.0;
        let (last, total) = (1500.0, 4200.0);
        let state = equation_of_state_pressure(last, total, dt, tau);
        let rate = (state - last) / (rho * c * c * dt);
        let viscous = rho * c * c * tau * rate;
        assert!(((total - state) / viscous - 1.0).abs() < 1e-12);
        assert!(last < state && state < total);
        assert_eq!(equation_of_state_pressure(last, total, dt, 0.0), total);
    }

    /// The sound speed adds exactly `r/(c Δt)²` to every diagonal entry
    /// (the density source) and nothing elsewhere.
    #[test]
    fn the_sound_speed_shifts_the_diagonal_only() {
        let b = block(0.01);
        let incompressible = SolverSettings {
            sound_speed: 0.0,
            ..SolverSettings::default()
        };
        let compressible = SolverSettings {
            sound_speed: 20.0,
            ..SolverSettings::default()
        };
        let (mut a, mut c) = (PressureEquation::default(), PressureEquation::default());
        assemble(&input(&b, &incompressible), 1, &mut a);
        assemble(&input(&b, &compressible), 1, &mut c);
        // The density source: the relaxation r = 0.2 scales the term too.
        let shift = 0.2 / (20.0f64 * 1e-3).powi(2);
        assert_eq!(a.matrix.columns, c.matrix.columns);
        for (k, (x, y)) in a.matrix.values.iter().zip(&c.matrix.values).enumerate() {
            let expected = if a.matrix.diagonal.contains(&k) {
                x + shift
            } else {
                *x
            };
            assert!(
                (y - expected).abs() <= 1e-12 * expected.abs(),
                "entry {k}: {y} vs {expected}"
            );
        }
    }

    /// The air term's constants are the lattice sums for a top-row
    /// particle (hand sums at `r_e` = 2.1 l0, the standard Laplacian), and
    /// it vanishes at the threshold, so a row changes continuously there.
    #[test]
    fn the_air_term_is_the_top_rows_and_vanishes_at_the_threshold() {
        let l0 = 0.01;
        let constants = KernelConstants::new(l0, 2.1 * l0, 2.1 * l0);
        let air = SurfaceAir::new(LaplacianModel::Standard, &constants, l0);
        // Top row: 2 axis neighbours beside (r = 1), 1 below (1), 2
        // diagonals (√2), 1 at 2 below and 2 beside: w = 2.1/r - 1.
        let w = |r: f64| 2.1 / r - 1.0;
        let half = 2.0 * w(1.0) + w(1.0) + 2.0 * w(2f64.sqrt()) + w(2.0) + 2.0 * w(2.0);
        let n0 = constants.number_density.n0;
        assert!((air.top_fill - half / n0).abs() < 1e-12, "{}", air.top_fill);
        assert!((air.top_fill - 0.6758).abs() < 1e-4);
        // A_top = 2 Σ a |j|: one axis neighbour and two diagonals one row
        // down, one axis neighbour two rows down.
        let lambda = constants.laplacian.lambda / (l0 * l0);
        let a = |r: f64| 4.0 / (lambda * n0) * w(r) / (l0 * l0);
        let expected = 2.0 * (a(1.0) + 2.0 * a(2f64.sqrt()) + 2.0 * a(2.0));
        assert!((air.top_coefficient / expected - 1.0).abs() < 1e-12);
        assert!((air.top_coefficient * l0 * l0 - 1.9119).abs() < 1e-4);
        assert_eq!(air.coefficient(0.97, 0.97), 0.0);
        assert_eq!(air.coefficient(0.97, 1.2), 0.0);
        assert!(air.coefficient(0.97, 0.97 - 1e-9) < 1e-7 * air.top_coefficient);
        assert!((air.coefficient(0.97, air.top_fill) / air.top_coefficient - 1.0).abs() < 1e-12);
        assert!(air.coefficient(0.97, 0.3) > air.coefficient(0.97, 0.5));
        // A threshold under the top row's fill: anything under it is more
        // exposed than the top row.
        assert_eq!(air.coefficient(0.5, 0.4), air.top_coefficient);
    }

    /// With the soft condition every free-surface particle is an unknown,
    /// and still water's pressure, zero half a spacing above the top row,
    /// satisfies the top row's equations exactly: the air term is what a
    /// Dirichlet neighbour at the surface would contribute. The Dirichlet
    /// rows of the same block are unchanged.
    #[test]
    fn the_soft_surface_gives_the_top_row_its_hydrostatic_pressure() {
        let l0 = 0.01;
        let mut b = block(l0);
        crate::mps::operators::number_density(
            &b.positions,
            &b.list,
            b.constants.number_density.radius,
            Segments::NONE,
            |_| true,
            &mut b.number_density,
        );
        let soft = SolverSettings {
            surface_condition: SurfaceCondition::Soft,
            sound_speed: 0.0,
            ..SolverSettings::default()
        };
        let mut eq = PressureEquation::default();
        assemble(&input(&b, &soft), 2, &mut eq);
        assert_eq!(eq.matrix.rows(), 24 * 16);
        let surface = 15.5 * l0;
        let pressure: Vec<f64> = b
            .positions
            .iter()
            .map(|p| 9810.0 * (surface - p.y))
            .collect();
        let mut x = vec![0.0; eq.matrix.rows()];
        for (i, &u) in eq.unknown_of.iter().enumerate() {
            x[u as usize] = pressure[i];
        }
        let mut y = vec![0.0; x.len()];
        eq.matrix.multiply(&x, &mut y);
        // Top-row particles whose neighbourhood (4 l0 here) is complete
        // beside them.
        let mut checked = 0;
        for (i, p) in b.positions.iter().enumerate() {
            let (col, row) = ((p.x / l0).round(), (p.y / l0).round());
            if row != 15.0 || !(4.0..=19.0).contains(&col) {
                continue;
            }
            let u = eq.unknown_of[i] as usize;
            let diag = eq.matrix.values[eq.matrix.diagonal[u]];
            assert!(
                y[u].abs() < 1e-9 * diag * pressure[i],
                "particle {i}: A P = {} against {}",
                y[u],
                diag * pressure[i]
            );
            checked += 1;
        }
        assert_eq!(checked, 16);
        // The source ignores a surface particle's deficit.
        let top = (0..b.positions.len())
            .find(|&i| b.conditions[i] == PressureCondition::FreeSurface)
            .unwrap();
        assert!(b.number_density[top] < 0.7 * b.constants.number_density.n0);
        let still = Block {
            velocities: vec![DVec2::ZERO; b.positions.len()],
            ..b
        };
        assert_eq!(source_term(top, &input(&still, &soft)), 0.0);
        let dirichlet = SolverSettings {
            sound_speed: 0.0,
            ..SolverSettings::default()
        };
        assert!(source_term(top, &input(&still, &dirichlet)) > 0.0);
        let mut d = PressureEquation::default();
        assemble(&input(&still, &dirichlet), 2, &mut d);
        assert_eq!(d.matrix.rows(), 24 * 15);
    }
}
