//! The pressure Poisson equation: a sparse symmetric positive definite
//! matrix in CSR form and its incomplete-Cholesky preconditioned conjugate
//! gradient (ICCG) solve.

use rayon::prelude::*;

/// Rows per block in the deterministic parallel dot product: partial sums of
/// fixed blocks added in order, so the result is the same for any thread count.
const DOT_BLOCK: usize = 2048;

/// A square sparse symmetric matrix in CSR form with both triangles stored
/// and, in each row, columns ascending.
#[derive(Clone, Debug, Default)]
pub struct SparseSymmetric {
    /// Row offsets, length `n + 1`.
    pub row_offsets: Vec<usize>,
    /// Column of each stored entry.
    pub columns: Vec<u32>,
    /// Value of each stored entry.
    pub values: Vec<f64>,
    /// Position of the diagonal entry of each row in `columns`/`values`.
    pub diagonal: Vec<usize>,
}

impl SparseSymmetric {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.diagonal.len()
    }

    /// `y = A x`, rows in parallel.
    pub fn multiply(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().for_each(|(row, yr)| {
            let range = self.row_offsets[row]..self.row_offsets[row + 1];
            *yr = row_dot(&self.values[range.clone()], &self.columns[range], x, 0);
        });
    }
}

/// Settings of the ICCG solve (the paper's Table 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverLimits {
    /// Convergence: stop when `‖b - A x‖₂ ≤ tolerance · ‖b‖₂`.
    pub tolerance: f64,
    /// Iterations always done, even if converged earlier.
    pub min_iterations: usize,
    /// Iterations at most.
    pub max_iterations: usize,
}

/// The order of the unknowns that lets the preconditioner sweep in
/// parallel (see [`Iccg`]).
///
/// The rows, in their original (cell) order, are cut into `blocks`
/// contiguous ranges; a row that couples to a later range is a *separator*
/// row. The new order is each range without its separator rows, range by
/// range, then all separator rows, each group keeping the original order
/// (a one-level nested dissection). No two ranges then couple directly.
/// One block has no separator rows, and the order is the original one.
///
/// The separator rows are swept by one thread, and more cuts make more of
/// them (on the ~6000-particle tank: 3% of the rows for 2 blocks, 23% for
/// 8, 49% for 16), so the number of blocks is the one, up to the number
/// asked for, whose sweep is modelled cheapest: `(n - s)/b + s` rows for
/// `b` blocks and `s` separator rows.
#[derive(Clone, Debug, Default)]
pub struct BlockOrder {
    /// Original row of each new row.
    order: Vec<u32>,
    /// New row of each original row.
    new_of: Vec<u32>,
    /// First new row of each block; the last entry is the first separator row.
    starts: Vec<usize>,
}

impl BlockOrder {
    /// The order for at most `max_blocks` blocks (see above) of a matrix
    /// whose row `i` (original order) has its last column at
    /// `last_column[i]`.
    pub fn compute(&mut self, last_column: &[u32], max_blocks: usize) {
        let n = last_column.len();
        let max_blocks = max_blocks.clamp(1, n.max(1));
        let starts_for =
            |blocks: usize| -> Vec<usize> { (0..=blocks).map(|b| b * n / blocks).collect() };
        let separators_for = |starts: &[usize]| -> usize {
            starts
                .windows(2)
                .map(|w| {
                    last_column[w[0]..w[1]]
                        .iter()
                        .filter(|&&c| c as usize >= w[1])
                        .count()
                })
                .sum()
        };
        let mut blocks = 1;
        let mut best = n as f64;
        for b in 2..=max_blocks {
            let s = separators_for(&starts_for(b));
            let cost = (n - s) as f64 / b as f64 + s as f64;
            if cost < best {
                (blocks, best) = (b, cost);
            }
        }
        // One block has no separator rows (no column reaches n): the
        // original order.
        let old_starts = starts_for(blocks);
        let mut separators = Vec::new();
        self.order.clear();
        self.starts.clear();
        for w in old_starts.windows(2) {
            self.starts.push(self.order.len());
            for (row, &last) in (w[0]..w[1]).zip(&last_column[w[0]..w[1]]) {
                if last as usize >= w[1] {
                    separators.push(row as u32);
                } else {
                    self.order.push(row as u32);
                }
            }
        }
        self.starts.push(self.order.len());
        self.order.extend(separators);
        self.new_of.clear();
        self.new_of.resize(n, 0);
        for (new, &old) in self.order.iter().enumerate() {
            self.new_of[old as usize] = new as u32;
        }
    }

    /// First new row of each block, then the first separator row: what
    /// [`Iccg::solve`] takes.
    pub fn starts(&self) -> &[usize] {
        &self.starts
    }

    /// Original row of each new row.
    pub fn order(&self) -> &[u32] {
        &self.order
    }

    /// New row of each original row.
    pub fn new_of(&self) -> &[u32] {
        &self.new_of
    }

    /// Whether new row `row` is a separator row.
    pub fn is_separator(&self, row: u32) -> bool {
        row as usize >= *self.starts.last().unwrap_or(&0)
    }
}

/// What one solve did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    /// Conjugate-gradient iterations done.
    pub iterations: usize,
    /// Final relative residual `‖b - A x‖₂ / ‖b‖₂` (0 when `b = 0`).
    pub relative_residual: f64,
    /// Whether the tolerance was reached.
    pub converged: bool,
}

