//! Non-negative least squares by the Lawson-Hanson active-set method.

/// A dense matrix stored column by column (`rows` numbers per column).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Columns {
    /// Rows per column.
    pub rows: usize,
    /// The columns' numbers, one column after another.
    pub data: Vec<f64>,
}

impl Columns {
    /// An empty matrix with `rows` rows.
    pub fn new(rows: usize) -> Self {
        Self { rows, data: Vec::new() }
    }

    /// Appends a column (its length must be `rows`).
    pub fn push(&mut self, column: &[f64]) {
        debug_assert_eq!(column.len(), self.rows);
        self.data.extend_from_slice(column);
    }

    /// Number of columns.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.rows).unwrap_or(0)
    }

    /// Whether there are no columns.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Column `j`.
    pub fn column(&self, j: usize) -> &[f64] {
        &self.data[j * self.rows..(j + 1) * self.rows]
    }
}

/// The solution of `min |A x - b|` subject to `x >= 0`.
#[derive(Clone, Debug, PartialEq)]
pub struct NnlsSolution {
    /// The coefficients, all non-negative.
    pub x: Vec<f64>,
    /// `|A x - b|`.
    pub residual: f64,
    /// Iterations of the outer loop.
    pub iterations: usize,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Least squares on the chosen columns by the normal equations with Cholesky (the
/// passive set is at most a handful of columns: its size never exceeds the rank).
fn solve_passive(a: &Columns, b: &[f64], passive: &[usize]) -> Option<Vec<f64>> {
    let k = passive.len();
    let mut g = vec![0.0; k * k];
    let mut rhs = vec![0.0; k];
    for (i, &pi) in passive.iter().enumerate() {
        rhs[i] = dot(a.column(pi), b);
        for (j, &pj) in passive.iter().enumerate().take(i + 1) {
            let v = dot(a.column(pi), a.column(pj));
            g[i * k + j] = v;
            g[j * k + i] = v;
        }
    }
    // Cholesky with a tiny relative ridge so near-dependent columns stay solvable.
    let scale = (0..k).map(|i| g[i * k + i]).fold(0.0f64, f64::max).max(1e-300);
    for i in 0..k {
        g[i * k + i] += 1e-12 * scale;
    }
    let mut l = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..=i {
            let s: f64 = g[i * k + j] - (0..j).map(|p| l[i * k + p] * l[j * k + p]).sum::<f64>();
            if i == j {
                if s <= 0.0 {
                    return None;
                }
                l[i * k + i] = s.sqrt();
            } else {
                l[i * k + j] = s / l[j * k + j];
            }
        }
    }
    let mut y = vec![0.0; k];
    for i in 0..k {
        y[i] = (rhs[i] - (0..i).map(|p| l[i * k + p] * y[p]).sum::<f64>()) / l[i * k + i];
    }
    let mut z = vec![0.0; k];
    for i in (0..k).rev() {
        z[i] = (y[i] - (i + 1..k).map(|p| l[p * k + i] * z[p]).sum::<f64>()) / l[i * k + i];
    }
    Some(z)
}

/// The matrix row by row (`rows` runs of one number per column), so that the gradient is
/// `rows` passes over contiguous numbers (vectorized) instead of a dot per column.
fn rows_of(a: &Columns) -> Vec<f64> {
    let n = a.len();
    let mut by_row = vec![0.0; a.rows * n];
    for (j, column) in a.data.chunks_exact(a.rows.max(1)).enumerate().take(n) {
        for (i, v) in column.iter().enumerate() {
            by_row[i * n + j] = *v;
        }
    }
    by_row
}

/// `w = A^T r` from [`rows_of`]: each entry sums its column's products in row order from
/// -0.0, as [`dot`] does, so it is the same to the bit.
fn gradient(by_row: &[f64], r: &[f64], w: &mut [f64]) {
    w.fill(-0.0);
    for (row, ri) in by_row.chunks_exact(w.len().max(1)).zip(r) {
        for (wj, v) in w.iter_mut().zip(row) {
            *wj += v * ri;
        }
    }
}

/// The column that enters: the largest gradient among the inactive columns, the last of
/// equal maxima in the total order (as `Iterator::max_by` with `total_cmp` picks).
fn entering(w: &[f64], in_passive: &[bool]) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (j, (&wj, passive)) in w.iter().zip(in_passive).enumerate() {
        // `total_cmp` decides only between equal numbers (signed zeros) and NaNs.
        let at_least = |m: f64| match wj.partial_cmp(&m) {
            Some(order) if order.is_ne() => order.is_gt(),
            _ => wj.total_cmp(&m).is_ge(),
        };
        if !passive && best.is_none_or(|(_, m)| at_least(m)) {
            best = Some((j, wj));
        }
    }
    best
}

