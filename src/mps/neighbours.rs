//! Neighbour search on a uniform cell grid, O(N), into a flat CSR list.

use glam::DVec2;
use rayon::prelude::*;

/// Axis-aligned rectangle, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Lower-left corner, m.
    pub min: DVec2,
    /// Upper-right corner, m.
    pub max: DVec2,
}

impl Aabb {
    /// Whether `p` lies inside (boundary included).
    #[inline]
    pub fn contains(&self, p: DVec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }
}

/// Neighbours of every particle within a radius, as a CSR list: the
/// neighbours of `i` are `indices[offsets[i]..offsets[i + 1]]`, in the grid's
/// cell order ([`CellGrid::sorted`]), never `i` itself. The same pattern is
/// the pressure matrix's, whose unknowns are numbered in that order.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NeighbourList {
    /// Row offsets, length `n + 1`.
    pub offsets: Vec<usize>,
    /// Neighbour indices.
    pub indices: Vec<u32>,
}

impl NeighbourList {
    /// Neighbours of particle `i`.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Number of particles the list covers.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True when the list covers no particle.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes into `out` the pairs of this list within `radius` (m) of
    /// each other at `positions`, each row in this list's order: with
    /// `extra`, a pair `(i, j)` counts within `radius + max(extra_i,
    /// extra_j)`, as in [`CellGrid::neighbour_list_of`]. The bound is a
    /// hair wider than the operators' (`1 + 1e-9`), so that every pair an
    /// operator of that radius counts is kept, in the same order: an
    /// operator summing over `out` gives the same bits as over this list.
    /// For the operators of the number-density radius when the
    /// Laplacian's is larger (the paper's 2.1 and 4.0 `l0`): a quarter of
    /// the pairs.
    pub fn within(
        &self,
        positions: &[DVec2],
        radius: f64,
        extra: Option<&[f64]>,
        out: &mut NeighbourList,
    ) {
        let widen = 1.0 + 1e-9;
        out.fill_rows(self.len(), 16, |i, indices| {
            let p = positions[i];
            let own = extra.map_or(0.0, |e| e[i]);
            for &j in self.of(i) {
                let more = extra.map_or(0.0, |e| e[j as usize]);
                let reach = (radius + own.max(more)) * widen;
                if (positions[j as usize] - p).length_squared() < reach * reach {
                    indices.push(j);
                }
            }
        });
    }

    /// Fills this list with `n` rows in parallel, `row(i, out)` pushing
    /// the neighbours of `i` (about `per_row` of them): each chunk of rows
    /// fills its own buffer, and the buffers are joined in order, so the
    /// result is independent of the thread count.
    fn fill_rows(&mut self, n: usize, per_row: usize, row: impl Fn(usize, &mut Vec<u32>) + Sync) {
        const ROWS_PER_CHUNK: usize = 256;
        let chunks: Vec<(Vec<usize>, Vec<u32>)> = (0..n.div_ceil(ROWS_PER_CHUNK))
            .into_par_iter()
            .map(|c| {
                let rows = c * ROWS_PER_CHUNK..((c + 1) * ROWS_PER_CHUNK).min(n);
                let mut counts = Vec::with_capacity(rows.len());
                let mut indices = Vec::with_capacity(rows.len() * per_row);
                for i in rows {
                    let before = indices.len();
                    row(i, &mut indices);
                    counts.push(indices.len() - before);
                }
                (counts, indices)
            })
            .collect();
        self.offsets.clear();
        self.offsets.reserve(n + 1);
        self.offsets.push(0);
        self.indices.clear();
        self.indices
            .reserve(chunks.iter().map(|(_, idx)| idx.len()).sum());
        let mut total = 0;
        for (counts, indices) in &chunks {
            for c in counts {
                total += c;
                self.offsets.push(total);
            }
            self.indices.extend_from_slice(indices);
        }
    }
}

/// Candidates tested per batch by [`CellGrid::push_near`] (a row of cells
/// holds up to about 50 at the Laplacian's 4.0 l0).
const BATCH: usize = 64;

