//! Output warping: a monotone transform of the observed values, fitted to the data,
//! that makes them look more Gaussian before the surrogate sees them.
//!
//! Test functions and real scores are often skewed — a few very bad values far from the
//! rest (a heavy tail), or a plateau with a narrow well — and a stationary GP fitted to
//! them spends its length-scales and noise on the tail. The Yeo–Johnson power transform
//! (Yeo & Johnson 2000; HEBO's output warping, scikit-learn's `PowerTransformer`), with
//! its exponent λ by maximum likelihood, shrinks such tails. The transform is monotone,
//! so rankings — the best evaluated point, the recommendation — are unchanged by it.

pub use engram_events::engine::OutputWarp;

/// A fitted warp: y ↦ ψ_λ((y − mean) / sd). Pure function of the data it was fitted on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Warp {
    /// Location of the standardisation.
    pub mean: f64,
    /// Scale of the standardisation (1 for constant data).
    pub sd: f64,
    /// The Yeo–Johnson exponent (1 is the identity after standardising).
    pub lambda: f64,
}

/// Range searched for λ (scikit-learn's Brent search lands in about the same range).
const LAMBDA_RANGE: (f64, f64) = (-2.0, 4.0);

impl Warp {
    /// The identity warp.
    pub const IDENTITY: Warp = Warp {
        mean: 0.0,
        sd: 1.0,
        lambda: 1.0,
    };

    /// Fits the warp of `kind` to `y` (finite values); the identity for `None` or for
    /// fewer than three values.
    pub fn fit(kind: OutputWarp, y: &[f64]) -> Warp {
        if kind == OutputWarp::None || y.len() < 3 {
            return Warp::IDENTITY;
        }
        let n = y.len() as f64;
        let mean = y.iter().sum::<f64>() / n;
        let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        let sd = if var > 0.0 && var.is_finite() {
            var.sqrt()
        } else {
            return Warp::IDENTITY;
        };
        let z: Vec<f64> = y.iter().map(|v| (v - mean) / sd).collect();
        let lambda = argmax_golden(|l| profile_log_likelihood(&z, l), LAMBDA_RANGE);
        Warp { mean, sd, lambda }
    }

    /// The warped value of `y`.
    pub fn forward(&self, y: f64) -> f64 {
        if *self == Warp::IDENTITY {
            return y; // exactly: a run without a warp sees the values it was told
        }
        yeo_johnson((y - self.mean) / self.sd, self.lambda)
    }

    /// The value whose warp is `w` (saturating where the transform's range ends).
    pub fn inverse(&self, w: f64) -> f64 {
        if *self == Warp::IDENTITY {
            return w;
        }
        self.mean + self.sd * yeo_johnson_inverse(w, self.lambda)
    }
}

/// ψ_λ(z): (z+1)^λ − 1 over λ for z ≥ 0, −((1−z)^(2−λ) − 1)/(2 − λ) below, with the
/// logarithms at λ = 0 and 2.
fn yeo_johnson(z: f64, lambda: f64) -> f64 {
    const EPS: f64 = 1e-9;
    if z >= 0.0 {
        if lambda.abs() < EPS {
            z.ln_1p()
        } else {
            ((lambda * z.ln_1p()).exp() - 1.0) / lambda
        }
    } else if (lambda - 2.0).abs() < EPS {
        -(-z).ln_1p()
    } else {
        -(((2.0 - lambda) * (-z).ln_1p()).exp() - 1.0) / (2.0 - lambda)
    }
}

fn yeo_johnson_inverse(w: f64, lambda: f64) -> f64 {
    const EPS: f64 = 1e-9;
    if w >= 0.0 {
        if lambda.abs() < EPS {
            w.exp_m1()
        } else {
            // For λ < 0 the transform is bounded above by −1/λ.
            let base = (1.0 + lambda * w).max(1e-300);
            (base.ln() / lambda).exp_m1()
        }
    } else if (lambda - 2.0).abs() < EPS {
        -(-w).exp_m1()
    } else {
        let a = 2.0 - lambda;
        let base = (1.0 - a * w).max(1e-300);
        -(base.ln() / a).exp_m1()
    }
}

