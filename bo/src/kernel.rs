//! Tensor-product stationary correlation functions with one length-scale per dimension.

use engram_events::KernelKind;

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

/// Correlation of two points whose per-dimension distances are `h` (already |x − x'|).
pub fn correlation(kind: KernelKind, h: &[f64], theta: &[f64]) -> f64 {
    match kind {
        KernelKind::Matern32 => {
            let mut poly = 1.0;
            let mut sum = 0.0;
            for (hk, tk) in h.iter().zip(theta) {
                let r = SQRT3 * hk / tk;
                poly *= 1.0 + r;
                sum += r;
            }
            poly * (-sum).exp()
        }
        KernelKind::Matern52 => {
            let mut poly = 1.0;
            let mut sum = 0.0;
            for (hk, tk) in h.iter().zip(theta) {
                let r = SQRT5 * hk / tk;
                poly *= 1.0 + r + r * r / 3.0;
                sum += r;
            }
            poly * (-sum).exp()
        }
        KernelKind::SquaredExponential => {
            let sum: f64 = h.iter().zip(theta).map(|(hk, tk)| (hk / tk).powi(2)).sum();
            (-0.5 * sum).exp()
        }
    }
}

/// θ ∂ln g/∂θ for one dimension at distance `h`: the factor by which the correlation's
/// derivative with respect to θ_k is `R · factor / θ_k`.
pub fn dlog_factor(kind: KernelKind, h: f64, theta: f64) -> f64 {
    match kind {
        KernelKind::Matern32 => {
            let r = SQRT3 * h / theta;
            r * r / (1.0 + r)
        }
        KernelKind::Matern52 => {
            let r = SQRT5 * h / theta;
            r * r * (1.0 + r) / (3.0 * (1.0 + r + r * r / 3.0))
        }
        KernelKind::SquaredExponential => (h / theta).powi(2),
    }
}