/// A uniform grid of square cells of side `cell_size` over a fixed domain;
/// particles are bucketed by a counting sort, so the result does not depend on
/// the thread count. Cells are numbered row by row, or column by column
/// ([`Self::with_column_order`]), so that contiguous ranges of the cell
/// order are slabs: horizontal ones, or vertical ones, whose cuts are
/// shorter in a wide scene.
#[derive(Clone, Debug)]
pub struct CellGrid {
    domain: Aabb,
    cell_size: f64,
    /// Cells along x and y.
    columns: usize,
    rows: usize,
    /// Cells are numbered `cx * rows + cy` (wide domain) instead of `cy * columns + cx`.
    column_major: bool,
    /// `cell_start[c]..cell_start[c+1]` indexes `sorted` for cell `c`.
    cell_start: Vec<usize>,
    sorted: Vec<u32>,
    cell_of: Vec<u32>,
    /// The positions of the last rebuild in cell order (`sorted_positions[k]`
    /// is particle `sorted[k]`'s): the search reads its candidates from
    /// contiguous memory instead of gathering them from the particle order.
    sorted_positions: Vec<DVec2>,
    /// Where particle `i` lies in the cell order: `sorted[slot_of[i]] == i`.
    slot_of: Vec<u32>,
}

impl CellGrid {
    /// A grid over `domain` with cells of side `cell_size` (m, at least the
    /// search radius).
    pub fn new(domain: Aabb, cell_size: f64) -> Self {
        let extent = domain.max - domain.min;
        let columns = ((extent.x / cell_size).floor() as usize + 1).max(1);
        let rows = ((extent.y / cell_size).floor() as usize + 1).max(1);
        Self {
            domain,
            cell_size,
            columns,
            rows,
            column_major: false,
            cell_start: vec![0; columns * rows + 1],
            sorted: Vec::new(),
            cell_of: Vec::new(),
            sorted_positions: Vec::new(),
            slot_of: Vec::new(),
        }
    }

    /// `(line, position along the line, cells per line, lines)` of the cell holding `p`.
    /// Numbers cells column by column (vertical slabs) instead of row by row.
    pub fn with_column_order(mut self, column_major: bool) -> Self {
        self.column_major = column_major;
        self
    }

    #[inline]
    fn cell_coords(&self, p: DVec2) -> (usize, usize, usize, usize) {
        let rel = (p - self.domain.min) / self.cell_size;
        let cx = (rel.x.max(0.0) as usize).min(self.columns - 1);
        let cy = (rel.y.max(0.0) as usize).min(self.rows - 1);
        if self.column_major {
            (cx, cy, self.rows, self.columns)
        } else {
            (cy, cx, self.columns, self.rows)
        }
    }

