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
    /// Diagonal blocks of the preconditioner (contiguous row ranges). The
    /// incomplete factorisation ignores couplings between blocks, so the
    /// blocks' sweeps run in parallel; one block is plain DIC. The simulation
    /// uses one block per solver thread, so results depend on the thread
    /// count, and only on it.
    pub preconditioner_blocks: usize,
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
#[derive(Clone, Debug, Default)]
pub struct Iccg {
    /// DIC pivots `d̃_i`.
    pivot: Vec<f64>,
    /// `1 / d̃_i`.
    inverse_pivot: Vec<f64>,
    /// `√d̃_i`.
    sqrt_pivot: Vec<f64>,
    /// `a_ii - 2 d̃_i`, the diagonal left over in Eisenstat's splitting.
    diagonal_excess: Vec<f64>,
    /// First row of each block, and `n` at the end.
    block_starts: Vec<usize>,
    /// Couplings between blocks (ignored by the factorisation), CSR over rows.
    cross_offsets: Vec<usize>,
    cross: Vec<(u32, f64)>,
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

/// Splits `v` at the block starts into one mutable slice per block.
fn split_blocks<'a, T>(mut v: &'a mut [T], starts: &[usize]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(starts.len());
    for w in starts.windows(2) {
        let (head, tail) = v.split_at_mut(w[1] - w[0]);
        out.push(head);
        v = tail;
    }
    out
}

/// Strictly-lower entries of `row` inside the block starting at `first`.
#[inline]
fn lower_in_block(a: &SparseSymmetric, row: usize, first: usize) -> std::ops::Range<usize> {
    let mut k = a.row_offsets[row];
    let end = a.diagonal[row];
    while k < end && (a.columns[k] as usize) < first {
        k += 1;
    }
    k..end
}

/// Strictly-upper entries of `row` inside the block ending before `end_row`.
#[inline]
fn upper_in_block(a: &SparseSymmetric, row: usize, end_row: usize) -> std::ops::Range<usize> {
    let start = a.diagonal[row] + 1;
    let mut k = a.row_offsets[row + 1];
    while k > start && (a.columns[k - 1] as usize) >= end_row {
        k -= 1;
    }
    start..k
}

impl Iccg {
    /// Block diagonal incomplete Cholesky factorisation (DIC, the IC(0)
    /// variant whose off-diagonal factor entries equal those of `A`, as in
    /// OpenFOAM's DICPCG), per diagonal block of rows:
    /// `M = (D̃ + L) D̃⁻¹ (D̃ + U)` with `d̃_i = a_ii - Σ_{k<i} a_ik² / d̃_k` over
    /// `k` in the same block. Rows whose pivot would not be positive fall
    /// back to `d̃_i = a_ii`. Also collects the couplings between blocks.
    fn factorise(&mut self, a: &SparseSymmetric, blocks: usize) {
        let n = a.rows();
        let blocks = blocks.clamp(1, n.max(1));
        self.block_starts.clear();
        self.block_starts
            .extend((0..=blocks).map(|b| b * n / blocks));
        self.pivot.clear();
        self.pivot.resize(n, 0.0);
        let starts = self.block_starts.clone();
        let cross_per_block: Vec<Vec<(usize, u32, f64)>> = split_blocks(&mut self.pivot, &starts)
            .into_par_iter()
            .enumerate()
            .map(|(b, pivot)| {
                let (first, end) = (starts[b], starts[b + 1]);
                let mut cross = Vec::new();
                for i in first..end {
                    let mut d = a.values[a.diagonal[i]];
                    for k in a.row_offsets[i]..a.row_offsets[i + 1] {
                        let col = a.columns[k] as usize;
                        if col < first || col >= end {
                            cross.push((i, a.columns[k], a.values[k]));
                        } else if col < i {
                            d -= a.values[k] * a.values[k] / pivot[col - first];
                        }
                    }
                    if !(d > 0.0 && d.is_finite()) {
                        d = a.values[a.diagonal[i]];
                    }
                    pivot[i - first] = d;
                }
                cross
            })
            .collect();
        self.inverse_pivot.clear();
        self.inverse_pivot
            .extend(self.pivot.iter().map(|d| 1.0 / d));
        self.sqrt_pivot.clear();
        self.sqrt_pivot.extend(self.pivot.iter().map(|d| d.sqrt()));
        self.diagonal_excess.clear();
        self.diagonal_excess
            .extend((0..n).map(|i| a.values[a.diagonal[i]] - 2.0 * self.pivot[i]));
        self.cross_offsets.clear();
        self.cross_offsets.resize(n + 1, 0);
        self.cross.clear();
        for (row, col, value) in cross_per_block.into_iter().flatten() {
            self.cross_offsets[row + 1] += 1;
            self.cross.push((col, value));
        }
        for i in 0..n {
            self.cross_offsets[i + 1] += self.cross_offsets[i];
        }
    }

