//! Tensor-product stationary correlation functions with one length-scale per dimension.
//!
//! Every function here works on *scaled* distances r_k = |x_k − x'_k| · s_k, with the
//! per-dimension factors s_k of [`scales`] (√3/θ_k for Matérn 3/2, √5/θ_k for Matérn
//! 5/2, 1/θ_k for the squared exponential): the factors are computed once per model
//! or likelihood evaluation, so that the inner loops multiply instead of divide.
//!
//! The functions take a [`Kernel`], a concrete correlation function; the run's recorded
//! [`KernelKind`] may instead be a choice among kernels ([`KernelKind::Selected`]), which
//! a fit resolves into the `Kernel` its model then holds.

use engram_events::KernelKind;

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

/// A correlation function the functions here evaluate: the concrete kernels of
/// [`KernelKind`], without its choice among them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// Matérn ν = 3/2 (the paper's, DiceKriging's default).
    Matern32,
    /// Matérn ν = 5/2.
    Matern52,
    /// The squared exponential (Gaussian).
    SquaredExponential,
}

impl Kernel {
    /// The kernel a recorded kind names; `None` for [`KernelKind::Selected`], which a
    /// fit has to resolve.
    pub fn chosen(kind: KernelKind) -> Option<Kernel> {
        match kind {
            KernelKind::Matern32 => Some(Kernel::Matern32),
            KernelKind::Matern52 => Some(Kernel::Matern52),
            KernelKind::SquaredExponential => Some(Kernel::SquaredExponential),
            KernelKind::Selected => None,
        }
    }
}

impl From<Kernel> for KernelKind {
    fn from(kernel: Kernel) -> KernelKind {
        match kernel {
            Kernel::Matern32 => KernelKind::Matern32,
            Kernel::Matern52 => KernelKind::Matern52,
            Kernel::SquaredExponential => KernelKind::SquaredExponential,
        }
    }
}

/// The per-dimension factors that turn coordinate differences under length-scales
/// `theta` into the kernel's scaled distances.
pub fn scales(kind: Kernel, theta: &[f64]) -> Vec<f64> {
    let c = match kind {
        Kernel::Matern32 => SQRT3,
        Kernel::Matern52 => SQRT5,
        Kernel::SquaredExponential => 1.0,
    };
    theta.iter().map(|t| c / t).collect()
}

/// e^(−s) for s ≥ 0 (0 for s ≥ 708, near where libm's result turns subnormal; NaN
/// stays NaN), within one unit in the last place of the correctly rounded value. The kernels' own exponential:
/// branch-free, so the block prediction's loop over points vectorises (libm's `exp` is a
/// call per point, a tenth of a proposal's work), and the same arithmetic on every
/// machine (libm's result may differ by an ulp between library versions).
#[inline(always)]
pub fn exp_neg(s: f64) -> f64 {
    // e^(−s) = 2^k e^r, k = round(−s / ln 2), |r| ≤ ln 2 / 2; ln 2 in two parts (its
    // high part has 32 significant bits, so k · LN2_HI is exact for |k| < 2^21).
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // Adding 1.5 · 2^52 rounds to an integer (to nearest, ties to even) and leaves it in
    // the low bits of the sum's mantissa.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // 1/j! for j = 13 … 2 (Horner's order): the Taylor series' truncation error at
    // |r| = ln 2 / 2 is below 10⁻¹⁷.
    const INV_FACTORIAL: [f64; 12] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
    ];
    let shifted = -s * LOG2E + ROUND;
    let k = shifted - ROUND;
    let r = (-s - k * LN2_HI) - k * LN2_LO;
    let mut p = INV_FACTORIAL[0];
    for c in &INV_FACTORIAL[1..] {
        p = p * r + c;
    }
    let e = (p * r + 1.0) * r + 1.0;
    // 2^k from k's bits: the mantissa of `shifted` holds 2^51 + k; adding 1023 and
    // shifting left by 52 leaves k + 1023 (in [2, 1023] for s < 708) in the exponent
    // field, the sign bit 0.
    let two_k = f64::from_bits(shifted.to_bits().wrapping_add(1023) << 52);
    // NaN stays NaN (one unordered-or-less comparison: still branch-free).
    if s < 708.0 || s.is_nan() {
        e * two_k
    } else {
        0.0
    }
}