    /// Buckets the positions into cells. Positions must lie in the domain
    /// (the caller checks); ones outside are clamped to the border cells.
    pub fn rebuild(&mut self, positions: &[DVec2]) {
        let n_cells = self.columns * self.rows;
        let mut cell_of = std::mem::take(&mut self.cell_of);
        cell_of.clear();
        cell_of.extend(positions.iter().map(|p| {
            let (line, along, per_line, _) = self.cell_coords(*p);
            (line * per_line + along) as u32
        }));
        self.cell_of = cell_of;
        self.cell_start.clear();
        self.cell_start.resize(n_cells + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        let mut fill = self.cell_start.clone();
        self.sorted.clear();
        self.sorted.resize(positions.len(), 0);
        self.sorted_positions.clear();
        self.sorted_positions.resize(positions.len(), DVec2::ZERO);
        self.slot_of.clear();
        self.slot_of.resize(positions.len(), 0);
        for (i, &c) in self.cell_of.iter().enumerate() {
            let slot = fill[c as usize];
            self.sorted[slot] = i as u32;
            self.sorted_positions[slot] = positions[i];
            self.slot_of[i] = slot as u32;
            fill[c as usize] += 1;
        }
    }

    /// Particle indices in cell order (cells line by line, ascending index
    /// within a cell): a spatially coherent ordering.
    pub fn sorted(&self) -> &[u32] {
        &self.sorted
    }

    /// Appends to `out` every particle `j != i` within `radius` of
    /// particle `i`'s position at the last [`Self::rebuild`], in cell order
    /// (that of [`Self::sorted`]).
    ///
    /// Branch-free, in two loops over each batch of candidates: the first
    /// tests them all into flags, the second writes every candidate and
    /// advances the row's length only past the flagged ones. About two in
    /// three candidates are rejected; in a disordered flow (a dam break, a
    /// splash) in no pattern the branch predictor learns, and a branch per
    /// candidate cost about 40 % of the neighbour search there. Testing and
    /// writing in one loop stalled instead on a still lattice on an AMD
    /// EPYC, where each position's load waited on the store before it (1.8×
    /// the branchy form's time there); the flags keep the loads clear of the
    /// stores (docs/benchmarks.md). The candidates' positions (and reaches)
    /// are read in cell order, from contiguous memory.
    ///
    /// With `extra` (in cell order, as [`Self::sorted`]), a pair `(i, j)`
    /// counts within `radius + max(extra_i, extra_j)` instead (body
    /// segments reach half their length further than their particle,
    /// [`super::operators::Segments`]).
    #[inline]
    fn push_near(&self, i: usize, radius: f64, extra: Option<&[f64]>, out: &mut Vec<u32>) {
        let slot = self.slot_of[i] as usize;
        let p = self.sorted_positions[slot];
        let r2 = radius * radius;
        let (line, along, per_line, lines) = self.cell_coords(p);
        let a0 = along.saturating_sub(1);
        let a1 = (along + 1).min(per_line - 1);
        let own = extra.map_or(0.0, |e| e[slot]);
        // Each batch writes its flags before reading them; zeroed once per
        // particle rather than once per cell line (a 512-byte memset each).
        let mut flags = [0usize; BATCH];
        for l in line.saturating_sub(1)..=(line + 1).min(lines - 1) {
            let first = l * per_line;
            let range = self.cell_start[first + a0]..self.cell_start[first + a1 + 1];
            let candidates = &self.sorted[range.clone()];
            let at = &self.sorted_positions[range.clone()];
            // Every candidate is written at the end of the kept ones and
            // kept by advancing past it, so the slots need no zeroing first
            // (a `resize` here and the flags above, zeroed per cell line,
            // were 2-3 % of the 45° drop in memset; docs/benchmarks.md).
            out.reserve(candidates.len());
            let kept_before = out.len();
            let slots = &mut out.spare_capacity_mut()[..candidates.len()];
            let mut len = 0;
            for (b, (js, xs)) in candidates.chunks(BATCH).zip(at.chunks(BATCH)).enumerate() {
                match extra {
                    None => {
                        for ((f, &j), &x) in flags.iter_mut().zip(js).zip(xs) {
                            *f = usize::from(((x - p).length_squared() < r2) & (j as usize != i));
                        }
                    }
                    Some(extra) => {
                        let more = &extra[range.start + b * BATCH..];
                        for (((f, &j), &x), &m) in flags.iter_mut().zip(js).zip(xs).zip(more) {
                            let reach = radius + own.max(m);
                            *f = usize::from(
                                ((x - p).length_squared() < reach * reach) & (j as usize != i),
                            );
                        }
                    }
                }
                for (&j, &f) in js.iter().zip(&flags) {
                    slots[len].write(j);
                    len += f;
                }
            }
            // SAFETY: `len` only ever advances past a slot just written, so
            // the first `len` slots past `kept_before` are initialised, and
            // `len <= candidates.len()` lies within the reserved capacity.
            unsafe { out.set_len(kept_before + len) };
        }
    }

    /// Builds the CSR neighbour list of every particle within `radius` (m,
    /// not above the cell size) at the positions of the last
    /// [`Self::rebuild`], in parallel, each row in cell order.
    pub fn neighbour_list(&self, radius: f64, list: &mut NeighbourList) {
        self.neighbour_list_of(radius, None, |_| true, list);
    }

    /// As [`Self::neighbour_list`], but rows of particles where `wanted(i)` is
    /// false are left empty (they still appear as others' neighbours), and
    /// with `extra` each particle reaches that much further (m; a pair
    /// counts within `radius + max(extra_i, extra_j)`, which must not
    /// exceed the cell size).
    pub fn neighbour_list_of(
        &self,
        radius: f64,
        extra: Option<&[f64]>,
        wanted: impl Fn(usize) -> bool + Sync,
        list: &mut NeighbourList,
    ) {
        debug_assert!(
            radius + extra.map_or(0.0, |e| e.iter().cloned().fold(0.0, f64::max))
                <= self.cell_size * (1.0 + 1e-12)
        );
        let extra: Option<Vec<f64>> =
            extra.map(|e| self.sorted.iter().map(|&j| e[j as usize]).collect());
        // One distance pass.
        list.fill_rows(self.sorted.len(), 64, |i, indices| {
            if wanted(i) {
                self.push_near(i, radius, extra.as_deref(), indices);
            }
        });
    }
}

/// The O(N²) reference search: the neighbours of every particle within
/// `radius`, ascending. For tests of the grid search.
pub fn brute_force_neighbours(positions: &[DVec2], radius: f64) -> Vec<Vec<u32>> {
    let r2 = radius * radius;
    (0..positions.len())
        .map(|i| {
            (0..positions.len())
                .filter(|&j| j != i && (positions[j] - positions[i]).length_squared() < r2)
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}

/// Unit tests' neighbour search: a grid over `[-1, 1]²` m with cells of
/// `radius` (m), rebuilt for `positions`, and the neighbour list at `radius`.
#[cfg(test)]
pub(crate) fn grid_and_list_for_test(
    positions: &[DVec2],
    radius: f64,
) -> (CellGrid, NeighbourList) {
    let mut grid = CellGrid::new(
        Aabb {
            min: DVec2::splat(-1.0),
            max: DVec2::splat(1.0),
        },
        radius,
    );
    grid.rebuild(positions);
    let mut list = NeighbourList::default();
    grid.neighbour_list(radius, &mut list);
    (grid, list)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random cloud (SplitMix64), to avoid a `rand` dependency.
    fn cloud(n: usize, size: f64) -> Vec<DVec2> {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| DVec2::new(next() * size, next() * size))
            .collect()
    }

    fn sorted(row: &[u32]) -> Vec<u32> {
        let mut v = row.to_vec();
        v.sort_unstable();
        v
    }

    #[test]
    fn rows_follow_the_cell_order() {
        let positions = cloud(500, 1.0);
        let domain = Aabb {
            min: DVec2::ZERO,
            max: DVec2::splat(1.0),
        };
        let mut grid = CellGrid::new(domain, 0.1);
        grid.rebuild(&positions);
        let mut rank = vec![0; positions.len()];
        for (r, &i) in grid.sorted().iter().enumerate() {
            rank[i as usize] = r;
        }
        let mut list = NeighbourList::default();
        grid.neighbour_list(0.1, &mut list);
        for i in 0..positions.len() {
            let ranks: Vec<usize> = list.of(i).iter().map(|&j| rank[j as usize]).collect();
            assert!(
                ranks.windows(2).all(|w| w[0] < w[1]),
                "row {i} not in cell order"
            );
        }
    }

    /// The search with reaches (a body's segment particles reach further),
    /// dense enough that a row of cells holds several batches.
    #[test]
    fn grid_search_with_reaches_equals_brute_force() {
        let positions = cloud(2000, 1.0);
        let radius = 0.1;
        let extra: Vec<f64> = (0..positions.len())
            .map(|i| if i % 7 == 0 { 0.05 } else { 0.0 })
            .collect();
        let domain = Aabb {
            min: DVec2::ZERO,
            max: DVec2::splat(1.0),
        };
        let mut grid = CellGrid::new(domain, radius + 0.05);
        grid.rebuild(&positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list_of(radius, Some(&extra), |_| true, &mut list);
        // Pairs only a reach admits: beyond `radius`.
        let mut reached = 0;
        for (i, &p) in positions.iter().enumerate() {
            let expected: Vec<u32> = (0..positions.len())
                .filter(|&j| {
                    let reach = radius + extra[i].max(extra[j]);
                    j != i && (positions[j] - p).length_squared() < reach * reach
                })
                .map(|j| j as u32)
                .collect();
            reached += expected
                .iter()
                .filter(|&&j| (positions[j as usize] - p).length() >= radius)
                .count();
            assert_eq!(sorted(list.of(i)), expected, "particle {i}");
        }
        assert!(
            reached > 100,
            "the test must have pairs only a reach admits"
        );
    }

    #[test]
    fn grid_search_equals_brute_force() {
        // At 0.2 a row of cells holds about 360 candidates: several of the
        // search's batches.
        for radius in [0.04, 0.2] {
            let positions = cloud(3000, 1.0);
            let domain = Aabb {
                min: DVec2::ZERO,
                max: DVec2::splat(1.0),
            };
            let mut grid = CellGrid::new(domain, radius);
            grid.rebuild(&positions);
            let mut list = NeighbourList::default();
            grid.neighbour_list(radius, &mut list);
            let oracle = brute_force_neighbours(&positions, radius);
            assert_eq!(list.len(), positions.len());
            let mut total = 0;
            for (i, expected) in oracle.iter().enumerate() {
                assert_eq!(
                    sorted(list.of(i)),
                    *expected,
                    "particle {i} at radius {radius}"
                );
                total += expected.len();
            }
            assert!(
                total > 10 * positions.len(),
                "the test cloud must have neighbours"
            );
        }
    }

    /// A cloud, its list within 0.06 and that list cut to 0.03 (the
    /// short radius is returned too).
    fn cut_cloud() -> (Vec<DVec2>, f64, NeighbourList, NeighbourList) {
        let positions = cloud(2000, 1.0);
        let (long, short) = (0.06, 0.03);
        let (_, list) = grid_and_list_for_test(&positions, long);
        let mut cut = NeighbourList::default();
        list.within(&positions, short, None, &mut cut);
        (positions, short, list, cut)
    }

    /// The pairs within a smaller radius, kept in the larger list's order:
    /// the brute-force answer, and with `extra` the wider reach.
    #[test]
    fn a_list_cut_to_a_smaller_radius_keeps_its_order() {
        let (positions, short, list, mut cut) = cut_cloud();
        let oracle = brute_force_neighbours(&positions, short);
        assert_eq!(cut.len(), positions.len());
        for (i, expected) in oracle.iter().enumerate() {
            let kept: Vec<u32> = list
                .of(i)
                .iter()
                .copied()
                .filter(|j| expected.contains(j))
                .collect();
            assert_eq!(cut.of(i), kept.as_slice(), "particle {i}");
        }
        // Every tenth particle reaching 0.01 further.
        let extra: Vec<f64> = (0..positions.len())
            .map(|i| if i % 10 == 0 { 0.01 } else { 0.0 })
            .collect();
        list.within(&positions, short, Some(&extra), &mut cut);
        for i in 0..positions.len() {
            let expected: Vec<u32> = list
                .of(i)
                .iter()
                .copied()
                .filter(|&j| {
                    let reach = short + extra[i].max(extra[j as usize]);
                    (positions[j as usize] - positions[i]).length() < reach
                })
                .collect();
            assert_eq!(cut.of(i), expected.as_slice(), "particle {i}");
        }
    }

    /// An operator of the smaller radius sums the same pairs in the same
    /// order over the cut list: the same bits.
    #[test]
    fn an_operator_over_the_cut_list_gives_the_same_bits() {
        use crate::mps::operators::{Segments, number_density};
        let (positions, short, list, cut) = cut_cloud();
        let density = |l: &NeighbourList| {
            let mut n = vec![0.0; positions.len()];
            number_density(&positions, l, short, Segments::NONE, |_| true, &mut n);
            n
        };
        let (full, fewer) = (density(&list), density(&cut));
        assert!(full.iter().any(|&n| n > 0.0));
        for (i, (a, b)) in full.iter().zip(&fewer).enumerate() {
            assert_eq!(a.to_bits(), b.to_bits(), "particle {i}");
        }
    }

    #[test]
    fn smaller_radius_than_cell_and_lattice_points_on_cell_edges() {
        // A lattice whose points sit exactly on cell boundaries.
        let l0 = 0.01;
        let positions: Vec<DVec2> = (0..40)
            .flat_map(|i| (0..30).map(move |j| DVec2::new(i as f64 * l0, j as f64 * l0)))
            .collect();
        let domain = Aabb {
            min: DVec2::ZERO,
            max: DVec2::new(0.4, 0.3),
        };
        let mut grid = CellGrid::new(domain, 4.0 * l0);
        grid.rebuild(&positions);
        let mut list = NeighbourList::default();
        grid.neighbour_list(2.1 * l0, &mut list);
        let oracle = brute_force_neighbours(&positions, 2.1 * l0);
        for (i, expected) in oracle.iter().enumerate() {
            assert_eq!(sorted(list.of(i)), *expected, "particle {i}");
        }
    }
}