    /// `out = D̃^½ L̂⁻¹ v` with `L̂ = D̃ + L` (forward sweeps per block).
    fn forward_scaled(&self, a: &SparseSymmetric, v: &[f64], out: &mut [f64]) {
        let starts = &self.block_starts;
        split_blocks(out, starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, ob)| {
                let first = starts[b];
                for i in first..starts[b + 1] {
                    let r = lower_in_block(a, i, first);
                    let s = v[i] - row_dot(&a.values[r.clone()], &a.columns[r], ob, first);
                    ob[i - first] = s * self.inverse_pivot[i];
                }
                for (local, o) in ob.iter_mut().enumerate() {
                    *o *= self.sqrt_pivot[first + local];
                }
            });
    }

    /// `out = Û⁻¹ D̃^½ v` with `Û = D̃ + U` (backward sweeps per block).
    fn backward_scaled(&self, a: &SparseSymmetric, v: &[f64], out: &mut [f64]) {
        let starts = &self.block_starts;
        split_blocks(out, starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, ob)| {
                let (first, end) = (starts[b], starts[b + 1]);
                for i in (first..end).rev() {
                    let r = upper_in_block(a, i, end);
                    let s = self.sqrt_pivot[i] * v[i]
                        - row_dot(&a.values[r.clone()], &a.columns[r], ob, first);
                    ob[i - first] = s * self.inverse_pivot[i];
                }
            });
    }

    /// `Â v = D̃^½ L̂⁻¹ A Û⁻¹ D̃^½ v` by Eisenstat's trick: with
    /// `A = L̂ + Û + (D - 2D̃) + C` (`C` the couplings between blocks),
    /// `L̂⁻¹ A Û⁻¹ w = t + L̂⁻¹ (w + (D - 2D̃ + C) t)`, `t = Û⁻¹ w`: two
    /// triangular sweeps and no separate product with `A`. Returns `v · Â v`.
    fn apply_transformed(&mut self, a: &SparseSymmetric) -> f64 {
        let mut scratch = std::mem::take(&mut self.scratch);
        self.backward_scaled(a, &self.direction, &mut scratch);
        let starts = &self.block_starts;
        let v = &self.direction;
        let t = &scratch;
        let partials: Vec<f64> = split_blocks(&mut self.product, starts)
            .into_par_iter()
            .enumerate()
            .map(|(b, ob)| {
                let first = starts[b];
                for i in first..starts[b + 1] {
                    let mut s = self.sqrt_pivot[i] * v[i] + self.diagonal_excess[i] * t[i];
                    for &(col, value) in
                        &self.cross[self.cross_offsets[i]..self.cross_offsets[i + 1]]
                    {
                        s += value * t[col as usize];
                    }
                    let r = lower_in_block(a, i, first);
                    s -= row_dot(&a.values[r.clone()], &a.columns[r], ob, first);
                    ob[i - first] = s * self.inverse_pivot[i];
                }
                let mut partial = 0.0;
                for (local, o) in ob.iter_mut().enumerate() {
                    let i = first + local;
                    *o = self.sqrt_pivot[i] * (t[i] + *o);
                    partial += *o * v[i];
                }
                partial
            })
            .collect();
        self.scratch = scratch;
        partials.iter().sum()
    }

    /// Solves `A x = b` by conjugate gradients preconditioned with the block
    /// DIC factorisation (Eisenstat's form), starting from the `x` given
    /// (warm start). Convergence is checked on the true residual `b - A x`.
    pub fn solve(
        &mut self,
        a: &SparseSymmetric,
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
        self.factorise(a, limits.preconditioner_blocks);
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

        // x̂ = D̃^-½ Û x; b̂ = D̃^½ L̂⁻¹ b; r̂ = b̂ - Â x̂.
        {
            let starts = &self.block_starts;
            let x_in: &[f64] = x;
            split_blocks(&mut self.transformed, starts)
                .into_par_iter()
                .enumerate()
                .for_each(|(blk, ob)| {
                    let (first, end) = (starts[blk], starts[blk + 1]);
                    for i in first..end {
                        let mut s = self.pivot[i] * x_in[i];
                        for k in upper_in_block(a, i, end) {
                            s += a.values[k] * x_in[a.columns[k] as usize];
                        }
                        ob[i - first] = s / self.sqrt_pivot[i];
                    }
                });
        }
        let mut b_hat = std::mem::take(&mut self.rhs);
        b_hat.clear();
        b_hat.resize(n, 0.0);
        self.forward_scaled(a, b, &mut b_hat);
        let b_hat_norm = dot(&b_hat, &b_hat).sqrt();
        self.direction.copy_from_slice(&self.transformed);
        self.apply_transformed(a);
        self.residual
            .par_iter_mut()
            .zip(b_hat.par_iter().zip(&self.product))
            .for_each(|(r, (bh, ap))| *r = bh - ap);
        let mut rr = dot(&self.residual, &self.residual);
        self.direction.copy_from_slice(&self.residual);

        let mut iterations = 0;
        let mut target = limits.tolerance;
        let relative_residual = loop {
            while iterations < limits.max_iterations
                && (iterations < limits.min_iterations || rr.sqrt() > target * b_hat_norm)
            {
                let pap = self.apply_transformed(a);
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
                let beta = rr_next / rr;
                rr = rr_next;
                iterations += 1;
                self.direction
                    .par_iter_mut()
                    .zip(&self.residual)
                    .for_each(|(p, r)| *p = r + beta * *p);
            }
            // x = Û⁻¹ D̃^½ x̂, and the true relative residual.
            self.backward_scaled(a, &self.transformed, x);
            a.multiply(x, &mut self.scratch);
            let true_rr: f64 = dot_residual(b, &self.scratch);
            let relative = true_rr.sqrt() / b_norm;
            let stalled = rr == 0.0 || target < 1e-3 * limits.tolerance;
            if relative <= limits.tolerance || iterations >= limits.max_iterations || stalled {
                break relative;
            }
            // The transformed residual understated the true one: aim lower.
            target *= (0.5 * limits.tolerance / relative).min(0.5);
        };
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
            preconditioner_blocks: 1,
        };
        let report = Iccg::default().solve(&a, &b, &mut x, limits);
        assert!(report.converged, "{report:?}");
        let err = x
            .iter()
            .zip(&exact)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-7, "max error {err}");
        // The preconditioner must pay for itself against plain CG's ~ 2·40 iterations.
        assert!(report.iterations < 60, "{} iterations", report.iterations);
    }

    #[test]
    fn block_preconditioner_converges_to_the_same_solution() {
        let a = grid_matrix(30);
        let n = a.rows();
        let exact: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
        let mut b = vec![0.0; n];
        a.multiply(&exact, &mut b);
        for blocks in [1, 2, 3, 7] {
            let mut x = vec![0.0; n];
            let limits = SolverLimits {
                tolerance: 1e-10,
                min_iterations: 0,
                max_iterations: 500,
                preconditioner_blocks: blocks,
            };
            let report = Iccg::default().solve(&a, &b, &mut x, limits);
            assert!(report.converged, "{blocks} blocks: {report:?}");
            let err = x
                .iter()
                .zip(&exact)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-7, "{blocks} blocks: max error {err}");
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
            preconditioner_blocks: 1,
        };
        let report = Iccg::default().solve(&a, &b, &mut x, limits);
        assert_eq!(report.iterations, 0);
        assert!(report.converged);
    }
}
