//! Small dense symmetric-positive-definite kernels on row-major `Vec<f64>`: Cholesky,
//! triangular solves, and the inverse from the factor. Written out because the GP's
//! likelihood calls them hundreds of times per proposal on 20–100-point matrices, where
//! short register-blocked sums along contiguous rows beat a general-purpose library
//! (measured on n = 80: ~4× with plain dot products; the register blocking made the
//! factor and the inverse a further 2–3× faster, 70 → 31 µs and 140 → 50 µs, in a
//! one-off micro-benchmark).

/// Defines a function twice, the body compiled once for the baseline x86-64 and once
/// for AVX2, and picks the build at run time. Worth it for the triangular loops here, the
/// GP's block prediction and the kernel's loops over pairs, which then run at twice the
/// width; and safe for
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
#[inline(always)]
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

/// Adds Σ_k c_k · row_k to `acc`, term by term in the iterator's order, lane by lane:
/// each lane sees the same multiplies and adds in the same order whatever `W` and the
/// vector width, so results do not depend on how a row is cut into chunks. The shared
/// inner loop of the triangular kernels: the accumulators stay in registers across the
/// terms, one load per term and lane group, instead of a load and store per term.
#[inline(always)]
pub(crate) fn accumulate<'a, const W: usize>(
    acc: &mut [f64; W],
    terms: impl Iterator<Item = (f64, &'a [f64])>,
) {
    for (c, row) in terms {
        let row: &[f64; W] = row[..W].try_into().expect("a term row holds W values");
        for q in 0..W {
            acc[q] += c * row[q];
        }
    }
}

/// Calls `$chunk::<W>(args…, j)` over `start..end` cut into chunks of W = 8, then one of
/// 4, then single values: how each kernel here walks a row with [`accumulate`] (a
/// generic chunk function per kernel, so the accumulators are fixed-size arrays).
macro_rules! for_chunks {
    ($start:expr, $end:expr, $chunk:ident($($arg:expr),*)) => {{
        let (mut j, end) = ($start, $end);
        while j + 8 <= end {
            $chunk::<8>($($arg,)* j);
            j += 8;
        }
        if j + 4 <= end {
            $chunk::<4>($($arg,)* j);
            j += 4;
        }
        while j < end {
            $chunk::<1>($($arg,)* j);
            j += 1;
        }
    }};
}
pub(crate) use for_chunks;

