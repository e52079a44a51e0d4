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

/// x^T A x.
#[inline]
pub(crate) fn quadratic_form(a: &Sym6, x: &[f64; 6]) -> f64 {
    let mut s = 0.0;
    for i in 0..6 {
        s += a[i][i] * x[i] * x[i];
        for j in 0..i {
            s += 2.0 * a[i][j] * x[i] * x[j];
        }
    }
    s
}

/// A = L D L^T with unit lower-triangular L (strict lower part of `l`; D on its diagonal).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ldlt6 {
    l: Sym6,
    d_inv: [f64; 6],
}

impl Ldlt6 {
    /// Factors A + shift I; `None` when it is not positive definite (or not finite).
    #[inline]
    pub(crate) fn factor(a: &Sym6, shift: f64) -> Option<Ldlt6> {
        // In place on a copy: entry (i, j) of A is read just before L's (i, j) replaces it, and
        // the diagonal holds D.
        let mut l = *a;
        let mut d = [0.0; 6];
        let mut d_inv = [0.0; 6];
        for j in 0..6 {
            let (done, below) = l.split_at_mut(j + 1);
            let rj = &mut done[j];
            let mut dj = rj[j] + shift;
            for (ljk, dk) in rj[..j].iter().zip(&d[..j]) {
                dj -= ljk * ljk * dk;
            }
            // `!(dj > 0)` also rejects NaN.
            if !(dj > 0.0) {
                return None;
            }
            rj[j] = dj;
            d[j] = dj;
            d_inv[j] = 1.0 / dj;
            for ri in below.iter_mut() {
                let mut s = ri[j];
                for ((lik, ljk), dk) in ri[..j].iter().zip(&rj[..j]).zip(&d[..j]) {
                    s -= lik * ljk * dk;
                }
                ri[j] = s * d_inv[j];
            }
        }
        Some(Ldlt6 { l, d_inv })
    }

    #[inline]
    pub(crate) fn solve(&self, b: &[f64; 6]) -> [f64; 6] {
        let mut y = *b;
        for i in 0..6 {
            for k in 0..i {
                y[i] -= self.l[i][k] * y[k];
            }
        }
        for i in 0..6 {
            y[i] *= self.d_inv[i];
        }
        for i in (0..6).rev() {
            for k in i + 1..6 {
                y[i] -= self.l[k][i] * y[k];
            }
        }
        y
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
        let x = Ldlt6::factor(&a, 0.0).unwrap().solve(&b);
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
        assert!(Ldlt6::factor(&indefinite, 0.0).is_none());
    }
}
