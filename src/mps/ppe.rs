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

    /// Number of stored entries.
    pub fn stored(&self) -> usize {
        self.values.len()
    }

    /// `y = A x`, rows in parallel.
    pub fn multiply(&self, x: &[f64], y: &mut [f64]) {
        y.par_iter_mut().enumerate().for_each(|(row, yr)| {
            let range = self.row_offsets[row]..self.row_offsets[row + 1];
            *yr = self.columns[range.clone()]
                .iter()
                .zip(&self.values[range])
                .map(|(&c, &v)| v * x[c as usize])
                .sum();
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
    inverse_pivot: Vec<f64>,
    block_starts: Vec<usize>,
    residual: Vec<f64>,
    preconditioned: Vec<f64>,
    direction: Vec<f64>,
    product: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    let partial: Vec<f64> = a
        .par_chunks(DOT_BLOCK)
        .zip(b.par_chunks(DOT_BLOCK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// Splits `v` at the block starts into one mutable slice per block.
fn split_blocks<'a>(mut v: &'a mut [f64], starts: &[usize]) -> Vec<&'a mut [f64]> {
    let mut out = Vec::with_capacity(starts.len());
    for w in starts.windows(2) {
        let (head, tail) = v.split_at_mut(w[1] - w[0]);
        out.push(head);
        v = tail;
    }
    out
}

impl Iccg {
    /// Block diagonal incomplete Cholesky factorisation (DIC, the IC(0)
    /// variant whose off-diagonal factor entries equal those of `A`, as in
    /// OpenFOAM's DICPCG), per diagonal block of rows:
    /// `M = (D + L) D⁻¹ (D + Lᵀ)` with `d_i = a_ii - Σ_{k<i} a_ik² / d_k` over
    /// `k` in the same block. Rows whose pivot would not be positive fall
    /// back to `d_i = a_ii`.
    fn factorise(&mut self, a: &SparseSymmetric, blocks: usize) {
        let n = a.rows();
        let blocks = blocks.clamp(1, n.max(1));
        self.block_starts.clear();
        self.block_starts
            .extend((0..=blocks).map(|b| b * n / blocks));
        self.inverse_pivot.clear();
        self.inverse_pivot.resize(n, 0.0);
        let starts = self.block_starts.clone();
        split_blocks(&mut self.inverse_pivot, &starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, inverse)| {
                let first = starts[b];
                for (local, i) in (first..starts[b + 1]).enumerate() {
                    let mut d = a.values[a.diagonal[i]];
                    for k in a.row_offsets[i]..a.diagonal[i] {
                        let col = a.columns[k] as usize;
                        if col >= first {
                            // inverse[col - first] holds 1/d_col already.
                            d -= a.values[k] * a.values[k] * inverse[col - first];
                        }
                    }
                    if !(d > 0.0 && d.is_finite()) {
                        d = a.values[a.diagonal[i]];
                    }
                    inverse[local] = 1.0 / d;
                }
            });
    }

    /// `z = M⁻¹ r`, block by block in parallel: forward sweep
    /// `(D + L) y = r`, then `(D + Lᵀ) z = D y`.
    fn precondition(&self, a: &SparseSymmetric, r: &[f64], z: &mut [f64]) {
        let starts = &self.block_starts;
        let inverse_pivot = &self.inverse_pivot;
        split_blocks(z, starts)
            .into_par_iter()
            .enumerate()
            .for_each(|(b, zb)| {
                let (first, end) = (starts[b], starts[b + 1]);
                for i in first..end {
                    let mut s = r[i];
                    for k in a.row_offsets[i]..a.diagonal[i] {
                        let col = a.columns[k] as usize;
                        if col >= first {
                            s -= a.values[k] * zb[col - first];
                        }
                    }
                    zb[i - first] = s * inverse_pivot[i];
                }
                for i in (first..end).rev() {
                    let mut s = 0.0;
                    for k in a.diagonal[i] + 1..a.row_offsets[i + 1] {
                        let col = a.columns[k] as usize;
                        if col < end {
                            s += a.values[k] * zb[col - first];
                        }
                    }
                    zb[i - first] -= s * inverse_pivot[i];
                }
            });
    }

    /// Solves `A x = b` by preconditioned conjugate gradients starting from
    /// the `x` given (warm start).
    pub fn solve(
        &mut self,
        a: &SparseSymmetric,
        b: &[f64],
        x: &mut [f64],
        limits: SolverLimits,
    ) -> SolveReport {
        let n = a.rows();
        if n == 0 {
            return SolveReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        self.factorise(a, limits.preconditioner_blocks);
        self.residual.resize(n, 0.0);
        self.preconditioned.resize(n, 0.0);
        self.direction.resize(n, 0.0);
        self.product.resize(n, 0.0);

        a.multiply(x, &mut self.product);
        self.residual
            .par_iter_mut()
            .zip(b.par_iter().zip(&self.product))
            .for_each(|(r, (bi, ai))| *r = bi - ai);
        let b_norm = dot(b, b).sqrt();
        if b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return SolveReport {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        let mut residual_norm = dot(&self.residual, &self.residual).sqrt();
        let mut preconditioned = std::mem::take(&mut self.preconditioned);
        self.precondition(a, &self.residual, &mut preconditioned);
        self.preconditioned = preconditioned;
        self.direction.copy_from_slice(&self.preconditioned);
        let mut rz = dot(&self.residual, &self.preconditioned);
        let mut iterations = 0;
        while iterations < limits.max_iterations
            && (iterations < limits.min_iterations || residual_norm > limits.tolerance * b_norm)
        {
            // Fused passes over fixed row blocks (fewer parallel launches; the
            // partial sums are added in block order, so the result does not
            // depend on the thread count).
            let direction = &self.direction;
            let pap: f64 = self
                .product
                .par_chunks_mut(DOT_BLOCK)
                .enumerate()
                .map(|(c, chunk)| {
                    let mut partial = 0.0;
                    for (local, y) in chunk.iter_mut().enumerate() {
                        let row = c * DOT_BLOCK + local;
                        let range = a.row_offsets[row]..a.row_offsets[row + 1];
                        *y = a.columns[range.clone()]
                            .iter()
                            .zip(&a.values[range])
                            .map(|(&col, &v)| v * direction[col as usize])
                            .sum();
                        partial += *y * direction[row];
                    }
                    partial
                })
                .collect::<Vec<f64>>()
                .iter()
                .sum();
            if !(pap > 0.0) || rz == 0.0 {
                break;
            }
            let alpha = rz / pap;
            let rr: f64 = x
                .par_chunks_mut(DOT_BLOCK)
                .zip(self.residual.par_chunks_mut(DOT_BLOCK))
                .zip(self.direction.par_chunks(DOT_BLOCK))
                .zip(self.product.par_chunks(DOT_BLOCK))
                .map(|(((xc, rc), pc), apc)| {
                    let mut partial = 0.0;
                    for k in 0..xc.len() {
                        xc[k] += alpha * pc[k];
                        rc[k] -= alpha * apc[k];
                        partial += rc[k] * rc[k];
                    }
                    partial
                })
                .collect::<Vec<f64>>()
                .iter()
                .sum();
            residual_norm = rr.sqrt();
            iterations += 1;
            let mut preconditioned = std::mem::take(&mut self.preconditioned);
            self.precondition(a, &self.residual, &mut preconditioned);
            self.preconditioned = preconditioned;
            let rz_next = dot(&self.residual, &self.preconditioned);
            let beta = rz_next / rz;
            rz = rz_next;
            self.direction
                .par_iter_mut()
                .zip(&self.preconditioned)
                .for_each(|(pi, zi)| *pi = zi + beta * *pi);
        }
        let relative_residual = residual_norm / b_norm;
        SolveReport {
            iterations,
            relative_residual,
            converged: relative_residual <= limits.tolerance,
        }
    }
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
