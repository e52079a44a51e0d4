//! 6×6 symmetric linear algebra for the damped least-squares step, on plain arrays: an LDL^T
//! factorisation (no square roots) of J J^T + lambda^2 I. nalgebra's generic `Cholesky` on a
//! `Matrix6` measured ~90 ns here; this loop is a fraction of that, and it sits on the 1 kHz path.

use nalgebra::Vector6;

/// Lower triangle (row >= column) of a symmetric 6×6 matrix; the upper part is unused.
pub(crate) type Sym6 = [[f64; 6]; 6];

/// Lower triangle of J J^T from the Jacobian's columns.
#[inline]
pub(crate) fn jjt_lower(cols: &[Vector6<f64>]) -> Sym6 {
    let mut a = [[0.0; 6]; 6];
    for c in cols {
        let c: &[f64; 6] = &c.data.0[0];
        for (i, row) in a.iter_mut().enumerate() {
            let ci = c[i];
            // Rows are filled up to an even length (one entry past the diagonal on even rows,
            // which is in the unused upper part) so the products pair up into SIMD lanes.
            let len = (i + 2) & !1;
            for (aij, cj) in row[..len].iter_mut().zip(&c[..len]) {
                *aij += ci * cj;
            }
        }
    }
    a
}

#[inline]
pub(crate) fn trace(a: &Sym6) -> f64 {
    (0..6).map(|i| a[i][i]).sum()
}

/// A = L D L^T with unit lower-triangular L (strict lower part of `l`), D^-1 in `d_inv`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ldlt6 {
    l: Sym6,
    d_inv: [f64; 6],
    /// L D (strict lower part), the factorisation's working values.
    ld: Sym6,
}

impl Ldlt6 {
    pub(crate) const ZERO: Ldlt6 = Ldlt6 {
        l: [[0.0; 6]; 6],
        d_inv: [0.0; 6],
        ld: [[0.0; 6]; 6],
    };

    /// Factors A + shift I into `self` (in place: no copy of A, nothing returned by value);
    /// false when it is not positive definite (or not finite), and `self` is then garbage.
    #[inline]
    pub(crate) fn factor(&mut self, a: &Sym6, shift: f64) -> bool {
        let f = self;
        // One call per column with the column as a constant, so every loop is fully unrolled.
        factor_column::<0>(f, a, shift)
            && factor_column::<1>(f, a, shift)
            && factor_column::<2>(f, a, shift)
            && factor_column::<3>(f, a, shift)
            && factor_column::<4>(f, a, shift)
            && factor_column::<5>(f, a, shift)
    }

    #[inline]
    pub(crate) fn solve(&self, b: &[f64; 6]) -> [f64; 6] {
        let (l, mut y) = (&self.l, *b);
        forward_row::<1>(l, &mut y);
        forward_row::<2>(l, &mut y);
        forward_row::<3>(l, &mut y);
        forward_row::<4>(l, &mut y);
        forward_row::<5>(l, &mut y);
        for (yi, di) in y.iter_mut().zip(&self.d_inv) {
            *yi *= di;
        }
        backward_row::<4>(l, &mut y);
        backward_row::<3>(l, &mut y);
        backward_row::<2>(l, &mut y);
        backward_row::<1>(l, &mut y);
        backward_row::<0>(l, &mut y);
        y
    }
}

/// Column J of L D and D^-1 (and row J of L), from the columns before it. Working on L D
/// rather than L keeps the division out of the products: between one column's division and
/// the next's there is one multiplication and one subtraction.
#[inline(always)]
fn factor_column<const J: usize>(f: &mut Ldlt6, a: &Sym6, shift: f64) -> bool {
    let (l, ld, d_inv) = (&mut f.l, &mut f.ld, &mut f.d_inv);
    // d_J = a_JJ - sum_k (L D)_Jk^2 / d_k.
    let mut dj = a[J][J] + shift;
    for k in 0..J {
        dj -= (ld[J][k] * ld[J][k]) * d_inv[k];
    }
    // Not positive definite, or not finite.
    if dj.is_nan() || dj <= 0.0 {
        return false;
    }
    d_inv[J] = 1.0 / dj;
    // Row J of L, then (L D)_iJ = a_iJ - sum_k (L D)_ik L_Jk below the diagonal.
    for k in 0..J {
        l[J][k] = ld[J][k] * d_inv[k];
    }
    for i in J + 1..6 {
        let mut s = a[i][J];
        for k in 0..J {
            s -= ld[i][k] * l[J][k];
        }
        ld[i][J] = s;
    }
    true
}

/// y_I -= sum_k<I L_Ik y_k (forward substitution, row I).
#[inline(always)]
fn forward_row<const I: usize>(l: &Sym6, y: &mut [f64; 6]) {
    for k in 0..I {
        y[I] -= l[I][k] * y[k];
    }
}

/// y_I -= sum_k>I L_kI y_k (back substitution with L^T, row I).
#[inline(always)]
fn backward_row<const I: usize>(l: &Sym6, y: &mut [f64; 6]) {
    for k in I + 1..6 {
        y[I] -= l[k][I] * y[k];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ldlt_solves_a_random_spd_system() {
        // A = M M^T + I from a fixed M; check A x = b for the solved x.
        let cols: Vec<Vector6<f64>> = (0..7)
            .map(|j| Vector6::from_fn(|i, _| ((i * 5 + j * 3) % 7) as f64 * 0.3 - 0.8))
            .collect();
        let mut a = jjt_lower(&cols);
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += 1.0;
        }
        let b = [1.0, -2.0, 0.5, 0.0, 3.0, -1.0];
        let mut f = Ldlt6::ZERO;
        assert!(f.factor(&a, 0.0));
        let x = f.solve(&b);
        for i in 0..6 {
            let mut ax = 0.0;
            for j in 0..6 {
                let aij = if j <= i { a[i][j] } else { a[j][i] };
                ax += aij * x[j];
            }
            assert!((ax - b[i]).abs() < 1e-12, "row {i}: {ax} vs {}", b[i]);
        }
        let mut indefinite = a;
        indefinite[2][2] = -1.0;
        assert!(!f.factor(&indefinite, 0.0));
    }
}