wide_fn! {
    /// Replaces the lower triangle of the symmetric `n`×`n` matrix `m` (the only part
    /// read) by its Cholesky factor L (M = L Lᵀ); the strict upper triangle is zeroed.
    /// `false` if M is not positive definite, `m` then partly overwritten.
    pub fn cholesky_in_place(m: &mut [f64], n: usize) -> bool {
        /// R[i, j..j+W] − Σ_{k<i} R[k, i] R[k, j..j+W], R = Lᵀ (upper, the rows above).
        #[inline(always)]
        fn chunk<const W: usize>(row: &mut [f64], above: &[f64], n: usize, i: usize, j: usize) {
            let mut acc: [f64; W] = row[j..j + W].try_into().expect("W values");
            accumulate(&mut acc, above.chunks_exact(n).map(|r| (-r[i], &r[j..])));
            row[j..j + W].copy_from_slice(&acc);
        }
        // Computed as R = Lᵀ in the upper triangle, a row at a time from the rows above
        // it, so that the sums run along contiguous rows.
        for i in 0..n {
            for j in (i + 1)..n {
                m[i * n + j] = m[j * n + i];
            }
        }
        for i in 0..n {
            let (done, rest) = m.split_at_mut(i * n);
            let row = &mut rest[..n];
            for_chunks!(i, n, chunk(row, done, n, i));
            let d = row[i];
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            let r = d.sqrt();
            row[i] = r;
            for v in &mut row[i + 1..] {
                *v /= r;
            }
        }
        for i in 0..n {
            for j in (i + 1)..n {
                m[j * n + i] = m[i * n + j];
                m[i * n + j] = 0.0;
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
        if n == 0 {
            return Vec::new();
        }
        /// Σ_{j ≤ k < i} L[i, k] X[k, j..j+W] (X lower: its zeros above the diagonal
        /// add nothing).
        #[inline(always)]
        fn lower<const W: usize>(row: &mut [f64], x: &[f64], l: &[f64], n: usize, i: usize, j: usize) {
            let mut acc = [0.0; W];
            let terms = l[i * n + j..i * n + i].iter().zip(x[j * n..].chunks_exact(n));
            accumulate(&mut acc, terms.map(|(c, r)| (*c, &r[j..])));
            row[j..j + W].copy_from_slice(&acc);
        }
        /// Σ_{k ≥ i} X[k, i] X[k, j..j+W], j + W ≤ i + 1.
        #[inline(always)]
        fn product<const W: usize>(row: &mut [f64], x: &[f64], n: usize, i: usize, j: usize) {
            let mut acc = [0.0; W];
            accumulate(&mut acc, x[i * n..].chunks_exact(n).map(|r| (r[i], &r[j..])));
            row[j..j + W].copy_from_slice(&acc);
        }
        // X = L⁻¹ (lower), a row at a time from the rows above:
        // X[i, ..i] = −(Σ_{k<i} L[i, k] X[k, ..i]) / L[i, i], X[i, i] = 1 / L[i, i].
        let mut x = vec![0.0; n * n];
        for i in 0..n {
            let (done, rest) = x.split_at_mut(i * n);
            let row = &mut rest[..n];
            for_chunks!(0, i, lower(row, done, l, n, i));
            let diag = l[i * n + i];
            for v in &mut row[..i] {
                *v = -*v / diag;
            }
            row[i] = 1.0 / diag;
        }
        // M⁻¹ = Xᵀ X: (M⁻¹)[i, j] = Σ_{k ≥ i} X[k, i] X[k, j] for j ≤ i, then mirrored.
        let mut inv = vec![0.0; n * n];
        for (i, row) in inv.chunks_exact_mut(n).enumerate() {
            for_chunks!(0, i + 1, product(row, &x, n, i));
        }
        for i in 0..n {
            for j in (i + 1)..n {
                inv[i * n + j] = inv[j * n + i];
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
        for n in [0, 1, 2, 5, 13, 17, 30] {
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
        // Positive definite but for the last row: refused there, not before.
        let n = 11;
        let mut late = spd(n);
        for k in 0..n - 1 {
            late[(n - 1) * n + k] = 1.0;
        }
        assert!(!cholesky_in_place(&mut late, n));
    }

    /// The factor and the inverse, one value at a time in the order the chunked kernels
    /// promise: each sum over k in increasing order, from the first term that can be
    /// non-zero.
    fn reference(m: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
        let mut r = vec![0.0; n * n];
        for i in 0..n {
            for j in i..n {
                let mut acc = m[j * n + i];
                for k in 0..i {
                    acc += -r[k * n + i] * r[k * n + j];
                }
                r[i * n + j] = acc;
            }
            let d = r[i * n + i].sqrt();
            r[i * n + i] = d;
            for j in (i + 1)..n {
                r[i * n + j] /= d;
            }
        }
        let l: Vec<f64> = (0..n * n)
            .map(|p| {
                if p % n <= p / n {
                    r[(p % n) * n + p / n]
                } else {
                    0.0
                }
            })
            .collect();
        let mut x = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..i {
                let mut acc = 0.0;
                for k in j..i {
                    acc += l[i * n + k] * x[k * n + j];
                }
                x[i * n + j] = -acc / l[i * n + i];
            }
            x[i * n + i] = 1.0 / l[i * n + i];
        }
        let mut inv = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                let mut acc = 0.0;
                for k in i..n {
                    acc += x[k * n + i] * x[k * n + j];
                }
                inv[i * n + j] = acc;
                inv[j * n + i] = acc;
            }
        }
        (l, inv)
    }

    #[test]
    fn chunked_kernels_are_bit_identical_to_the_one_value_at_a_time_order() {
        for n in [3, 9, 21, 40] {
            let m = spd(n);
            let (want_l, want_inv) = reference(&m, n);
            let mut l = m.clone();
            assert!(cholesky_in_place(&mut l, n));
            let inv = inverse_from_cholesky(&l, n);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&l), bits(&want_l), "factor, n {n}");
            assert_eq!(bits(&inv), bits(&want_inv), "inverse, n {n}");
        }
    }
}
