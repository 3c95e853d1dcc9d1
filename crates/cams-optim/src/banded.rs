//! Symmetric block-banded matrices and their Cholesky solve.
//!
//! The Gauss-Newton matrix of a motion couples a frame only with its two neighbours on
//! each side (velocity and acceleration terms), so it is block-banded with bandwidth two.
//! Factoring it block by block costs `O(T d^3)` instead of `O((T d)^3)`.

// Dense kernels over small fixed blocks read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::vars::{NUM_VARS, Vars};

/// One `d x d` block, row-major.
pub type Block = [[f64; NUM_VARS]; NUM_VARS];

const ZERO_BLOCK: Block = [[0.0; NUM_VARS]; NUM_VARS];

/// A symmetric matrix of `n x n` blocks, nonzero only within two blocks of the diagonal;
/// the lower half is stored: `diag[f] = H(f, f)`, `sub1[f] = H(f, f - 1)`, `sub2[f] = H(f, f - 2)`.
#[derive(Clone, Debug)]
pub struct BlockBanded {
    pub(crate) diag: Vec<Block>,
    pub(crate) sub1: Vec<Block>,
    pub(crate) sub2: Vec<Block>,
}

/// The matrix is not positive definite (a pivot block failed to factor).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NotPositiveDefinite {
    /// The block row where factoring failed.
    pub block: usize,
}

impl BlockBanded {
    /// The zero matrix of `n` block rows.
    pub fn zeros(n: usize) -> Self {
        Self {
            diag: vec![ZERO_BLOCK; n],
            sub1: vec![ZERO_BLOCK; n],
            sub2: vec![ZERO_BLOCK; n],
        }
    }

    /// Number of block rows.
    pub fn len(&self) -> usize {
        self.diag.len()
    }

    /// Whether the matrix has no blocks.
    pub fn is_empty(&self) -> bool {
        self.diag.is_empty()
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        for b in self.diag.iter_mut().chain(&mut self.sub1).chain(&mut self.sub2) {
            *b = ZERO_BLOCK;
        }
    }

    /// Mirrors the diagonal blocks' lower triangles into their upper halves (sinks fill
    /// only the lower half; [`BlockBanded::mul`] reads both).
    pub fn symmetrize_diagonal(&mut self) {
        for d in &mut self.diag {
            for i in 0..NUM_VARS {
                for j in 0..i {
                    d[j][i] = d[i][j];
                }
            }
        }
    }

    /// Mutable access to block `(row, col)` with `col` in `row - 2 ..= row`.
    pub fn block_mut(&mut self, row: usize, col: usize) -> &mut Block {
        match row - col {
            0 => &mut self.diag[row],
            1 => &mut self.sub1[row],
            2 => &mut self.sub2[row],
            _ => panic!("block ({row}, {col}) is outside the band"),
        }
    }

    /// Adds `value` at scalar position `(row_block, a)`, `(col_block, b)` (lower half).
    pub fn add(&mut self, row_block: usize, a: usize, col_block: usize, b: usize, value: f64) {
        self.block_mut(row_block, col_block)[a][b] += value;
    }

    /// The product `H x` of the full symmetric matrix.
    pub fn mul(&self, x: &[Vars]) -> Vec<Vars> {
        let n = self.len();
        let mut out = vec![[0.0; NUM_VARS]; n];
        for f in 0..n {
            mat_vec_add(&self.diag[f], &x[f], &mut out[f]);
            for (k, blocks) in [(1, &self.sub1), (2, &self.sub2)] {
                if f >= k {
                    mat_vec_add(&blocks[f], &x[f - k], &mut out[f]);
                    mat_t_vec_add(&blocks[f], &x[f], &mut out[f - k]);
                }
            }
        }
        out
    }

    /// Solves `H x = b` by a block Cholesky factorization `H = L L^T` that keeps the band.
    pub fn solve(&self, b: &[Vars]) -> Result<Vec<Vars>, NotPositiveDefinite> {
        let mut factor = self.clone();
        let mut x = b.to_vec();
        factor.factor_and_solve(&mut x)?;
        Ok(x)
    }