/// Correlation of two points whose coordinates were both multiplied by [`scales`].
#[inline]
pub fn correlation_between(kind: Kernel, a: &[f64], b: &[f64]) -> f64 {
    correlation_of(kind, a.iter().zip(b).map(|(p, q)| (p - q).abs()))
}

/// Correlation of two points whose per-dimension distances are `h` (unscaled,
/// |x − x'|), under the factors `scale` of [`scales`].
#[inline]
pub fn correlation(kind: Kernel, h: &[f64], scale: &[f64]) -> f64 {
    correlation_of(kind, h.iter().zip(scale).map(|(h, s)| h * s))
}

/// Correlation from the scaled distances `r`.
#[inline]
fn correlation_of(kind: Kernel, r: impl Iterator<Item = f64>) -> f64 {
    match kind {
        Kernel::Matern32 => {
            let (mut poly, mut sum) = (1.0, 0.0);
            for r in r {
                poly *= 1.0 + r;
                sum += r;
            }
            poly * exp_neg(sum)
        }
        Kernel::Matern52 => {
            let (mut poly, mut sum) = (1.0, 0.0);
            for r in r {
                poly *= 1.0 + r + r * r / 3.0;
                sum += r;
            }
            poly * exp_neg(sum)
        }
        Kernel::SquaredExponential => exp_neg(0.5 * r.map(|r| r * r).sum::<f64>()),
    }
}

/// Most points [`correlations_along`] takes at once.
pub const ALONG_MAX: usize = 64;

/// Correlations of the point `x` with each of `out.len()` points stored
/// dimension-major in `points` (its k-th run of `out.len()` values: the k-th coordinate
/// of every point), all scaled by [`scales`], into `out`. The same values as
/// [`correlation_between`] one by one, bit for bit (each point sees the same operations
/// in the same order); computed along the points, so that the loops vectorise.
#[inline(always)]
pub fn correlations_along(kind: Kernel, points: &[f64], x: &[f64], out: &mut [f64]) {
    let m = out.len();
    assert!(
        m <= ALONG_MAX,
        "at most {ALONG_MAX} points at once, not {m}"
    );
    assert_eq!(
        points.len(),
        m * x.len(),
        "points are not {m} × {}",
        x.len()
    );
    if m == 0 {
        return;
    }
    let mut sum = [0.0f64; ALONG_MAX];
    let rows = points.chunks_exact(m).zip(x.iter().copied());
    correlations_by_dimension(kind, rows, |v, xk| (v - xk).abs(), &mut sum[..m], out);
}

/// The loop [`correlations_along`] and [`correlations_of_pairs`] share: `rows` yields,
/// dimension by dimension, every item's coordinate (or difference) in it and that
/// dimension's constant; `distance` turns the two into the scaled distance r. Each
/// item's factors multiply in dimension order, its distances add in `sum` (zeros on
/// entry), as in [`correlation_of`], so the values are the same bit for bit.
#[inline(always)]
fn correlations_by_dimension<'a>(
    kind: Kernel,
    rows: impl Iterator<Item = (&'a [f64], f64)>,
    distance: impl Fn(f64, f64) -> f64,
    sum: &mut [f64],
    out: &mut [f64],
) {
    match kind {
        Kernel::Matern32 | Kernel::Matern52 => {
            out.fill(1.0);
            let five_halves = kind == Kernel::Matern52;
            for (row, c) in rows {
                for ((poly, acc), v) in out.iter_mut().zip(sum.iter_mut()).zip(row) {
                    let r = distance(*v, c);
                    *poly *= if five_halves {
                        1.0 + r + r * r / 3.0
                    } else {
                        1.0 + r
                    };
                    *acc += r;
                }
            }
            for (poly, acc) in out.iter_mut().zip(sum.iter()) {
                *poly *= exp_neg(*acc);
            }
        }
        Kernel::SquaredExponential => {
            for (row, c) in rows {
                for (acc, v) in sum.iter_mut().zip(row) {
                    let r = distance(*v, c);
                    *acc += r * r;
                }
            }
            for (out, acc) in out.iter_mut().zip(sum.iter()) {
                *out = exp_neg(0.5 * *acc);
            }
        }
    }
}

