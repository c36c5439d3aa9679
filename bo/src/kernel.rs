//! Tensor-product stationary correlation functions with one length-scale per dimension.
//!
//! Every function here works on *scaled* distances r_k = |x_k − x'_k| · s_k, with the
//! per-dimension factors s_k of [`scales`] (√3/θ_k for Matérn 3/2, √5/θ_k for Matérn
//! 5/2, 1/θ_k for the squared exponential): the factors are computed once per model
//! or likelihood evaluation, so that the inner loops multiply instead of divide.

use engram_events::KernelKind;

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

/// The per-dimension factors that turn coordinate differences under length-scales
/// `theta` into the kernel's scaled distances.
pub fn scales(kind: KernelKind, theta: &[f64]) -> Vec<f64> {
    let c = match kind {
        KernelKind::Matern32 => SQRT3,
        KernelKind::Matern52 => SQRT5,
        KernelKind::SquaredExponential => 1.0,
    };
    theta.iter().map(|t| c / t).collect()
}

/// Correlation of two points whose coordinates were both multiplied by [`scales`].
#[inline]
pub fn correlation_between(kind: KernelKind, a: &[f64], b: &[f64]) -> f64 {
    correlation_of(kind, a.iter().zip(b).map(|(p, q)| (p - q).abs()))
}

/// Correlation of two points whose per-dimension distances are `h` (unscaled,
/// |x − x'|), under the factors `scale` of [`scales`].
#[inline]
pub fn correlation(kind: KernelKind, h: &[f64], scale: &[f64]) -> f64 {
    correlation_of(kind, h.iter().zip(scale).map(|(h, s)| h * s))
}

/// Correlation from the scaled distances `r`.
#[inline]
fn correlation_of(kind: KernelKind, r: impl Iterator<Item = f64>) -> f64 {
    match kind {
        KernelKind::Matern32 => {
            let (mut poly, mut sum) = (1.0, 0.0);
            for r in r {
                poly *= 1.0 + r;
                sum += r;
            }
            poly * (-sum).exp()
        }
        KernelKind::Matern52 => {
            let (mut poly, mut sum) = (1.0, 0.0);
            for r in r {
                poly *= 1.0 + r + r * r / 3.0;
                sum += r;
            }
            poly * (-sum).exp()
        }
        KernelKind::SquaredExponential => (-0.5 * r.map(|r| r * r).sum::<f64>()).exp(),
    }
}

/// Most points [`correlations_along`] takes at once.
pub const ALONG_MAX: usize = 64;

/// Correlations of the point `x` with each of `out.len()` points stored
/// dimension-major in `points` (its k-th run of `out.len()` values: the k-th coordinate
/// of every point), all scaled by [`scales`], into `out`. The same values as
/// [`correlation_between`] one by one, bit for bit (each point sees the same operations
/// in the same order); computed along the points, so that the loops vectorise.
#[inline]
pub fn correlations_along(kind: KernelKind, points: &[f64], x: &[f64], out: &mut [f64]) {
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
    let sum = &mut sum[..m];
    match kind {
        KernelKind::Matern32 | KernelKind::Matern52 => {
            out.fill(1.0);
            let five_halves = kind == KernelKind::Matern52;
            for (row, xk) in points.chunks_exact(m).zip(x) {
                for ((poly, s), v) in out.iter_mut().zip(sum.iter_mut()).zip(row) {
                    let r = (v - xk).abs();
                    *poly *= if five_halves {
                        1.0 + r + r * r / 3.0
                    } else {
                        1.0 + r
                    };
                    *s += r;
                }
            }
            for (poly, s) in out.iter_mut().zip(sum.iter()) {
                *poly *= (-*s).exp();
            }
        }
        KernelKind::SquaredExponential => {
            for (row, xk) in points.chunks_exact(m).zip(x) {
                for (s, v) in sum.iter_mut().zip(row) {
                    let r = (v - xk).abs();
                    *s += r * r;
                }
            }
            for (c, s) in out.iter_mut().zip(sum.iter()) {
                *c = (-0.5 * *s).exp();
            }
        }
    }
}

/// θ ∂ln g/∂θ for one dimension at the scaled distance `r` = |x − x'| · s: the factor by
/// which the correlation's derivative with respect to θ_k is `R · factor / θ_k`.
#[inline]
pub fn dlog_factor(kind: KernelKind, r: f64) -> f64 {
    match kind {
        KernelKind::Matern32 => r * r / (1.0 + r),
        KernelKind::Matern52 => r * r * (1.0 + r) / (3.0 * (1.0 + r + r * r / 3.0)),
        KernelKind::SquaredExponential => r * r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const KINDS: [KernelKind; 3] = [
        KernelKind::Matern32,
        KernelKind::Matern52,
        KernelKind::SquaredExponential,
    ];

    /// The textbook forms, written from the length-scales directly.
    fn reference(kind: KernelKind, h: &[f64], theta: &[f64]) -> f64 {
        h.iter()
            .zip(theta)
            .map(|(h, t)| match kind {
                KernelKind::Matern32 => {
                    let r = SQRT3 * h / t;
                    (1.0 + r) * (-r).exp()
                }
                KernelKind::Matern52 => {
                    let r = SQRT5 * h / t;
                    (1.0 + r + r * r / 3.0) * (-r).exp()
                }
                KernelKind::SquaredExponential => (-0.5 * (h / t).powi(2)).exp(),
            })
            .product()
    }

    #[test]
    fn correlations_along_points_are_bit_identical_to_one_by_one() {
        let mut rng = engram_rng::Rng::new(7);
        let (m, d) = (13, 4);
        let points: Vec<Vec<f64>> = (0..m)
            .map(|_| (0..d).map(|_| 3.0 * rng.uniform()).collect())
            .collect();
        let x: Vec<f64> = (0..d).map(|_| 3.0 * rng.uniform()).collect();
        let mut along = points[0].clone();
        along.clear();
        for k in 0..d {
            along.extend(points.iter().map(|p| p[k]));
        }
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