    /// Solves `H x = b` in place: the matrix is overwritten by its Cholesky factor `L`
    /// (same band: `diag` lower triangular, `sub1 = L(f, f-1)`, `sub2 = L(f, f-2)`) and
    /// `b` by `x`. Allocates nothing, for solvers that solve many systems of one size.
    pub fn factor_and_solve(&mut self, b: &mut [Vars]) -> Result<(), NotPositiveDefinite> {
        let n = self.len();
        for f in 0..n {
            if f >= 2 {
                // L(f,f-2) L(f-2,f-2)^T = H(f,f-2).
                solve_right_lower_t(&self.diag[f - 2], &mut self.sub2[f]);
            }
            if f >= 1 {
                // L(f,f-1) L(f-1,f-1)^T = H(f,f-1) - L(f,f-2) L(f-1,f-2)^T.
                if f >= 2 {
                    let (before, from_f) = self.sub1.split_at_mut(f);
                    sub_mul_t(&self.sub2[f], &before[f - 1], &mut from_f[0]);
                }
                solve_right_lower_t(&self.diag[f - 1], &mut self.sub1[f]);
            }
            let d = &mut self.diag[f];
            if f >= 1 {
                sub_mul_t_sym(&self.sub1[f], d);
            }
            if f >= 2 {
                sub_mul_t_sym(&self.sub2[f], d);
            }
            cholesky_in_place(d).map_err(|()| NotPositiveDefinite { block: f })?;
        }
        // Forward: L y = b.
        for f in 0..n {
            let mut r = b[f];
            if f >= 1 {
                mat_vec_sub(&self.sub1[f], &b[f - 1], &mut r);
            }
            if f >= 2 {
                mat_vec_sub(&self.sub2[f], &b[f - 2], &mut r);
            }
            forward_lower(&self.diag[f], &mut r);
            b[f] = r;
        }
        // Backward: L^T x = y.
        for f in (0..n).rev() {
            let mut r = b[f];
            if f + 1 < n {
                mat_t_vec_sub(&self.sub1[f + 1], &b[f + 1], &mut r);
            }
            if f + 2 < n {
                mat_t_vec_sub(&self.sub2[f + 2], &b[f + 2], &mut r);
            }
            backward_lower_t(&self.diag[f], &mut r);
            b[f] = r;
        }
        Ok(())
    }
}

fn mat_vec_add(m: &Block, x: &Vars, out: &mut Vars) {
    for (o, row) in out.iter_mut().zip(m) {
        *o += dot(row, x);
    }
}

fn mat_vec_sub(m: &Block, x: &Vars, out: &mut Vars) {
    for (o, row) in out.iter_mut().zip(m) {
        *o -= dot(row, x);
    }
}

fn mat_t_vec_add(m: &Block, x: &Vars, out: &mut Vars) {
    for (row, xi) in m.iter().zip(x) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v * xi;
        }
    }
}

fn mat_t_vec_sub(m: &Block, x: &Vars, out: &mut Vars) {
    for (row, xi) in m.iter().zip(x) {
        for (o, v) in out.iter_mut().zip(row) {
            *o -= v * xi;
        }
    }
}

/// A dot product with four independent sums, so that it vectorizes (a single running sum
/// is a dependency chain the compiler may not reorder).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        for k in 0..4 {
            acc[k] += a[4 * c + k] * b[4 * c + k];
        }
    }
    let mut sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for k in 4 * chunks..n {
        sum += a[k] * b[k];
    }
    sum
}

/// `m -= a b^T`.
fn sub_mul_t(a: &Block, b: &Block, m: &mut Block) {
    for (mi, ai) in m.iter_mut().zip(a) {
        for (mij, bj) in mi.iter_mut().zip(b) {
            *mij -= dot(ai, bj);
        }
    }
}

