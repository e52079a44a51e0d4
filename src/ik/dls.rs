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

/// A = L D L^T with unit lower-triangular L (strict lower part of `l`; D on its diagonal).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ldlt6 {
    l: Sym6,
    d_inv: [f64; 6],
}

impl Ldlt6 {
    pub(crate) const ZERO: Ldlt6 = Ldlt6 {
        l: [[0.0; 6]; 6],
        d_inv: [0.0; 6],
    };

    /// Factors A + shift I into `self` (in place: no copy of A, nothing returned by value);
    /// false when it is not positive definite (or not finite), and `self` is then garbage.
    #[inline]
    pub(crate) fn factor(&mut self, a: &Sym6, shift: f64) -> bool {
        let (l, d) = (&mut self.l, &mut self.d_inv);
        // One call per column with the column as a constant, so every loop is fully unrolled.
        factor_column::<0>(l, d, a, shift)
            && factor_column::<1>(l, d, a, shift)
            && factor_column::<2>(l, d, a, shift)
            && factor_column::<3>(l, d, a, shift)
            && factor_column::<4>(l, d, a, shift)
            && factor_column::<5>(l, d, a, shift)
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

/// Column J of L and D (the diagonal of `l` holds D), from the columns before it.
#[inline(always)]
fn factor_column<const J: usize>(l: &mut Sym6, d_inv: &mut [f64; 6], a: &Sym6, shift: f64) -> bool {
    // Row J of L D, so that each product l_ik (l_Jk d_k) costs one multiplication.
    let mut ld = [0.0; J];
    for (k, v) in ld.iter_mut().enumerate() {
        *v = l[J][k] * l[k][k];
    }
    let mut dj = a[J][J] + shift;
    for (k, v) in ld.iter().enumerate() {
        dj -= l[J][k] * v;
    }
    // `!(dj > 0)` also rejects NaN.
    if !(dj > 0.0) {
        return false;
    }
    l[J][J] = dj;
    let inv = 1.0 / dj;
    d_inv[J] = inv;
    for i in J + 1..6 {
        let mut s = a[i][J];
        for (k, v) in ld.iter().enumerate() {
            s -= l[i][k] * v;
        }
        l[i][J] = s * inv;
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