/// Solves `min |A x - b|, x >= 0` (Lawson & Hanson 1974, chapter 23). `tolerance` is the
/// gradient threshold for optimality, relative to the problem's scale.
pub fn nnls(a: &Columns, b: &[f64], tolerance: f64) -> NnlsSolution {
    let n = a.len();
    let mut x = vec![0.0; n];
    let mut passive: Vec<usize> = Vec::new();
    let mut in_passive = vec![false; n];
    let scale = dot(b, b).sqrt().max(1e-300) * a.data.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-300);
    let max_iterations = 3 * n + 30;
    let mut residual: Vec<f64> = b.to_vec();
    let by_row = rows_of(a);
    let mut w = vec![0.0; n];
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        // Gradient w = A^T (b - A x); the most promising inactive column enters.
        gradient(&by_row, &residual, &mut w);
        let best = entering(&w, &in_passive);
        let Some((enter, w)) = best else { break };
        if w <= tolerance * scale {
            break;
        }
        passive.push(enter);
        in_passive[enter] = true;
        // Inner loop: keep the passive solution feasible.
        loop {
            let Some(z) = solve_passive(a, b, &passive) else {
                // Dependent column: drop the newcomer and stop growing along it.
                passive.pop();
                in_passive[enter] = false;
                break;
            };
            if z.iter().all(|v| *v > 0.0) {
                for (&j, v) in passive.iter().zip(&z) {
                    x[j] = *v;
                }
                break;
            }
            // Step toward z until a coefficient hits zero, then drop those columns.
            let mut alpha = f64::INFINITY;
            for (&j, v) in passive.iter().zip(&z) {
                if *v <= 0.0 {
                    alpha = alpha.min(x[j] / (x[j] - v));
                }
            }
            for (&j, v) in passive.iter().zip(&z) {
                x[j] += alpha * (v - x[j]);
            }
            let keep: Vec<usize> = passive.iter().copied().filter(|j| x[*j] > 1e-15).collect();
            for &j in &passive {
                if !keep.contains(&j) {
                    x[j] = 0.0;
                    in_passive[j] = false;
                }
            }
            passive = keep;
            if passive.is_empty() {
                break;
            }
        }
        residual.copy_from_slice(b);
        for (j, xj) in x.iter().enumerate() {
            if *xj != 0.0 {
                for (r, aij) in residual.iter_mut().zip(a.column(j)) {
                    *r -= aij * xj;
                }
            }
        }
    }
    NnlsSolution {
        residual: dot(&residual, &residual).sqrt(),
        x,
        iterations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_wise_gradient_is_each_columns_dot_to_the_bit() {
        // Deterministic numbers of mixed signs and magnitudes, with exact and signed zeros.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            match state % 7 {
                0 => 0.0,
                1 => -0.0,
                _ => ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((state % 9) as i32 - 4),
            }
        };
        for (rows, cols) in [(12, 301), (6, 1), (1, 5), (7, 64)] {
            let mut a = Columns::new(rows);
            for _ in 0..cols {
                let column: Vec<f64> = (0..rows).map(|_| next()).collect();
                a.push(&column);
            }
            let r: Vec<f64> = (0..rows).map(|_| next()).collect();
            let mut w = vec![0.0; cols];
            gradient(&rows_of(&a), &r, &mut w);
            for (j, wj) in w.iter().enumerate() {
                assert_eq!(
                    wj.to_bits(),
                    dot(a.column(j), &r).to_bits(),
                    "column {j} of {rows} x {cols}"
                );
            }
        }
    }

    #[test]
    fn the_entering_column_is_the_last_maximum_in_the_total_order() {
        let pick = |w: &[f64], passive: &[bool]| {
            (0..w.len())
                .filter(|j| !passive[*j])
                .map(|j| (j, w[j]))
                .max_by(|p, q| p.1.total_cmp(&q.1))
                .map(|(j, _)| j)
        };
        let cases: [&[f64]; 6] = [
            &[1.0, 3.0, 2.0, 3.0],
            &[0.0, -0.0, -0.0],
            &[-0.0, 0.0, -0.0],
            &[f64::NAN, 1.0, 2.0],
            &[-1.0, -f64::NAN, -2.0],
            &[-5.0, -4.0, -4.0, -6.0],
        ];
        for w in cases {
            for skip in 0..=w.len() {
                let passive: Vec<bool> = (0..w.len()).map(|j| j == skip).collect();
                assert_eq!(
                    entering(w, &passive).map(|(j, _)| j),
                    pick(w, &passive),
                    "{w:?} without {skip}"
                );
            }
        }
        assert_eq!(entering(&[1.0], &[true]), None);
    }

    fn matrix(rows: usize, cols: &[&[f64]]) -> Columns {
        let mut a = Columns::new(rows);
        for c in cols {
            a.push(c);
        }
        a
    }

    #[test]
    fn an_interior_solution_is_the_least_squares_one() {
        // A x = b has the positive solution x = (1, 2).
        let a = matrix(3, &[&[1.0, 0.0, 1.0], &[0.0, 1.0, 1.0]]);
        let s = nnls(&a, &[1.0, 2.0, 3.0], 1e-12);
        assert!((s.x[0] - 1.0).abs() < 1e-9 && (s.x[1] - 2.0).abs() < 1e-9, "{s:?}");
        assert!(s.residual < 1e-9);
    }

    #[test]
    fn a_constraint_becomes_active() {
        // Unconstrained least squares would give x2 < 0; NNLS clamps it to 0 and refits x1.
        let a = matrix(2, &[&[1.0, 0.0], &[1.0, 1.0]]);
        let b = [1.0, -1.0];
        let s = nnls(&a, &b, 1e-12);
        assert!(s.x[1] == 0.0 && (s.x[0] - 1.0).abs() < 1e-9, "{s:?}");
        assert!((s.residual - 1.0).abs() < 1e-9);
    }

    #[test]
    fn an_unreachable_target_leaves_the_right_residual() {
        // Only positive multiples of +e1 are available; b = -e1 + e2 is best met by 0.
        let a = matrix(2, &[&[1.0, 0.0]]);
        let s = nnls(&a, &[-1.0, 1.0], 1e-12);
        assert_eq!(s.x, vec![0.0]);
        assert!((s.residual - 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn matches_brute_force_on_random_problems() {
        let mut seed = 12345u64;
        let mut rand = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..50 {
            let (m, n) = (4, 5);
            let cols: Vec<Vec<f64>> = (0..n).map(|_| (0..m).map(|_| rand()).collect()).collect();
            let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
            let a = matrix(m, &refs);
            let b: Vec<f64> = (0..m).map(|_| rand()).collect();
            let s = nnls(&a, &b, 1e-12);
            // Brute force: every subset of columns, unconstrained LS, keep the feasible best.
            let mut best = dot(&b, &b).sqrt();
            for mask in 1u32..(1 << n) {
                let subset: Vec<usize> = (0..n).filter(|j| mask & (1 << j) != 0).collect();
                if subset.len() > m {
                    continue;
                }
                if let Some(z) = solve_passive(&a, &b, &subset)
                    && z.iter().all(|v| *v >= 0.0)
                {
                    let mut r = b.clone();
                    for (&j, v) in subset.iter().zip(&z) {
                        for (ri, aij) in r.iter_mut().zip(a.column(j)) {
                            *ri -= aij * v;
                        }
                    }
                    best = best.min(dot(&r, &r).sqrt());
                }
            }
            assert!(s.x.iter().all(|v| *v >= 0.0));
            assert!(
                (s.residual - best).abs() < 1e-7,
                "nnls {} vs brute force {best}",
                s.residual
            );
        }
    }
}