/// Reusable work vectors and the preconditioner of the ICCG solve.
///
/// The DIC factorisation is sequential by nature: each pivot needs the ones
/// before it. To sweep in parallel, the caller puts the unknowns in a
/// [`BlockOrder`]: blocks that never couple directly, then the separator
/// rows that join them (a one-level nested dissection). The blocks' parts of
/// the factorisation and of every sweep run in parallel, and the separators
/// (a band of a few rows per cut) follow sequentially. Unlike cutting the
/// factorisation at block boundaries (block Jacobi), no coupling is
/// dropped: the preconditioner stays a full DIC of the reordered matrix.
#[derive(Clone, Debug, Default)]
pub struct Iccg {
    /// Per row, where its upper entries in separator columns begin (the
    /// backward sweep's split between its own block and the separator rows).
    upper_split: Vec<usize>,
    /// First row of each parallel block; the last entry is the first
    /// separator row.
    block_starts: Vec<usize>,
    /// DIC pivots `d̃_i` (in the matrix's row order, as every vector below).
    pivot: Vec<f64>,
    /// `1 / d̃_i`.
    inverse_pivot: Vec<f64>,
    /// `√d̃_i`.
    sqrt_pivot: Vec<f64>,
    /// `a_ii - 2 d̃_i`, the diagonal left over in Eisenstat's splitting.
    diagonal_excess: Vec<f64>,
    /// Transformed unknowns `x̂`.
    transformed: Vec<f64>,
    /// Transformed residual `r̂`.
    residual: Vec<f64>,
    /// Search direction.
    direction: Vec<f64>,
    /// `Â p`.
    product: Vec<f64>,
    /// `Û⁻¹ D̃^½ p` inside the product.
    scratch: Vec<f64>,
    /// Transformed right-hand side `b̂`.
    rhs: Vec<f64>,
    /// Copies of `b` and `x`.
    b: Vec<f64>,
    x: Vec<f64>,
    /// MIC relaxation ω (0: plain DIC), see [`Iccg::set_relaxation`].
    relaxation: f64,
    /// Per row, the sum of its entries right of the diagonal (MIC only).
    upper_sum: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    let partial: Vec<f64> = a
        .par_chunks(DOT_BLOCK)
        .zip(b.par_chunks(DOT_BLOCK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// `Σ_k values[k] · x[columns[k] - shift]` with four interleaved partial
/// sums, so the additions do not form one serial dependency chain (the
/// triangular sweeps are otherwise bound by that chain's latency). The
/// order of the additions is fixed, so the result is deterministic.
#[inline(always)]
fn row_dot(values: &[f64], columns: &[u32], x: &[f64], shift: usize) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut vc = values.chunks_exact(4);
    let mut cc = columns.chunks_exact(4);
    for (v, c) in (&mut vc).zip(&mut cc) {
        for l in 0..4 {
            acc[l] += v[l] * x[c[l] as usize - shift];
        }
    }
    for (v, c) in vc.remainder().iter().zip(cc.remainder()) {
        acc[0] += v * x[*c as usize - shift];
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// [`row_dot`] without bounds checks on the gathers `x[columns[k] - shift]`:
/// the triangular sweeps spend most of the pressure solve in them, and the
/// checks cost about 7 % of the solve (docs/benchmarks.md).
///
/// # Safety
///
/// Every `columns[k]` must be at least `shift` and below `shift + x.len()`.
/// The sweeps rely on [`check_sweep_structure`], asserted once per
/// factorisation.
#[inline(always)]
unsafe fn row_dot_unchecked(values: &[f64], columns: &[u32], x: &[f64], shift: usize) -> f64 {
    debug_assert!(
        columns
            .iter()
            .all(|&c| (c as usize) >= shift && (c as usize) - shift < x.len())
    );
    let mut acc = [0.0f64; 4];
    let mut vc = values.chunks_exact(4);
    let mut cc = columns.chunks_exact(4);
    // SAFETY (both loops): the caller guarantees `shift <= c < shift + x.len()`.
    for (v, c) in (&mut vc).zip(&mut cc) {
        for l in 0..4 {
            acc[l] += v[l] * unsafe { *x.get_unchecked(c[l] as usize - shift) };
        }
    }
    for (v, c) in vc.remainder().iter().zip(cc.remainder()) {
        acc[0] += v * unsafe { *x.get_unchecked(*c as usize - shift) };
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Whether `a` has the structure the preconditioner's sweeps read without
/// bounds checks, for blocks starting at `block_starts` (the last start is
/// the first separator row): each row's columns strictly ascend, lie below
/// `n` and hold its diagonal at `a.diagonal`; a block row's lower columns
/// lie in its own block, and its upper columns in its block or among the
/// separator rows. One pass over the columns, once per factorisation.
fn check_sweep_structure(a: &SparseSymmetric, block_starts: &[usize]) -> bool {
    let n = a.rows();
    let separators = *block_starts.last().unwrap_or(&0);
    if a.row_offsets.len() != n + 1
        || a.row_offsets[n] > a.columns.len()
        || a.columns.len() != a.values.len()
        || separators > n
    {
        return false;
    }
    let blocks = block_starts.len().saturating_sub(1);
    (0..blocks.max(1)).into_par_iter().all(|b| {
        // Block `b`'s rows; the last task also takes the separator rows.
        let (first, end) = if blocks == 0 {
            (0, 0)
        } else {
            (block_starts[b], block_starts[b + 1])
        };
        let rows = if b + 1 >= blocks {
            first..n
        } else {
            first..end
        };
        // Folded with `&`, not short-circuited: the check runs before every
        // solve and fails only on a bug, and the branch-free loops take 0.6
        // of the short-circuiting ones' time (docs/benchmarks.md).
        rows.into_iter().fold(true, |ok, i| {
            let (start, stop, d) = (a.row_offsets[i], a.row_offsets[i + 1], a.diagonal[i]);
            if !(start <= d && d < stop && stop <= a.columns.len()) {
                return false;
            }
            let row = &a.columns[start..stop];
            let ascending = row
                .iter()
                .zip(&row[1..])
                .fold(true, |up, (&c, &next)| up & (c < next));
            let in_range = (row[row.len() - 1] as usize) < n;
            let block_ok = i >= separators
                || (row[0] as usize >= first
                    && row[d + 1 - start..].iter().fold(true, |inside, &c| {
                        inside & (((c as usize) < end) | ((c as usize) >= separators))
                    }));
            ok & (row[d - start] as usize == i) & ascending & in_range & block_ok
        })
    })
}

/// Splits `v` at the block starts into one mutable slice per block (from
/// `starts[0]` to the last start).
fn split_blocks<'a, T>(mut v: &'a mut [T], starts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(starts.len());
    for w in starts.windows(2) {
        let (head, tail) = v.split_at_mut(w[1] - w[0]);
        out.push(head);
        v = tail;
    }
    out
}

impl Iccg {
    /// Modified incomplete Cholesky: `ω` in `[0, 1)`. With 0 the
    /// factorisation is plain DIC (each pivot matches `A`'s diagonal);
    /// with `ω > 0` the pivots are
    /// `d̃_i = a_ii - Σ_{j<i} (a_ij / d̃_j) ((1 - ω) a_ij + ω Σ_{k>j} a_jk)`,
    /// so that `M`'s row sums are `A`'s when `ω = 1` (Gustafsson 1978; the
    /// relaxed form as in Van der Vorst's and OpenFOAM's smoothers). The
    /// off-diagonal factor entries stay `A`'s, so Eisenstat's form and the
    /// block order work unchanged. On a pressure matrix (negative
    /// off-diagonals) it lowers the pivots, and the iterations it takes
    /// fall with the grid's size more slowly than DIC's.
    pub fn set_relaxation(&mut self, omega: f64) {
        debug_assert!((0.0..1.0).contains(&omega), "MIC relaxation {omega}");
        self.relaxation = omega;
    }

    /// The DIC factorisation (the IC(0) variant whose off-diagonal factor
    /// entries equal those of `A`, as in OpenFOAM's DICPCG):
    /// `M = (D̃ + L) D̃⁻¹ (D̃ + U)` with `d̃_i = a_ii - Σ_{k<i} a_ik² / d̃_k`.
    /// Rows whose pivot would not be positive fall back to `d̃_i = a_ii`.
    fn factorise(&mut self, a: &SparseSymmetric, block_starts: &[usize]) {
        debug_assert!(
            block_starts.len() >= 2
                && block_starts[0] == 0
                && block_starts.windows(2).all(|w| w[0] <= w[1])
                && *block_starts.last().unwrap() <= a.rows(),
            "block starts {block_starts:?} for {} rows",
            a.rows()
        );
        // The sweeps read without bounds checks on the strength of this.
        assert!(
            check_sweep_structure(a, block_starts),
            "pressure matrix does not have the block structure its sweeps need"
        );
        self.block_starts.clear();
        self.block_starts.extend_from_slice(block_starts);
        self.compute_pivots(a);
    }

    /// Pivots of `m` (in sweep order): the blocks in parallel (their lower
    /// triangles stay inside them), then the separator rows in order.
    fn compute_pivots(&mut self, m: &SparseSymmetric) {
        let n = m.rows();
        let blocks = self.block_starts.len() - 1;
        // MIC: the fill that row j's elimination drops from row i,
        // `a_ij/d̃_j · Σ_{k>j, k≠i} a_jk`, goes back on the diagonal, times ω.
        let omega = self.relaxation;
        self.upper_sum.clear();
        if omega > 0.0 {
            self.upper_sum.resize(n, 0.0);
            self.upper_sum
                .par_iter_mut()
                .enumerate()
                .for_each(|(j, sum)| {
                    *sum = m.values[m.diagonal[j] + 1..m.row_offsets[j + 1]]
                        .iter()
                        .sum();
                });
        }
        let upper_sum = &self.upper_sum;
        let pivot_of = |i: usize, pivots: &[f64], shift: usize| {
            let mut d = m.values[m.diagonal[i]];
            for k in m.row_offsets[i]..m.diagonal[i] {
                let v = m.values[k];
                let j = m.columns[k] as usize;
                let dropped = if omega > 0.0 {
                    (1.0 - omega) * v + omega * upper_sum[j]
                } else {
                    v
                };
                d -= v * dropped / pivots[j - shift];
            }
            if d > 0.0 && d.is_finite() {
                d
            } else {
                m.values[m.diagonal[i]]
            }
        };
        self.pivot.clear();
        self.pivot.resize(n, 0.0);
        let starts = &self.block_starts;
        split_blocks(&mut self.pivot, starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, pb)| {
                let first = starts[b];
                for i in first..starts[b + 1] {
                    pb[i - first] = pivot_of(i, pb, first);
                }
            });
        for i in starts[blocks]..n {
            self.pivot[i] = pivot_of(i, &self.pivot, 0);
        }
        self.inverse_pivot.clear();
        self.inverse_pivot
            .extend(self.pivot.iter().map(|d| 1.0 / d));
        self.sqrt_pivot.clear();
        self.sqrt_pivot.extend(self.pivot.iter().map(|d| d.sqrt()));
        self.diagonal_excess.clear();
        self.diagonal_excess
            .extend((0..n).map(|i| m.values[m.diagonal[i]] - 2.0 * self.pivot[i]));
        let separators = starts[blocks];
        self.upper_split.clear();
        self.upper_split.resize(n, 0);
        self.upper_split
            .par_iter_mut()
            .enumerate()
            .for_each(|(i, split)| {
                let upper = m.diagonal[i] + 1..m.row_offsets[i + 1];
                *split =
                    upper.start + m.columns[upper].partition_point(|&c| (c as usize) < separators);
            });
    }

    /// Forward sweep over the rows `first..end` of one block, into `ob`
    /// (that block's part of `out`): their lower entries lie in the block.
    fn forward_block(
        &self,
        m: &SparseSymmetric,
        (first, end): (usize, usize),
        input: impl Fn(usize) -> f64,
        ob: &mut [f64],
    ) {
        for i in first..end {
            let r = m.row_offsets[i]..m.diagonal[i];
            // SAFETY: a block row's lower columns lie in `first..i`
            // (`check_sweep_structure`, asserted in `factorise`).
            let lower =
                unsafe { row_dot_unchecked(&m.values[r.clone()], &m.columns[r], ob, first) };
            let s = input(i) - lower;
            ob[i - first] = s * self.inverse_pivot[i];
        }
    }

    /// Forward sweep over the separator rows (from `head.len()` on), after
    /// the blocks: their lower entries are block rows (`head`, done) and
    /// earlier separator rows (`tail`).
    fn forward_separators(
        &self,
        m: &SparseSymmetric,
        input: impl Fn(usize) -> f64,
        head: &[f64],
        tail: &mut [f64],
    ) {
        let separators = head.len();
        for i in separators..m.rows() {
            let r = m.row_offsets[i]..m.diagonal[i];
            let split =
                r.start + m.columns[r.clone()].partition_point(|&c| (c as usize) < separators);
            // SAFETY: the columns ascend below `i`, so those before `split`
            // are block rows (`head`) and the rest lie in `separators..i`
            // (`check_sweep_structure`, asserted in `factorise`).
            let (blocks, earlier) = unsafe {
                (
                    row_dot_unchecked(
                        &m.values[r.start..split],
                        &m.columns[r.start..split],
                        head,
                        0,
                    ),
                    row_dot_unchecked(
                        &m.values[split..r.end],
                        &m.columns[split..r.end],
                        tail,
                        separators,
                    ),
                )
            };
            let s = input(i) - blocks - earlier;
            tail[i - separators] = s * self.inverse_pivot[i];
        }
    }

    /// Backward sweep over the separator rows (`separators..n`), before the
    /// blocks: their upper entries are later separator rows.
    fn backward_separators(
        &self,
        m: &SparseSymmetric,
        input: impl Fn(usize) -> f64,
        separators: usize,
        tail: &mut [f64],
    ) {
        for i in (separators..m.rows()).rev() {
            let r = m.diagonal[i] + 1..m.row_offsets[i + 1];
            // SAFETY: a separator row's upper columns lie in `i + 1..n`
            // (`check_sweep_structure`, asserted in `factorise`).
            let upper =
                unsafe { row_dot_unchecked(&m.values[r.clone()], &m.columns[r], tail, separators) };
            let s = input(i) - upper;
            tail[i - separators] = s * self.inverse_pivot[i];
        }
    }

    /// Backward sweep over the rows `first..end` of one block, into `ob`:
    /// their upper entries are later rows of the block, then separator rows
    /// (`tail`, done).
    fn backward_block(
        &self,
        m: &SparseSymmetric,
        (first, end): (usize, usize),
        input: impl Fn(usize) -> f64,
        ob: &mut [f64],
        tail: &[f64],
    ) {
        let separators = *self.block_starts.last().unwrap_or(&0);
        for i in (first..end).rev() {
            let r = m.diagonal[i] + 1..m.row_offsets[i + 1];
            let split = self.upper_split[i];
            // SAFETY: a block row's upper columns lie in its block
            // (`i + 1..end`, before `split`) or among the separator rows
            // (`check_sweep_structure`, asserted in `factorise`).
            let mut s = input(i)
                - unsafe {
                    row_dot_unchecked(
                        &m.values[r.start..split],
                        &m.columns[r.start..split],
                        ob,
                        first,
                    )
                };
            if split < r.end {
                s -= unsafe {
                    row_dot_unchecked(
                        &m.values[split..r.end],
                        &m.columns[split..r.end],
                        tail,
                        separators,
                    )
                };
            }
            ob[i - first] = s * self.inverse_pivot[i];
        }
    }

    /// The rows of block `b`.
    fn block(&self, b: usize) -> (usize, usize) {
        (self.block_starts[b], self.block_starts[b + 1])
    }

    /// `out = L̂⁻¹ w` with `L̂ = D̃ + L`, `w_i = input(i)`: the blocks'
    /// forward sweeps in parallel, then the separator rows.
    fn forward(&self, m: &SparseSymmetric, input: impl Fn(usize) -> f64 + Sync, out: &mut [f64]) {
        let separators = *self.block_starts.last().unwrap_or(&0);
        let (head, tail) = out.split_at_mut(separators);
        split_blocks(head, &self.block_starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, ob)| self.forward_block(m, self.block(b), &input, ob));
        self.forward_separators(m, &input, head, tail);
    }

    /// `out = Û⁻¹ w` with `Û = D̃ + U`, `w_i = input(i)`: the separator rows
    /// backwards, then the blocks' backward sweeps in parallel.
    fn backward(&self, m: &SparseSymmetric, input: impl Fn(usize) -> f64 + Sync, out: &mut [f64]) {
        let separators = *self.block_starts.last().unwrap_or(&0);
        let (head, tail) = out.split_at_mut(separators);
        self.backward_separators(m, &input, separators, tail);
        let tail: &[f64] = tail;
        split_blocks(head, &self.block_starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, ob)| self.backward_block(m, self.block(b), &input, ob, tail));
    }

    /// `t = Û⁻¹ D̃^½ v`, then `out = L̂⁻¹ (D̃^½ v + (D - 2D̃) t)`: what
    /// [`Self::backward`] then [`Self::forward`] compute, with the same
    /// arithmetic, but a block's forward sweep needs only its own rows of
    /// `t`, so each block does both sweeps in one parallel task: one
    /// fork-join per product instead of two.
    ///
    /// With `next = Some((β, r))` the search direction is first brought
    /// forward, `v ← r + β v`, each block's rows in its own task (the
    /// separator rows before them): the conjugate-gradient step's update
    /// of `p`, without a pass and a fork-join of its own.
    fn sweep_both(
        &self,
        m: &SparseSymmetric,
        v: &mut [f64],
        next: Option<(f64, &[f64])>,
        t: &mut [f64],
        out: &mut [f64],
    ) {
        let separators = *self.block_starts.last().unwrap_or(&0);
        let (sqrt_pivot, excess) = (&self.sqrt_pivot, &self.diagonal_excess);
        let advance = |v: &mut [f64], first: usize| {
            if let Some((beta, r)) = next {
                for (p, r) in v.iter_mut().zip(&r[first..]) {
                    *p = r + beta * *p;
                }
            }
        };
        let (v_head, v_tail) = v.split_at_mut(separators);
        advance(v_tail, separators);
        let v_tail: &[f64] = v_tail;
        let scaled_tail = |i: usize| sqrt_pivot[i] * v_tail[i - separators];
        let (t_head, t_tail) = t.split_at_mut(separators);
        self.backward_separators(m, scaled_tail, separators, t_tail);
        let t_tail: &[f64] = t_tail;
        let (o_head, o_tail) = out.split_at_mut(separators);
        split_blocks(t_head, &self.block_starts)
            .into_par_iter()
            .zip(split_blocks(o_head, &self.block_starts))
            .zip(split_blocks(v_head, &self.block_starts))
            .enumerate()
            .for_each(|(b, ((tb, ob), vb))| {
                let (first, end) = self.block(b);
                advance(vb, first);
                let vb: &[f64] = vb;
                let scaled = |i: usize| sqrt_pivot[i] * vb[i - first];
                self.backward_block(m, (first, end), scaled, tb, t_tail);
                let tb: &[f64] = tb;
                self.forward_block(
                    m,
                    (first, end),
                    |i| scaled(i) + excess[i] * tb[i - first],
                    ob,
                );
            });
        self.forward_separators(
            m,
            |i| scaled_tail(i) + excess[i] * t_tail[i - separators],
            o_head,
            o_tail,
        );
    }

    /// `Â v = D̃^½ L̂⁻¹ A Û⁻¹ D̃^½ v` by Eisenstat's trick: with
    /// `A = L̂ + Û + (D - 2D̃)`,
    /// `L̂⁻¹ A Û⁻¹ w = t + L̂⁻¹ (w + (D - 2D̃) t)`, `t = Û⁻¹ w`: two
    /// triangular sweeps and no separate product with `A`. `v` is the
    /// search direction, first brought forward by `β` (see
    /// [`Self::sweep_both`]). Returns `v · Â v`.
    fn apply_transformed(&mut self, a: &SparseSymmetric, beta: Option<f64>) -> f64 {
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut product = std::mem::take(&mut self.product);
        let mut direction = std::mem::take(&mut self.direction);
        let next = beta.map(|beta| (beta, self.residual.as_slice()));
        self.sweep_both(a, &mut direction, next, &mut scratch, &mut product);
        let v = &direction;
        let t = &scratch;
        let sqrt_pivot = &self.sqrt_pivot;
        let pap: f64 = product
            .par_chunks_mut(DOT_BLOCK)
            .enumerate()
            .map(|(c, chunk)| {
                let mut partial = 0.0;
                for (local, o) in chunk.iter_mut().enumerate() {
                    let i = c * DOT_BLOCK + local;
                    *o = sqrt_pivot[i] * (t[i] + *o);
                    partial += *o * v[i];
                }
                partial
            })
            .collect::<Vec<f64>>()
            .iter()
            .sum();
        self.scratch = scratch;
        self.product = product;
        self.direction = direction;
        pap
    }

    /// Solves `A x = b` by conjugate gradients preconditioned with the DIC
    /// factorisation (Eisenstat's form), starting from the `x` given (warm
    /// start). Convergence is checked on the true residual `b - A x`.
    ///
    /// `block_starts` is the first row of each parallel block, then the
    /// first separator row ([`BlockOrder::starts`]): `A` must already be in
    /// that order, its blocks coupling only to themselves and to the
    /// separator rows. `[0, n]` is one block, the plain sequential DIC.
    pub fn solve(
        &mut self,
        a: &SparseSymmetric,
        block_starts: &[usize],
        b: &[f64],
        x: &mut [f64],
        limits: SolverLimits,
    ) -> SolveReport {
        let n = a.rows();
        let b_norm = dot(b, b).sqrt();
        if n == 0 || b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return SolveReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        self.factorise(a, block_starts);
        for v in [
            &mut self.transformed,
            &mut self.residual,
            &mut self.direction,
            &mut self.product,
            &mut self.scratch,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.b.clear();
        self.x.clear();
        self.b.extend_from_slice(b);
        self.x.extend_from_slice(x);

        // x̂ = D̃^-½ Û x; b̂ = D̃^½ L̂⁻¹ b; r̂ = b̂ - Â x̂.
        {
            let m = a;
            let x_in = &self.x;
            let pivot = &self.pivot;
            let sqrt_pivot = &self.sqrt_pivot;
            self.transformed
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, t)| {
                    let r = m.diagonal[i] + 1..m.row_offsets[i + 1];
                    let s =
                        pivot[i] * x_in[i] + row_dot(&m.values[r.clone()], &m.columns[r], x_in, 0);
                    *t = s / sqrt_pivot[i];
                });
        }
        let mut b_hat = std::mem::take(&mut self.rhs);
        b_hat.clear();
        b_hat.resize(n, 0.0);
        self.forward(a, |i| self.b[i], &mut b_hat);
        b_hat
            .par_iter_mut()
            .zip(&self.sqrt_pivot)
            .with_min_len(super::CHEAP_MIN_LEN)
            .for_each(|(v, s)| *v *= s);
        let b_hat_norm = dot(&b_hat, &b_hat).sqrt();
        self.direction.copy_from_slice(&self.transformed);
        self.apply_transformed(a, None);
        self.residual
            .par_iter_mut()
            .zip(b_hat.par_iter().zip(&self.product))
            .with_min_len(super::CHEAP_MIN_LEN)
            .for_each(|(r, (bh, ap))| *r = bh - ap);
        let mut rr = dot(&self.residual, &self.residual);
        self.direction.copy_from_slice(&self.residual);

        let mut iterations = 0;
        let mut target = limits.tolerance;
        let mut x_new = std::mem::take(&mut self.x);
        // `β` of the last iteration: the next product brings the direction
        // forward with it (`p ← r + β p`, [`Self::sweep_both`]).
        let mut beta = None;
        let relative_residual = loop {
            while iterations < limits.max_iterations
                && (iterations < limits.min_iterations || rr.sqrt() > target * b_hat_norm)
            {
                let pap = self.apply_transformed(a, beta.take());
                if pap.is_nan() || pap <= 0.0 || rr == 0.0 {
                    break;
                }
                let alpha = rr / pap;
                let rr_next: f64 = self
                    .transformed
                    .par_chunks_mut(DOT_BLOCK)
                    .zip(self.residual.par_chunks_mut(DOT_BLOCK))
                    .zip(self.direction.par_chunks(DOT_BLOCK))
                    .zip(self.product.par_chunks(DOT_BLOCK))
                    .map(|(((xc, rc), pc), qc)| {
                        let mut partial = 0.0;
                        for k in 0..xc.len() {
                            xc[k] += alpha * pc[k];
                            rc[k] -= alpha * qc[k];
                            partial += rc[k] * rc[k];
                        }
                        partial
                    })
                    .collect::<Vec<f64>>()
                    .iter()
                    .sum();
                beta = Some(rr_next / rr);
                rr = rr_next;
                iterations += 1;
            }
            // x = Û⁻¹ D̃^½ x̂, and the true relative residual.
            let transformed = &self.transformed;
            self.backward(a, |i| self.sqrt_pivot[i] * transformed[i], &mut x_new);
            a.multiply(&x_new, &mut self.scratch);
            let true_rr: f64 = dot_residual(&self.b, &self.scratch);
            let relative = true_rr.sqrt() / b_norm;
            let stalled = rr == 0.0 || target < 1e-3 * limits.tolerance;
            if relative <= limits.tolerance || iterations >= limits.max_iterations || stalled {
                break relative;
            }
            // The transformed residual understated the true one: aim lower.
            target *= (0.5 * limits.tolerance / relative).min(0.5);
        };
        x.copy_from_slice(&x_new);
        self.x = x_new;
        self.rhs = b_hat;
        SolveReport {
            iterations,
            relative_residual,
            converged: relative_residual <= limits.tolerance,
        }
    }
}

/// `‖b - y‖²`, summed over fixed blocks in order.
fn dot_residual(b: &[f64], y: &[f64]) -> f64 {
    let partial: Vec<f64> = b
        .par_chunks(DOT_BLOCK)
        .zip(y.par_chunks(DOT_BLOCK))
        .map(|(p, q)| p.iter().zip(q).map(|(u, v)| (u - v) * (u - v)).sum::<f64>())
        .collect();
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 5-point Laplacian on an m×m grid plus a small diagonal shift.
    fn grid_matrix(m: usize) -> SparseSymmetric {
        let mut a = SparseSymmetric::default();
        a.row_offsets.push(0);
        for y in 0..m {
            for x in 0..m {
                let mut entries = Vec::new();
                if y > 0 {
                    entries.push(((y - 1) * m + x, -1.0));
                }
                if x > 0 {
                    entries.push((y * m + x - 1, -1.0));
                }
                entries.push((y * m + x, 4.01));
                if x + 1 < m {
                    entries.push((y * m + x + 1, -1.0));
                }
                if y + 1 < m {
                    entries.push(((y + 1) * m + x, -1.0));
                }
                for (c, v) in entries {
                    if c == y * m + x {
                        a.diagonal.push(a.columns.len());
                    }
                    a.columns.push(c as u32);
                    a.values.push(v);
                }
                a.row_offsets.push(a.columns.len());
            }
        }
        a
    }

    /// The last column of each row.
    fn last_columns(a: &SparseSymmetric) -> Vec<u32> {
        (0..a.rows())
            .map(|i| a.columns[a.row_offsets[i + 1] - 1])
            .collect()
    }

    /// This matrix with rows and columns in `order`'s new order. Within each
    /// group (block interiors, then separators) the original order is kept,
    /// so a row's columns stay ascending when its interior columns are put
    /// before its separator columns.
    fn renumbered(a: &SparseSymmetric, order: &BlockOrder) -> SparseSymmetric {
        let n = a.rows();
        let mut m = SparseSymmetric::default();
        m.row_offsets.push(0);
        for &old in order.order() {
            let old = old as usize;
            let len = a.row_offsets[old + 1] - a.row_offsets[old];
            m.row_offsets.push(m.row_offsets.last().unwrap() + len);
        }
        let total = *m.row_offsets.last().unwrap();
        m.columns.resize(total, 0);
        m.values.resize(total, 0.0);
        m.diagonal.resize(n, 0);
        let new_of = order.new_of();
        for (new, &old) in order.order().iter().enumerate() {
            let old = old as usize;
            let mut k = m.row_offsets[new];
            for pass_separators in [false, true] {
                for e in a.row_offsets[old]..a.row_offsets[old + 1] {
                    let c = new_of[a.columns[e] as usize];
                    if order.is_separator(c) == pass_separators {
                        m.columns[k] = c;
                        m.values[k] = a.values[e];
                        if c as usize == new {
                            m.diagonal[new] = k;
                        }
                        k += 1;
                    }
                }
            }
        }
        m
    }

    /// Largest absolute difference between `x` and `exact`.
    fn max_error(x: &[f64], exact: &[f64]) -> f64 {
        x.iter()
            .zip(exact)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max)
    }