/// ln L(λ) of a Gaussian fitted to ψ_λ(z), Jacobian included.
fn profile_log_likelihood(z: &[f64], lambda: f64) -> f64 {
    let n = z.len() as f64;
    let w: Vec<f64> = z.iter().map(|v| yeo_johnson(*v, lambda)).collect();
    let mean = w.iter().sum::<f64>() / n;
    let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if var <= 0.0 || !var.is_finite() {
        return f64::NEG_INFINITY;
    }
    let jacobian: f64 = z.iter().map(|v| v.signum() * v.abs().ln_1p()).sum();
    -0.5 * n * var.ln() + (lambda - 1.0) * jacobian
}

/// The maximiser of a unimodal-enough `f` on `range`: a coarse grid, then golden
/// section around the best grid point.
fn argmax_golden(f: impl Fn(f64) -> f64, range: (f64, f64)) -> f64 {
    let steps = 24;
    let h = (range.1 - range.0) / steps as f64;
    let best = (0..=steps)
        .map(|i| range.0 + h * i as f64)
        .map(|l| (f(l), l))
        .fold(
            (f64::NEG_INFINITY, 1.0),
            |a, b| if b.0 > a.0 { b } else { a },
        );
    let (mut lo, mut hi) = ((best.1 - h).max(range.0), (best.1 + h).min(range.1));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..40 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(a) >= f(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_undoes_forward_for_every_lambda() {
        for lambda in [-2.0, -0.5, 0.0, 0.7, 1.0, 2.0, 3.5] {
            let warp = Warp {
                mean: 3.0,
                sd: 2.0,
                lambda,
            };
            for y in [-40.0, -3.0, 0.0, 2.9, 3.0, 3.1, 10.0, 55.0] {
                let back = warp.inverse(warp.forward(y));
                assert!(
                    (back - y).abs() < 1e-8 * (1.0 + y.abs()),
                    "λ {lambda}, y {y}: {back}"
                );
            }
        }
    }

    #[test]
    fn a_heavy_upper_tail_is_shrunk_and_order_is_kept() {
        // Mostly small values and a few huge ones: λ < 1 pulls the tail in.
        let y: Vec<f64> = (0..40).map(|i| ((i % 10) as f64).powi(4)).collect();
        let warp = Warp::fit(OutputWarp::YeoJohnson, &y);
        assert!(warp.lambda < 0.8, "λ = {}", warp.lambda);
        let w: Vec<f64> = y.iter().map(|v| warp.forward(*v)).collect();
        for (a, b) in y.iter().zip(&y[1..]) {
            let (wa, wb) = (warp.forward(*a), warp.forward(*b));
            assert_eq!(a.total_cmp(b), wa.total_cmp(&wb));
        }
        let skew = |v: &[f64]| {
            let n = v.len() as f64;
            let m = v.iter().sum::<f64>() / n;
            let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt();
            v.iter().map(|x| ((x - m) / s).powi(3)).sum::<f64>() / n
        };
        assert!(
            skew(&w).abs() < 0.5 * skew(&y).abs(),
            "{} vs {}",
            skew(&w),
            skew(&y)
        );
    }

    #[test]
    fn gaussian_data_are_left_almost_alone_and_none_is_the_identity() {
        let mut rng = crate::rng::Rng::new(3);
        let y: Vec<f64> = (0..200).map(|_| 5.0 + 2.0 * rng.normal()).collect();
        let warp = Warp::fit(OutputWarp::YeoJohnson, &y);
        assert!((warp.lambda - 1.0).abs() < 0.3, "λ = {}", warp.lambda);
        assert_eq!(Warp::fit(OutputWarp::None, &y), Warp::IDENTITY);
        assert_eq!(
            Warp::fit(OutputWarp::YeoJohnson, &[1.0, 1.0, 1.0]),
            Warp::IDENTITY
        );
    }
}