crate::dense::wide_fn! {
    /// Correlations of many pairs from their unscaled per-dimension distances `h`,
    /// stored dimension-major (the k-th run of `out.len()` values: every pair's distance
    /// in dimension k), under the factors `scale` of [`scales`], into `out`. The same
    /// values as [`correlation`] pair by pair, bit for bit (each pair sees the same
    /// operations in the same order); computed along the pairs, so that the loops
    /// vectorise: the likelihood's correlation matrix.
    pub fn correlations_of_pairs(kind: Kernel, h: &[f64], scale: &[f64], out: &mut [f64]) {
        let np = out.len();
        assert_eq!(h.len(), np * scale.len(), "distances are not {np} × {}", scale.len());
        if np == 0 {
            return;
        }
        let mut sum = vec![0.0; np];
        let rows = h.chunks_exact(np).zip(scale.iter().copied());
        correlations_by_dimension(kind, rows, |h, sk| h * sk, &mut sum, out);
    }
}

crate::dense::wide_fn! {
    /// Σ_p weights\[p\] · [`dlog_factor`]`(h_kp · s_k)` for each dimension k, the distances
    /// `h` dimension-major as in [`correlations_of_pairs`]: the kernel's part of the
    /// likelihood's gradient in θ (summed in [`crate::dense::dot`]'s fixed order).
    pub fn weighted_dlog_sums(kind: Kernel, h: &[f64], scale: &[f64], weights: &[f64]) -> Vec<f64> {
        let np = weights.len();
        assert_eq!(h.len(), np * scale.len(), "distances are not {np} × {}", scale.len());
        if np == 0 {
            return vec![0.0; scale.len()];
        }
        let mut factors = vec![0.0; np];
        let mut sums = Vec::with_capacity(scale.len());
        for (row, sk) in h.chunks_exact(np).zip(scale) {
            // One loop per kernel, so that each vectorises without a branch inside.
            match kind {
                Kernel::Matern32 => {
                    for (f, hv) in factors.iter_mut().zip(row) {
                        *f = dlog_factor(Kernel::Matern32, hv * sk);
                    }
                }
                Kernel::Matern52 => {
                    for (f, hv) in factors.iter_mut().zip(row) {
                        *f = dlog_factor(Kernel::Matern52, hv * sk);
                    }
                }
                Kernel::SquaredExponential => {
                    for (f, hv) in factors.iter_mut().zip(row) {
                        *f = dlog_factor(Kernel::SquaredExponential, hv * sk);
                    }
                }
            }
            sums.push(crate::dense::dot(weights, &factors));
        }
        sums
    }
}