    /// The grid Laplacian of side `m`, a smooth exact solution and its
    /// right-hand side.
    fn cosine_problem(m: usize) -> (SparseSymmetric, Vec<f64>, Vec<f64>) {
        let a = grid_matrix(m);
        let exact: Vec<f64> = (0..a.rows()).map(|i| (i as f64 * 0.11).cos()).collect();
        let mut b = vec![0.0; a.rows()];
        a.multiply(&exact, &mut b);
        (a, exact, b)
    }

    /// Solves `a x = b` (rows in their original order) with `blocks`
    /// parallel blocks: reordered, solved, and `x` put back.
    fn solve_in_blocks(
        a: &SparseSymmetric,
        b: &[f64],
        x: &mut [f64],
        limits: SolverLimits,
        blocks: usize,
    ) -> SolveReport {
        solve_with(a, b, x, limits, blocks, 0.0)
    }

    /// As [`solve_in_blocks`], with the MIC relaxation `omega`.
    fn solve_with(
        a: &SparseSymmetric,
        b: &[f64],
        x: &mut [f64],
        limits: SolverLimits,
        blocks: usize,
        omega: f64,
    ) -> SolveReport {
        let mut order = BlockOrder::default();
        order.compute(&last_columns(a), blocks);
        let m = renumbered(a, &order);
        let b_new: Vec<f64> = order.order().iter().map(|&o| b[o as usize]).collect();
        let mut x_new: Vec<f64> = order.order().iter().map(|&o| x[o as usize]).collect();
        let mut iccg = Iccg::default();
        iccg.set_relaxation(omega);
        let report = iccg.solve(&m, order.starts(), &b_new, &mut x_new, limits);
        for (new, &old) in order.order().iter().enumerate() {
            x[old as usize] = x_new[new];
        }
        report
    }

