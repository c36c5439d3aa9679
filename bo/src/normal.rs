//! The standard normal distribution: density, distribution, quantile, and the expected
//! improvement kernel in a form that stays accurate far in the tail.

use std::f64::consts::{PI, SQRT_2};

/// Density φ(x).
pub fn pdf(x: f64) -> f64 {
    (-0.5 * x * x).exp() / (2.0 * PI).sqrt()
}

/// Distribution Φ(x).
pub fn cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / SQRT_2)
}

/// Quantile Φ⁻¹(p) for p in (0, 1): Acklam's rational approximation refined by one
/// Halley step (|error| < 1e-15 in double precision).
#[allow(clippy::excessive_precision)] // Acklam's published coefficients, kept verbatim.
pub fn quantile(p: f64) -> f64 {
    assert!(p > 0.0 && p < 1.0, "quantile of {p}");
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.383577518672690e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let low = 0.02425;
    let x = if p < low {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - low {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        let q = (-2.0 * (1.0 - p).ln()).sqrt();
        -(((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let e = cdf(x) - p;
    let u = e * (2.0 * PI).sqrt() * (0.5 * x * x).exp();
    x - u / (1.0 + 0.5 * x * u)
}

/// ln(u Φ(u) + φ(u)): the log of expected improvement per unit sd at standardised
/// improvement `u`. Direct above u = −30 (the cancellation costs at most a factor u² of
/// relative precision there); the asymptotic series below, where Φ underflows.
pub fn log_ei_kernel(u: f64) -> f64 {
    if u > -30.0 {
        (u * cdf(u) + pdf(u)).max(f64::MIN_POSITIVE).ln()
    } else {
        let v = 1.0 / (u * u);
        let series = 1.0 - v * (3.0 - v * (15.0 - v * (105.0 - v * 945.0)));
        -0.5 * u * u - 0.5 * (2.0 * PI).ln() + v.ln() + series.ln()
    }
}