/// θ ∂ln g/∂θ for one dimension at the scaled distance `r` = |x − x'| · s: the factor by
/// which the correlation's derivative with respect to θ_k is `R · factor / θ_k`.
#[inline(always)]
pub fn dlog_factor(kind: Kernel, r: f64) -> f64 {
    match kind {
        Kernel::Matern32 => r * r / (1.0 + r),
        Kernel::Matern52 => r * r * (1.0 + r) / (3.0 * (1.0 + r + r * r / 3.0)),
        Kernel::SquaredExponential => r * r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [Kernel; 3] = [
        Kernel::Matern32,
        Kernel::Matern52,
        Kernel::SquaredExponential,
    ];

    /// The textbook forms, written from the length-scales directly.
    fn reference(kind: Kernel, h: &[f64], theta: &[f64]) -> f64 {
        h.iter()
            .zip(theta)
            .map(|(h, t)| match kind {
                Kernel::Matern32 => {
                    let r = SQRT3 * h / t;
                    (1.0 + r) * (-r).exp()
                }
                Kernel::Matern52 => {
                    let r = SQRT5 * h / t;
                    (1.0 + r + r * r / 3.0) * (-r).exp()
                }
                Kernel::SquaredExponential => (-0.5 * (h / t).powi(2)).exp(),
            })
            .product()
    }

    #[test]
    fn the_kernels_exponential_is_within_an_ulp_of_libm() {
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(708.5), 0.0);
        assert_eq!(exp_neg(f64::INFINITY), 0.0);
        assert!(exp_neg(f64::NAN).is_nan());
        let mut rng = engram_rng::Rng::new(11);
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            // Uniform on [0, 1], log-spread on [0, 706], uniform on [706, 708), and
            // multiples of ln 2 (where the reduction's k changes).
            let s = match i % 4 {
                0 => rng.uniform(),
                1 => 707.0f64.powf(rng.uniform()) - 1.0,
                2 => 706.0 + 2.0 * rng.uniform(),
                _ => f64::from(i % 1000) * std::f64::consts::LN_2,
            };
            let (ours, libm) = (exp_neg(s), (-s).exp());
            let ulp = f64::from_bits(libm.to_bits() + 1) - libm;
            worst = worst.max((ours - libm).abs() / ulp);
        }
        assert!(worst <= 1.0, "{worst} ulp");
    }

    /// `m` points of `d` coordinates uniform on [0, `width`), and the same laid out
    /// dimension-major (what the functions along points or pairs take).
    fn random_points(
        rng: &mut engram_rng::Rng,
        m: usize,
        d: usize,
        width: f64,
    ) -> (Vec<Vec<f64>>, Vec<f64>) {
        let points: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..d).map(|_| width * rng.uniform()).collect())
            .collect();
        let along = (0..d)
            .flat_map(|k| points.iter().map(move |p| p[k]))
            .collect();
        (points, along)
    }

    #[test]
    fn correlations_along_points_are_bit_identical_to_one_by_one() {
        let mut rng = engram_rng::Rng::new(7);
        let (m, d) = (13, 4);
        let (points, along) = random_points(&mut rng, m, d, 3.0);
        let x: Vec<f64> = (0..d).map(|_| 3.0 * rng.uniform()).collect();
        for kind in KINDS {
            let mut out = vec![0.0; m];
            correlations_along(kind, &along, &x, &mut out);
            for (p, c) in points.iter().zip(&out) {
                assert_eq!(
                    c.to_bits(),
                    correlation_between(kind, p, &x).to_bits(),
                    "{kind:?}"
                );
            }
        }
    }

    #[test]
    fn correlations_of_pairs_are_bit_identical_to_one_by_one() {
        let mut rng = engram_rng::Rng::new(9);
        let (np, d) = (37, 5);
        let (h, along) = random_points(&mut rng, np, d, 2.0);
        let theta: Vec<f64> = (0..d).map(|k| 0.05 + 0.4 * k as f64).collect();
        let weights: Vec<f64> = (0..np).map(|_| rng.uniform() - 0.5).collect();
        for kind in KINDS {
            let s = scales(kind, &theta);
            let mut out = vec![0.0; np];
            correlations_of_pairs(kind, &along, &s, &mut out);
            for (p, c) in h.iter().zip(&out) {
                assert_eq!(c.to_bits(), correlation(kind, p, &s).to_bits(), "{kind:?}");
            }
            let sums = weighted_dlog_sums(kind, &along, &s, &weights);
            for (k, got) in sums.iter().enumerate() {
                let want: f64 = h
                    .iter()
                    .zip(&weights)
                    .map(|(p, w)| w * dlog_factor(kind, p[k] * s[k]))
                    .sum();
                assert!(
                    (got - want).abs() < 1e-12,
                    "{kind:?} dim {k}: {got} vs {want}"
                );
            }
        }
    }

    #[test]
    fn scaled_forms_match_the_textbook_kernels_and_their_derivatives() {
        let theta = [0.3, 1.7, 0.05];
        let (a, b) = ([0.1, 0.9, 0.42], [0.35, 0.2, 0.40]);
        let h: Vec<f64> = a
            .iter()
            .zip(&b)
            .map(|(p, q): (&f64, &f64)| (p - q).abs())
            .collect();
        for kind in KINDS {
            let s = scales(kind, &theta);
            let want = reference(kind, &h, &theta);
            assert!((correlation(kind, &h, &s) - want).abs() < 1e-14, "{kind:?}");
            let sa: Vec<f64> = a.iter().zip(&s).map(|(x, s)| x * s).collect();
            let sb: Vec<f64> = b.iter().zip(&s).map(|(x, s)| x * s).collect();
            assert!((correlation_between(kind, &sa, &sb) - want).abs() < 1e-12);
            // θ_k ∂R/∂θ_k = R · factor, by central differences in θ_k.
            for k in 0..theta.len() {
                let step = 1e-6 * theta[k];
                let at = |t: f64| {
                    let mut th = theta;
                    th[k] = t;
                    reference(kind, &h, &th)
                };
                let fd = theta[k] * (at(theta[k] + step) - at(theta[k] - step)) / (2.0 * step);
                let analytic = want * dlog_factor(kind, h[k] * s[k]);
                assert!(
                    (fd - analytic).abs() < 1e-6,
                    "{kind:?} dim {k}: {fd} vs {analytic}"
                );
            }
        }
    }
}