    #[test]
    fn the_sweeps_structure_check_accepts_block_orders_and_nothing_else() {
        let a = grid_matrix(12);
        let n = a.rows();
        assert!(check_sweep_structure(&a, &[0, n]));
        for blocks in [2, 3] {
            let mut order = BlockOrder::default();
            order.compute(&last_columns(&a), blocks);
            assert!(order.starts().len() > 2, "{blocks} blocks were cut");
            assert!(check_sweep_structure(
                &renumbered(&a, &order),
                order.starts()
            ));
            // The grid in its own order, cut into blocks with no separators:
            // the rows next to a cut reach into the next block.
            let cut: Vec<usize> = (0..=blocks).map(|b| b * n / blocks).collect();
            assert!(!check_sweep_structure(&a, &cut));
        }
        // A column beyond the matrix, and a row out of order.
        let mut wide = a.clone();
        *wide.columns.last_mut().unwrap() = n as u32;
        assert!(!check_sweep_structure(&wide, &[0, n]));
        let mut swapped = a.clone();
        swapped.columns.swap(a.row_offsets[5], a.row_offsets[5] + 1);
        assert!(!check_sweep_structure(&swapped, &[0, n]));
    }

    #[test]
    fn block_order_leaves_no_coupling_between_blocks() {
        let a = grid_matrix(30);
        for blocks in [1, 2, 3, 7] {
            let mut order = BlockOrder::default();
            order.compute(&last_columns(&a), blocks);
            let m = renumbered(&a, &order);
            let starts = order.starts();
            let chosen = starts.len() - 1;
            assert!((1..=blocks).contains(&chosen));
            if blocks == 1 {
                assert_eq!(starts, &[0, a.rows()]);
            }
            let separators = starts[chosen];
            let block_of = |r: usize| starts.partition_point(|&s| s <= r) - 1;
            for r in 0..m.rows() {
                let cols = &m.columns[m.row_offsets[r]..m.row_offsets[r + 1]];
                assert!(cols.windows(2).all(|w| w[0] < w[1]), "row {r}: {cols:?}");
                assert_eq!(m.columns[m.diagonal[r]] as usize, r);
                if r < separators {
                    for &c in cols {
                        let c = c as usize;
                        assert!(
                            c >= separators || block_of(c) == block_of(r),
                            "{blocks} blocks: row {r} couples to block row {c}"
                        );
                    }
                }
            }
            // Same entries: the product with a vector agrees.
            let v: Vec<f64> = (0..a.rows()).map(|i| (i as f64 * 0.3).sin()).collect();
            let v_new: Vec<f64> = order.order().iter().map(|&o| v[o as usize]).collect();
            let (mut y, mut y_new) = (vec![0.0; a.rows()], vec![0.0; a.rows()]);
            a.multiply(&v, &mut y);
            m.multiply(&v_new, &mut y_new);
            for (new, &old) in order.order().iter().enumerate() {
                assert!((y_new[new] - y[old as usize]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn block_order_stops_cutting_when_the_separators_would_cost_more() {
        // A 30×30 grid couples each row of 30 unknowns to the next: every
        // cut makes 30 separator rows.
        let a = grid_matrix(30);
        let n = a.rows();
        let cost = |order: &BlockOrder| {
            let b = order.starts().len() - 1;
            let s = n - order.starts()[b];
            (n - s) as f64 / b as f64 + s as f64
        };
        let mut order = BlockOrder::default();
        order.compute(&last_columns(&a), 2);
        assert_eq!(order.starts().len() - 1, 2);
        assert_eq!(n - order.starts()[2], 30);
        order.compute(&last_columns(&a), 64);
        let blocks = order.starts().len() - 1;
        // (900 - 30 (b - 1)) / b + 30 (b - 1) is least at b = 6 (275 rows).
        assert_eq!(blocks, 6, "{:?}", order.starts());
        assert_eq!(cost(&order), 275.0);
        for b in [1, 2, 4, 8, 16] {
            let mut fewer = BlockOrder::default();
            fewer.compute(&last_columns(&a), b);
            assert!(cost(&fewer) >= cost(&order));
        }
    }

    #[test]
    fn iccg_solves_a_grid_laplacian() {
        let a = grid_matrix(40);
        let n = a.rows();
        let exact: Vec<f64> = (0..n).map(|i| ((i * 7919) % 101) as f64 / 101.0).collect();
        let mut b = vec![0.0; n];
        a.multiply(&exact, &mut b);
        let mut x = vec![0.0; n];
        let limits = SolverLimits {
            tolerance: 1e-10,
            min_iterations: 0,
            max_iterations: 500,
        };
        let report = solve_in_blocks(&a, &b, &mut x, limits, 1);
        assert!(report.converged, "{report:?}");
        let err = max_error(&x, &exact);
        assert!(err < 1e-7, "max error {err}");
        // The preconditioner must pay for itself against plain CG's ~ 2·40 iterations.
        assert!(report.iterations < 60, "{} iterations", report.iterations);
    }

    #[test]
    fn block_preconditioner_converges_to_the_same_solution() {
        let (a, exact, b) = cosine_problem(30);
        let n = a.rows();
        for blocks in [1, 2, 3, 7] {
            let mut x = vec![0.0; n];
            let limits = SolverLimits {
                tolerance: 1e-10,
                min_iterations: 0,
                max_iterations: 500,
            };
            let report = solve_in_blocks(&a, &b, &mut x, limits, blocks);
            assert!(report.converged, "{blocks} blocks: {report:?}");
            let err = max_error(&x, &exact);
            assert!(err < 1e-7, "{blocks} blocks: max error {err}");
        }
    }

    #[test]
    fn separator_ordering_keeps_the_single_block_iteration_count() {
        // Block Jacobi (the factorisation cut at the block boundaries) took
        // 45 → 53 (2 blocks), 54 (3) and 57 (8) iterations on this grid; the
        // renumbered full DIC 46, 46 and 48.
        let (a, _, b) = cosine_problem(60);
        let n = a.rows();
        let iterations = |blocks| {
            let mut x = vec![0.0; n];
            let limits = SolverLimits {
                tolerance: 1e-8,
                min_iterations: 0,
                max_iterations: 500,
            };
            let report = solve_in_blocks(&a, &b, &mut x, limits, blocks);
            assert!(report.converged, "{blocks} blocks: {report:?}");
            report.iterations
        };
        let one = iterations(1);
        for blocks in [2, 3, 8] {
            let k = iterations(blocks);
            assert!(
                k <= one + 3,
                "{blocks} blocks: {k} iterations against {one}"
            );
        }
    }

    #[test]
    fn mic_needs_fewer_iterations_for_the_same_solution() {
        // Same grid as the separator test: DIC takes 45 iterations to 1e-8
        // in one block, MIC 24 (32 in three blocks).
        let (a, exact, b) = cosine_problem(60);
        let n = a.rows();
        let limits = SolverLimits {
            tolerance: 1e-8,
            min_iterations: 0,
            max_iterations: 500,
        };
        let run = |omega: f64, blocks: usize| {
            let mut x = vec![0.0; n];
            let report = solve_with(&a, &b, &mut x, limits, blocks, omega);
            assert!(report.converged, "ω {omega}, {blocks} blocks: {report:?}");
            let err = max_error(&x, &exact);
            assert!(err < 1e-6, "ω {omega}, {blocks} blocks: max error {err}");
            report.iterations
        };
        let dic = run(0.0, 1);
        for blocks in [1, 3] {
            let mic = run(0.95, blocks);
            assert!(
                (mic as f64) < 0.8 * dic as f64,
                "{blocks} blocks: MIC {mic} iterations against DIC's {dic}"
            );
        }
    }

    #[test]
    fn warm_start_from_the_solution_needs_only_min_iterations() {
        let a = grid_matrix(20);
        let n = a.rows();
        let exact: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; n];
        a.multiply(&exact, &mut b);
        let mut x = exact.clone();
        let limits = SolverLimits {
            tolerance: 1e-6,
            min_iterations: 0,
            max_iterations: 100,
        };
        let report = solve_in_blocks(&a, &b, &mut x, limits, 1);
        assert_eq!(report.iterations, 0);
        assert!(report.converged);
    }
}