/// `m -= a a^T`, lower triangle only (the factorization reads no more).
fn sub_mul_t_sym(a: &Block, m: &mut Block) {
    for i in 0..NUM_VARS {
        for j in 0..=i {
            m[i][j] -= dot(&a[i], &a[j]);
        }
    }
}

/// The lower Cholesky factor of a symmetric block (lower triangle read), in place.
fn cholesky_in_place(m: &mut Block) -> Result<(), ()> {
    for j in 0..NUM_VARS {
        let d = m[j][j] - dot(&m[j][..j], &m[j][..j]);
        if d <= 0.0 || !d.is_finite() {
            return Err(());
        }
        let d = d.sqrt();
        m[j][j] = d;
        let (upper, lower) = m.split_at_mut(j + 1);
        let row_j = &upper[j];
        for row_i in lower.iter_mut() {
            row_i[j] = (row_i[j] - dot(&row_i[..j], &row_j[..j])) / d;
        }
        upper[j][j + 1..].fill(0.0);
    }
    Ok(())
}

/// `x <- x L^{-T}` for lower-triangular `l` (each row of `x` solves `L y = x_row`).
fn solve_right_lower_t(l: &Block, x: &mut Block) {
    for row in x.iter_mut() {
        forward_lower(l, row);
    }
}

/// `r <- L^{-1} r`.
fn forward_lower(l: &Block, r: &mut Vars) {
    for i in 0..NUM_VARS {
        r[i] = (r[i] - dot(&l[i][..i], &r[..i])) / l[i][i];
    }
}

/// `r <- L^{-T} r`.
fn backward_lower_t(l: &Block, r: &mut Vars) {
    for i in (0..NUM_VARS).rev() {
        let mut s = r[i];
        for k in i + 1..NUM_VARS {
            s -= l[k][i] * r[k];
        }
        r[i] = s / l[i][i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random symmetric positive definite band matrix from a deterministic generator.
    fn random_band(n: usize, seed: u64) -> BlockBanded {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut h = BlockBanded::zeros(n);
        // H = sum of rank-one terms over rows touching up to three consecutive blocks, plus
        // a small ridge: positive definite with the band's pattern.
        for f in 0..n {
            for _ in 0..40 {
                let first = f.saturating_sub(2);
                let row: Vec<(usize, usize, f64)> = (first..=f)
                    .flat_map(|b| (0..NUM_VARS).map(move |a| (b, a)))
                    .map(|(b, a)| (b, a, next()))
                    .collect();
                for &(bi, ai, vi) in &row {
                    for &(bj, aj, vj) in &row {
                        if bj < bi || (bj == bi && aj <= ai) {
                            h.add(bi, ai, bj, aj, vi * vj);
                        }
                    }
                }
            }
            for a in 0..NUM_VARS {
                h.diag[f][a][a] += 1e-3;
            }
        }
        h.symmetrize_diagonal();
        h
    }

    #[test]
    fn solve_inverts_mul() {
        for n in [1, 2, 3, 7] {
            let h = random_band(n, n as u64);
            let x: Vec<Vars> = (0..n)
                .map(|f| std::array::from_fn(|a| ((f * 31 + a * 7) % 11) as f64 - 5.0))
                .collect();
            let b = h.mul(&x);
            let solved = h.solve(&b).unwrap();
            let err = solved
                .iter()
                .flatten()
                .zip(x.iter().flatten())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-8, "n = {n}: error {err}");
        }
    }

    #[test]
    fn indefinite_is_reported() {
        let mut h = BlockBanded::zeros(2);
        for a in 0..NUM_VARS {
            h.diag[0][a][a] = 1.0;
            h.diag[1][a][a] = if a == 5 { -1.0 } else { 1.0 };
        }
        let b = vec![[1.0; NUM_VARS]; 2];
        assert_eq!(h.solve(&b).unwrap_err(), NotPositiveDefinite { block: 1 });
    }
}
