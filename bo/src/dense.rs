//! Small dense symmetric-positive-definite kernels on row-major `Vec<f64>`: Cholesky,
//! triangular solves, and the inverse from the factor. Written out because the GP's
//! likelihood calls them hundreds of times per proposal on 20–100-point matrices, where
//! contiguous dot products beat a general-purpose library (measured: ~4× on n = 80).

/// Defines a function twice, the body compiled once for the baseline x86-64 and once
/// for AVX2, and picks the build at run time. Worth it for the triangular loops here and
/// in the GP's block prediction, which then run at twice the width; and safe for
/// reproducibility: a wider vector does the same IEEE operations per lane in the same
/// order (Rust never fuses a multiply and an add, nor reorders a sum, on its own), so
/// both builds give bit-identical results, by construction.
macro_rules! wide_fn {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                portable($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                return unsafe { avx2($($arg),*) };
            }
            portable($($arg),*)
        }
    };
}
pub(crate) use wide_fn;

/// Dot product of two equal-length slices (four interleaved partial sums, then the
/// tail: the same order whatever the machine's vector width).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len(), "dot of slices of different lengths");
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (x, y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}

wide_fn! {
    /// Replaces the lower triangle of the symmetric `n`×`n` matrix `m` by its Cholesky factor
    /// L (M = L Lᵀ); the strict upper triangle is zeroed. `false` if M is not positive
    /// definite.
    pub fn cholesky_in_place(m: &mut [f64], n: usize) -> bool {
        for j in 0..n {
            let (done, rest) = m.split_at_mut(j * n);
            let row_j = &mut rest[..n];
            // Row j below the diagonal: L[j][k] for k < j.
            for k in 0..j {
                let row_k = &done[k * n..k * n + k];
                let s = row_j[k] - dot(&row_j[..k], row_k);
                row_j[k] = s / done[k * n + k];
            }
            let d = row_j[j] - dot(&row_j[..j], &row_j[..j]);
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            row_j[j] = d.sqrt();
            for v in &mut row_j[j + 1..] {
                *v = 0.0;
            }
        }
        true
    }
}

wide_fn! {
    /// Solves L x = b in place (L lower, row-major).
    pub fn forward_solve(l: &[f64], n: usize, b: &mut [f64]) {
        for i in 0..n {
            let s = dot(&l[i * n..i * n + i], &b[..i]);
            b[i] = (b[i] - s) / l[i * n + i];
        }
    }
}

/// Solves Lᵀ x = b in place (L lower, row-major).
pub fn backward_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        b[i] /= l[i * n + i];
        let bi = b[i];
        for k in 0..i {
            b[k] -= l[i * n + k] * bi;
        }
    }
}

wide_fn! {
    /// M⁻¹ (full, row-major) from the Cholesky factor L of M.
    pub fn inverse_from_cholesky(l: &[f64], n: usize) -> Vec<f64> {
        // U = L⁻ᵀ is upper triangular; row i of U is column i of L⁻¹.
        // Compute L⁻¹ column by column into the rows of `u`.
        let mut u = vec![0.0; n * n];
        let mut col = vec![0.0; n];
        for c in 0..n {
            col.iter_mut().for_each(|v| *v = 0.0);
            col[c] = 1.0 / l[c * n + c];
            for i in (c + 1)..n {
                let s = dot(&l[i * n + c..i * n + i], &col[c..i]);
                col[i] = -s / l[i * n + i];
            }
            u[c * n..(c + 1) * n].copy_from_slice(&col);
        }
        // M⁻¹ = L⁻ᵀ L⁻¹: (M⁻¹)_ij = Σ_{k ≥ max(i,j)} U[i][k] U[j][k].
        let mut inv = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let v = dot(&u[i * n + j..(i + 1) * n], &u[j * n + j..(j + 1) * n]);
                inv[i * n + j] = v;
                inv[j * n + i] = v;
            }
        }
        inv
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> Vec<f64> {
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] = (-((i as f64 - j as f64).abs()) / 3.0).exp();
            }
            m[i * n + i] += 0.1;
        }
        m
    }

    #[test]
    fn factor_solve_and_inverse_agree_with_the_matrix() {
        for n in [1, 2, 5, 17] {
            let m = spd(n);
            let mut l = m.clone();
            assert!(cholesky_in_place(&mut l, n));
            let inv = inverse_from_cholesky(&l, n);
            for i in 0..n {
                for j in 0..n {
                    let llt: f64 = (0..n).map(|k| l[i * n + k] * l[j * n + k]).sum();
                    assert!((llt - m[i * n + j]).abs() < 1e-12);
                    let id: f64 = (0..n).map(|k| m[i * n + k] * inv[k * n + j]).sum();
                    assert!(
                        (id - f64::from(u8::from(i == j))).abs() < 1e-10,
                        "n {n} ({i},{j}) {id}"
                    );
                }
            }
            let b: Vec<f64> = (0..n).map(|i| i as f64 - 1.5).collect();
            let mut x = b.clone();
            forward_solve(&l, n, &mut x);
            backward_solve(&l, n, &mut x);
            for i in 0..n {
                let mx: f64 = (0..n).map(|k| m[i * n + k] * x[k]).sum();
                assert!((mx - b[i]).abs() < 1e-10);
            }
        }
        let mut not_pd = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_in_place(&mut not_pd, 2));
    }
}
