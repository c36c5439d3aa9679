//! Gaussian-process regression, DiceKriging-style: constant trend estimated by GLS,
//! tensor-product kernel with one length-scale per dimension, homoscedastic nugget, and
//! (θ, σ², τ²) by maximum of the concentrated likelihood.
//!
//! With v = σ² + τ² and α = σ²/v the covariance of the observations is v·M with
//! M = αR + (1 − α)I. β and v are profiled out, leaving ln L(θ, α) = −½(n ln v̂ + ln|M|),
//! maximised by multi-start L-BFGS with analytic gradients over a smooth bounded
//! reparametrisation (ln θ and α are sigmoids of free variables).

pub use engram_events::engine::{HyperPrior, Variance};
use engram_events::KernelKind;

use super::dense;
use super::kernel::{self, correlation_between, correlations_along, scales, Kernel};
use super::lbfgs;
use super::prior::PriorMean;
use super::rng::Rng;
use std::sync::Arc;

/// Why a model could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// Fewer observations than the model needs.
    #[error("a GP needs at least {needed} observations, got {got}")]
    NotEnoughData {
        /// Needed.
        needed: usize,
        /// Given.
        got: usize,
    },
    /// Points of different dimensions, or as many values as points.
    #[error("observation {index} has {got} coordinates, expected {expected}")]
    DimensionMismatch {
        /// The offending observation.
        index: usize,
        /// Expected dimension.
        expected: usize,
        /// Its dimension.
        got: usize,
    },
    /// A coordinate or value is NaN or infinite.
    #[error("observation {0} is not finite")]
    NotFinite(usize),
    /// No hyper-parameters gave a positive-definite covariance.
    #[error("the covariance matrix is singular even with jitter")]
    Singular,
    /// Conditioning or a warm-started refit asked for [`KernelKind::Selected`]: only a
    /// fit from scratch chooses a kernel.
    #[error(
        "a selected kernel is chosen by a fit from scratch; conditioning needs the chosen one"
    )]
    KernelNotChosen,
}

/// How hyper-parameters are estimated. Inputs are assumed to lie in the unit cube.
#[derive(Debug, Clone, PartialEq)]
pub struct GpSettings {
    /// The kernel; [`KernelKind::Selected`] fits each of [`SELECTED_AMONG`] and keeps
    /// the one of highest posterior ([`Gp::fit`] only: conditioning needs a kernel).
    pub kernel: KernelKind,
    /// Smallest length-scale.
    pub theta_min: f64,
    /// Largest length-scale (DiceKriging: twice the range of the inputs, 2 on [0, 1]).
    pub theta_max: f64,
    /// Range of α = σ²/(σ² + τ²); `alpha_max` = 1 − 1e-9 means "almost no noise allowed".
    pub alpha_min: f64,
    /// See `alpha_min`.
    pub alpha_max: f64,
    /// Candidate starting points screened by their likelihood.
    pub screened: usize,
    /// L-BFGS runs, from the best screened candidates.
    pub starts: usize,
    /// L-BFGS iterations per start.
    pub iters_max: usize,
    /// Prior on the hyper-parameters: flat is maximum likelihood (DiceKriging, the
    /// paper), the others make the fit a maximum a posteriori.
    pub prior: HyperPrior,
    /// Whether the process variance is estimated (profiled out, DiceKriging) or fixed.
    pub variance: Variance,
    /// The observations' noise variance where the evaluator knows it (in the units of
    /// y; [`crate::noise::binomial_variance`]): the noise share's log-normal is then
    /// centred on the share of the data's sample variance it is, ln-variance
    /// [`KNOWN_SHARE_LOG_VARIANCE`], instead of at LogN(−4, 1). A share of the sample
    /// variance, not of the model's own variance v: centring the model's noise
    /// (1 − α)·v on the known noise instead did worse on the benchmark's success rate
    /// (90 paired seeds, docs/optimiser.md), as a model whose v exceeds the sample
    /// variance then keeps less noise. Data, not a setting: the optimiser sets it per
    /// fit. No effect under the flat prior.
    pub noise_variance: Option<f64>,
}

/// The log-normal of the noise share 1 − α, (location, variance) of its logarithm,
/// without a known noise (BoTorch's LogN(−4, 1) on the noise variance).
const NOISE_SHARE_PRIOR: (f64, f64) = (-4.0, 1.0);

/// Variance of the log noise share around a known noise's (sd 0.2: within −33 % …
/// +49 % at two sd), loose enough for a model that does not fit the data exactly.
pub const KNOWN_SHARE_LOG_VARIANCE: f64 = 0.04;

/// Bounds on the share a known noise implies (of the data's sample variance): the
/// noise of a few points can exceed their spread.
const KNOWN_SHARE_MIN: f64 = 1e-4;
/// See [`KNOWN_SHARE_MIN`].
const KNOWN_SHARE_MAX: f64 = 0.9;

/// The kernels a [`KernelKind::Selected`] fit chooses among, in the order it tries them
/// (a tie keeps the first).
pub const SELECTED_AMONG: [Kernel; 3] = [
    Kernel::Matern32,
    Kernel::Matern52,
    Kernel::SquaredExponential,
];

/// Where a fit starts first under `prior`: its median (θ = exp(√2 + ½ ln d), α
/// with noise share e⁻⁴), clamped into the settings' bounds — with θ_max = 2 that is
/// θ = 0.9 θ_max for every d, long length-scales. `None` for the flat prior.
fn prior_start(prior: HyperPrior, d: usize, settings: &GpSettings) -> Option<Hyper> {
    match prior {
        HyperPrior::Flat => None,
        HyperPrior::DimensionScaled | HyperPrior::DimensionScaledLogShare => {
            let theta = (std::f64::consts::SQRT_2 + 0.5 * (d as f64).ln())
                .exp()
                .min(0.9 * settings.theta_max)
                .max(settings.theta_min);
            let alpha = (1.0 - (-4.0f64).exp())
                .min(settings.alpha_max)
                .max(settings.alpha_min);
            Some(Hyper {
                theta: vec![theta; d],
                alpha,
            })
        }
    }
}

/// ln p(θ, α) up to a constant under `prior`, with its gradient (∂/∂θ, ∂/∂α): the prior
/// of a fit without a known noise ([`GpSettings::noise_variance`] moves the noise
/// share's log-normal).
pub fn log_prior(prior: HyperPrior, hyper: &Hyper) -> (f64, Vec<f64>, f64) {
    log_prior_noise(prior, hyper, NOISE_SHARE_PRIOR)
}

/// [`log_prior`] with the noise share's log-normal at `(location, variance)` of its
/// logarithm.
fn log_prior_noise(prior: HyperPrior, hyper: &Hyper, noise: (f64, f64)) -> (f64, Vec<f64>, f64) {
    match prior {
        HyperPrior::Flat => (0.0, vec![0.0; hyper.theta.len()], 0.0),
        HyperPrior::DimensionScaled | HyperPrior::DimensionScaledLogShare => {
            let d = hyper.theta.len() as f64;
            let (loc, var) = (std::f64::consts::SQRT_2 + 0.5 * d.ln(), 3.0);
            let mut lp = 0.0;
            let mut g = Vec::with_capacity(hyper.theta.len());
            for t in &hyper.theta {
                let z = t.ln() - loc;
                lp += -z * z / (2.0 * var) - t.ln();
                g.push((-z / var - 1.0) / t);
            }
            let share = (1.0 - hyper.alpha).max(1e-300);
            let (n_loc, n_var) = noise;
            let z = share.ln() - n_loc;
            let jacobian = if prior == HyperPrior::DimensionScaled {
                1.0
            } else {
                0.0
            };
            lp += -z * z / (2.0 * n_var) - jacobian * share.ln();
            let g_alpha = (z / n_var + jacobian) / share;
            (lp, g, g_alpha)
        }
    }
}

impl Default for GpSettings {
    fn default() -> Self {
        GpSettings {
            kernel: KernelKind::Matern32,
            theta_min: 0.01,
            theta_max: 2.0,
            alpha_min: 0.01,
            alpha_max: 1.0 - 1e-6,
            screened: 12,
            starts: 2,
            iters_max: 60,
            prior: HyperPrior::DimensionScaled,
            variance: Variance::Profiled,
            noise_variance: None,
        }
    }
}

impl GpSettings {
    /// These settings with `kernel`: how a model is refitted or conditioned once its
    /// kernel is known.
    pub fn with_kernel(&self, kernel: KernelKind) -> GpSettings {
        GpSettings {
            kernel,
            ..self.clone()
        }
    }
}

/// Kernel hyper-parameters: length-scales and the signal share of the variance.
#[derive(Debug, Clone, PartialEq)]
pub struct Hyper {
    /// One length-scale per dimension.
    pub theta: Vec<f64>,
    /// σ² / (σ² + τ²).
    pub alpha: f64,
}

/// A posterior prediction at one point, in the units of the observations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Posterior mean.
    pub mean: f64,
    /// Posterior sd of the latent function (observation noise not included).
    pub sd: f64,
}

/// A point of a model's input space prepared for posterior covariances with others.
#[derive(Debug, Clone)]
pub struct Reference {
    x: Vec<f64>,
    /// The model's prediction at the point.
    pub prediction: Prediction,
    /// L⁻¹ (α r(x)): the point's solved correlations.
    b: Vec<f64>,
    /// 1 − b·L⁻¹1: its share of the trend's uncertainty.
    trend: f64,
}

/// A fitted Gaussian process.
#[derive(Debug, Clone)]
pub struct Gp {
    kernel: Kernel,
    d: usize,
    n: usize,
    /// The kernel's per-dimension factors ([`scales`]) under `hyper`.
    scale: Vec<f64>,
    /// The observations' inputs times `scale`, n × d.
    xs: Vec<f64>,
    hyper: Hyper,
    y_mean: f64,
    y_sd: f64,
    mu: f64,
    v: f64,
    /// Lower Cholesky factor of M, row-major.
    l: Vec<f64>,
    w: Vec<f64>,
    linv_one: Vec<f64>,
    one_minv_one: f64,
    log_likelihood: f64,
    /// A prior mean added to every prediction (the model was fitted on the residuals).
    prior: Option<Arc<PriorMean>>,
}

/// Per-pair absolute coordinate differences of the pairs i < j (in that order),
/// dimension-major: every pair's difference in dimension 0, then in 1, … (what
/// [`kernel::correlations_of_pairs`] takes).
struct Pairs {
    n: usize,
    h: Vec<f64>,
}

impl Pairs {
    fn new(x: &[f64], n: usize, d: usize) -> Pairs {
        let mut h = Vec::with_capacity(n * (n - 1) / 2 * d);
        for k in 0..d {
            for i in 0..n {
                for j in (i + 1)..n {
                    h.push((x[i * d + k] - x[j * d + k]).abs());
                }
            }
        }
        Pairs { n, h }
    }
}

/// The matrices of one likelihood evaluation.
struct Factored {
    /// Lower Cholesky factor of M, row-major.
    l: Vec<f64>,
    /// The kernel's correlation of each pair i < j, in that order (as in [`Pairs`]).
    r: Vec<f64>,
    mu: f64,
    v: f64,
    w: Vec<f64>,
    one_minv_one: f64,
    log_likelihood: f64,
    /// z'M⁻¹z, z the residuals from the trend.
    zw: f64,
}

fn factor(
    pairs: &Pairs,
    y: &[f64],
    kernel: Kernel,
    variance: Variance,
    hyper: &Hyper,
) -> Option<Factored> {
    let n = pairs.n;
    let scale = scales(kernel, &hyper.theta);
    let mut r = vec![0.0; n * (n - 1) / 2];
    kernel::correlations_of_pairs(kernel, &pairs.h, &scale, &mut r);
    let mut m = vec![0.0; n * n];
    let mut l = Vec::new();
    for jitter in [0.0, 1e-10, 1e-8, 1e-6, 1e-4] {
        let mut p = 0;
        for i in 0..n {
            m[i * n + i] = 1.0 + jitter;
            for j in (i + 1)..n {
                m[j * n + i] = hyper.alpha * r[p];
                p += 1;
            }
        }
        if dense::cholesky_in_place(&mut m, n) {
            l = std::mem::take(&mut m);
            break;
        }
        m.iter_mut().for_each(|v| *v = 0.0);
    }
    if l.is_empty() {
        return None;
    }
    let mut minv_one = vec![1.0; n];
    dense::forward_solve(&l, n, &mut minv_one);
    dense::backward_solve(&l, n, &mut minv_one);
    let one_minv_one: f64 = minv_one.iter().sum();
    let mu = dense::dot(&minv_one, y) / one_minv_one;
    let z: Vec<f64> = y.iter().map(|v| v - mu).collect();
    let mut w = z.clone();
    dense::forward_solve(&l, n, &mut w);
    dense::backward_solve(&l, n, &mut w);
    let zw = dense::dot(&z, &w);
    let v = match variance {
        // Constant data (all residuals zero) would give v = 0: floor it, so a flat model
        // exists instead of no model at all.
        Variance::Profiled => (zw / n as f64).max(1e-12),
        Variance::UnitSignal => 1.0 / hyper.alpha,
    };
    if !v.is_finite() {
        return None;
    }
    let log_det: f64 = 2.0 * (0..n).map(|i| l[i * n + i].ln()).sum::<f64>();
    // z'M⁻¹z / v: n exactly when v is profiled.
    let fit = match variance {
        Variance::Profiled => n as f64,
        Variance::UnitSignal => zw / v,
    };
    let log_likelihood =
        -0.5 * (n as f64 * v.ln() + log_det + fit + n as f64 * (2.0 * std::f64::consts::PI).ln());
    Some(Factored {
        l,
        r,
        mu,
        v,
        w,
        one_minv_one,
        log_likelihood,
        zw,
    })
}

/// The concentrated log-likelihood and its gradient with respect to (θ, α).
fn likelihood_and_gradient(
    pairs: &Pairs,
    y: &[f64],
    kernel: Kernel,
    variance: Variance,
    hyper: &Hyper,
) -> Option<(f64, Vec<f64>, f64)> {
    let f = factor(pairs, y, kernel, variance, hyper)?;
    let n = pairs.n;
    let minv = dense::inverse_from_cholesky(&f.l, n);
    let mut g_alpha = 0.0;
    let scale = scales(kernel, &hyper.theta);
    let mut qr = Vec::with_capacity(f.r.len());
    for i in 0..n {
        for (j, r) in ((i + 1)..n).zip(&f.r[qr.len()..]) {
            let q = f.w[i] * f.w[j] / f.v - minv[i * n + j];
            qr.push(q * r);
            g_alpha += q * r;
        }
    }
    let mut g_theta = kernel::weighted_dlog_sums(kernel, &pairs.h, &scale, &qr);
    for (g, t) in g_theta.iter_mut().zip(&hyper.theta) {
        *g *= hyper.alpha / t;
    }
    if variance == Variance::UnitSignal {
        // v = 1/α depends on α: −½(n ln v + z'M⁻¹z / v) adds n/(2α) − ½ z'M⁻¹z.
        g_alpha += n as f64 / (2.0 * hyper.alpha) - 0.5 * f.zw;
    }
    Some((f.log_likelihood, g_theta, g_alpha))
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn check(x: &[Vec<f64>], y: &[f64]) -> Result<usize, GpError> {
    if x.len() < 2 || y.len() != x.len() {
        return Err(GpError::NotEnoughData {
            needed: 2,
            got: x.len().min(y.len()),
        });
    }
    let d = x[0].len();
    for (index, (xi, yi)) in x.iter().zip(y).enumerate() {
        if xi.len() != d {
            return Err(GpError::DimensionMismatch {
                index,
                expected: d,
                got: xi.len(),
            });
        }
        if !yi.is_finite() || xi.iter().any(|v| !v.is_finite()) {
            return Err(GpError::NotFinite(index));
        }
    }
    if d == 0 || d > DIM_MAX {
        return Err(GpError::DimensionMismatch {
            index: 0,
            expected: DIM_MAX,
            got: d,
        });
    }
    Ok(d)
}

/// Most dimensions a GP takes (prediction keeps its per-dimension distances on the
/// stack); the same as the events' `PARAMS_MAX`.
pub const DIM_MAX: usize = 64;

fn standardise(y: &[f64]) -> (Vec<f64>, f64, f64) {
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    let sd = if var > 0.0 { var.sqrt() } else { 1.0 };
    (y.iter().map(|v| (v - mean) / sd).collect(), mean, sd)
}

/// The log-likelihood of (θ, α) with the kernel and variance of `settings` (values
/// standardised first), with its gradient `(∂/∂θ, ∂/∂α)`; the prior is not included.
pub fn log_likelihood_with(
    x: &[Vec<f64>],
    y: &[f64],
    settings: &GpSettings,
    hyper: &Hyper,
) -> Option<(f64, Vec<f64>, f64)> {
    let f = Gp::fitting(x, y, settings).ok()?;
    likelihood_and_gradient(&f.pairs, &f.ys, f.kernel, settings.variance, hyper)
}

/// One likelihood maximisation's problem: the data's pairwise distances, the
/// standardised values, and the smooth reparametrisation of the bounded (θ, α).
struct Fitting<'a> {
    /// The kernel of `settings`, chosen.
    kernel: Kernel,
    /// The noise share's prior (location, variance of its logarithm).
    noise: (f64, f64),
    pairs: Pairs,
    ys: Vec<f64>,
    d: usize,
    settings: &'a GpSettings,
}

impl Fitting<'_> {
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let s = self.settings;
        (s.theta_min.ln(), s.theta_max.ln(), s.alpha_min, s.alpha_max)
    }

    fn decode(&self, eta: &[f64]) -> Hyper {
        let (lt_lo, lt_hi, a_lo, a_hi) = self.bounds();
        Hyper {
            theta: eta[..self.d]
                .iter()
                .map(|e| (lt_lo + (lt_hi - lt_lo) * sigmoid(*e)).exp())
                .collect(),
            alpha: a_lo + (a_hi - a_lo) * sigmoid(eta[self.d]),
        }
    }

    /// The free variables of `hyper`, clamped a little inside the bounds.
    fn encode(&self, hyper: &Hyper) -> Vec<f64> {
        let (lt_lo, lt_hi, a_lo, a_hi) = self.bounds();
        let logit = |u: f64| {
            let u = u.clamp(1e-6, 1.0 - 1e-6);
            (u / (1.0 - u)).ln()
        };
        let mut eta: Vec<f64> = hyper
            .theta
            .iter()
            .map(|t| logit((t.ln() - lt_lo) / (lt_hi - lt_lo)))
            .collect();
        eta.push(logit((hyper.alpha - a_lo) / (a_hi - a_lo)));
        eta
    }

    /// Negative log posterior (log-likelihood + log-prior) and its gradient in η.
    fn objective(&self, eta: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (lt_lo, lt_hi, a_lo, a_hi) = self.bounds();
        let (d, s) = (self.d, self.settings);
        let hyper = self.decode(eta);
        let (ll, mut g_theta, mut g_alpha) =
            likelihood_and_gradient(&self.pairs, &self.ys, self.kernel, s.variance, &hyper)?;
        let (lp, gp_theta, gp_alpha) = log_prior_noise(self.settings.prior, &hyper, self.noise);
        g_theta.iter_mut().zip(&gp_theta).for_each(|(g, p)| *g += p);
        g_alpha += gp_alpha;
        let mut grad = Vec::with_capacity(d + 1);
        for k in 0..d {
            let s = sigmoid(eta[k]);
            grad.push(-g_theta[k] * hyper.theta[k] * (lt_hi - lt_lo) * s * (1.0 - s));
        }
        let s = sigmoid(eta[d]);
        grad.push(-g_alpha * (a_hi - a_lo) * s * (1.0 - s));
        Some((-(ll + lp), grad))
    }

    /// Negative log posterior without the gradient (no inverse): for screening.
    fn value(&self, eta: &[f64]) -> f64 {
        let hyper = self.decode(eta);
        let s = self.settings;
        factor(&self.pairs, &self.ys, self.kernel, s.variance, &hyper).map_or(f64::INFINITY, |f| {
            -(f.log_likelihood + log_prior_noise(self.settings.prior, &hyper, self.noise).0)
        })
    }

    fn minimize_from(&self, eta0: &[f64], iters: usize) -> Option<lbfgs::Minimum> {
        lbfgs::minimize(|eta| self.objective(eta), eta0, iters, 1e-5, 1e-8)
    }
}

/// One kernel's fit and its negative log posterior, or why it failed.
type FitOutcome = Result<(Gp, f64), GpError>;

impl Gp {
    /// Fits the hyper-parameters by maximising the likelihood (times the prior, if any)
    /// from several starts, and conditions on the data. A [`KernelKind::Selected`]
    /// kernel fits each of [`SELECTED_AMONG`] from the same random stream and keeps the
    /// fit of highest posterior.
    pub fn fit(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
        rng: &mut Rng,
    ) -> Result<Gp, GpError> {
        if Kernel::chosen(settings.kernel).is_some() {
            return Gp::fit_one(x, y, settings, rng).map(|(gp, _)| gp);
        }
        // Every kernel's fit draws from its own copy of the same stream, so the fits are
        // independent: the first runs here, the others on threads of their own (here
        // too, where a thread cannot be had), bit for bit what one after the other
        // gives; the caller's stream then moves on as after one fit, so that its next
        // draws are not the fit's again.
        let fit = |kernel: Kernel| {
            let mut own = rng.clone();
            let one = settings.with_kernel(kernel.into());
            (Gp::fit_one(x, y, &one, &mut own), own)
        };
        let fits: Vec<(FitOutcome, Rng)> = std::thread::scope(|scope| {
            let others: Vec<_> = SELECTED_AMONG[1..]
                .iter()
                .map(|&kernel| {
                    std::thread::Builder::new()
                        .name(format!("gp-fit-{kernel:?}"))
                        .spawn_scoped(scope, move || fit(kernel))
                        .map_err(|_| kernel)
                })
                .collect();
            let mut fits = vec![fit(SELECTED_AMONG[0])];
            for other in others {
                fits.push(match other {
                    Ok(thread) => thread
                        .join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
                    Err(kernel) => fit(kernel),
                });
            }
            fits
        });
        let mut best: Option<(Gp, f64)> = None;
        let mut last_error = None;
        for (fit, own) in fits {
            match fit {
                Ok((gp, f)) if best.as_ref().is_none_or(|b| f < b.1) => best = Some((gp, f)),
                Ok(_) => {}
                Err(e) => last_error = Some(e),
            }
            *rng = own;
        }
        best.map(|(gp, _)| gp)
            .ok_or(last_error.unwrap_or(GpError::Singular))
    }

    /// [`Self::fit`] with `settings.kernel`, returning the negative log posterior too.
    fn fit_one(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
        rng: &mut Rng,
    ) -> Result<(Gp, f64), GpError> {
        let fitting = Gp::fitting(x, y, settings)?;
        let d = fitting.d;
        // Screen candidate starts by the objective alone (no gradient, no inverse), then
        // run L-BFGS from the best few. The first candidate is the prior's median, or
        // without a prior long length-scales (θ ≈ 0.5 on [0.01, 2]) and α = 0.75, which
        // suit noisy high-dimensional data.
        let mut candidates: Vec<Vec<f64>> = Vec::with_capacity(settings.screened.max(1));
        candidates.push(match prior_start(settings.prior, d, settings) {
            Some(mode) => fitting.encode(&mode),
            None => vec![1.1; d + 1],
        });
        while candidates.len() < settings.screened.max(settings.starts).max(1) {
            candidates.push((0..=d).map(|_| 6.0 * rng.uniform() - 3.0).collect());
        }
        let mut screened: Vec<(f64, Vec<f64>)> = candidates
            .into_iter()
            .map(|eta| (fitting.value(&eta), eta))
            .collect();
        screened.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut best: Option<lbfgs::Minimum> = None;
        for (_, eta0) in screened.iter().take(settings.starts.max(1)) {
            if let Some(m) = fitting.minimize_from(eta0, settings.iters_max) {
                if best.as_ref().is_none_or(|b| m.f < b.f) {
                    best = Some(m);
                }
            }
        }
        let best = best.ok_or(GpError::Singular)?;
        Ok((
            Gp::conditioned(x, y, settings, fitting.decode(&best.x))?,
            best.f,
        ))
    }

    /// Fits by one local maximisation of at most `iters` steps from `start` (a warm start
    /// from an earlier fit), and conditions on the data. Falls back to `start` (clamped
    /// into the bounds) where the search fails.
    pub fn refine(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
        start: &Hyper,
        iters: usize,
    ) -> Result<Gp, GpError> {
        let fitting = Gp::fitting(x, y, settings)?;
        if start.theta.len() != fitting.d {
            return Err(GpError::DimensionMismatch {
                index: 0,
                expected: fitting.d,
                got: start.theta.len(),
            });
        }
        let eta0 = fitting.encode(start);
        let hyper = match fitting.minimize_from(&eta0, iters) {
            Some(m) if m.f.is_finite() => fitting.decode(&m.x),
            _ => fitting.decode(&eta0),
        };
        Gp::conditioned(x, y, settings, hyper)
    }

    fn fitting<'a>(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &'a GpSettings,
    ) -> Result<Fitting<'a>, GpError> {
        let kernel = Kernel::chosen(settings.kernel).ok_or(GpError::KernelNotChosen)?;
        let d = check(x, y)?;
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let pairs = Pairs::new(&flat, x.len(), d);
        let (ys, _, sd) = standardise(y);
        let noise = match settings.noise_variance {
            Some(tau2) if tau2 > 0.0 && tau2.is_finite() => (
                (tau2 / (sd * sd))
                    .clamp(KNOWN_SHARE_MIN, KNOWN_SHARE_MAX)
                    .ln(),
                KNOWN_SHARE_LOG_VARIANCE,
            ),
            _ => NOISE_SHARE_PRIOR,
        };
        Ok(Fitting {
            noise,
            kernel,
            pairs,
            ys,
            d,
            settings,
        })
    }

    /// Conditions on the data with given hyper-parameters (no likelihood maximisation),
    /// the process variance profiled.
    pub fn with_hyper(
        x: &[Vec<f64>],
        y: &[f64],
        kernel: KernelKind,
        hyper: Hyper,
    ) -> Result<Gp, GpError> {
        let settings = GpSettings {
            kernel,
            ..GpSettings::default()
        };
        Gp::conditioned(x, y, &settings, hyper)
    }

    /// Conditions on the data with given hyper-parameters and the kernel and variance of
    /// `settings` (no likelihood maximisation).
    pub fn conditioned(
        x: &[Vec<f64>],
        y: &[f64],
        settings: &GpSettings,
        hyper: Hyper,
    ) -> Result<Gp, GpError> {
        let kernel = Kernel::chosen(settings.kernel).ok_or(GpError::KernelNotChosen)?;
        let d = check(x, y)?;
        if hyper.theta.len() != d {
            return Err(GpError::DimensionMismatch {
                index: 0,
                expected: d,
                got: hyper.theta.len(),
            });
        }
        let n = x.len();
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let pairs = Pairs::new(&flat, n, d);
        let (ys, y_mean, y_sd) = standardise(y);
        let f = factor(&pairs, &ys, kernel, settings.variance, &hyper).ok_or(GpError::Singular)?;
        let l = f.l;
        let mut linv_one = vec![1.0; n];
        dense::forward_solve(&l, n, &mut linv_one);
        // The shapes every prediction relies on; cheap, so kept in release.
        assert_eq!(flat.len(), n * d, "GP design is not n × d");
        assert_eq!(l.len(), n * n, "GP Cholesky factor is not n × n");
        assert_eq!(f.w.len(), n, "GP weights are not n");
        let scale = scales(kernel, &hyper.theta);
        let xs = flat
            .chunks_exact(d)
            .flat_map(|p| p.iter().zip(&scale).map(|(v, s)| v * s))
            .collect();
        Ok(Gp {
            kernel,
            d,
            n,
            scale,
            xs,
            hyper,
            y_mean,
            y_sd,
            mu: f.mu,
            v: f.v,
            l,
            w: f.w,
            linv_one,
            one_minv_one: f.one_minv_one,
            log_likelihood: f.log_likelihood,
            prior: None,
        })
    }

    /// This model, fitted on the residuals `y − prior(x)`, predicting `prior(x)` plus its
    /// own posterior mean: the prior shifts the mean, never the variance.
    /// `None` leaves the model as it is.
    pub fn with_prior_mean(mut self, prior: Option<Arc<PriorMean>>) -> Gp {
        if prior.is_some() {
            self.prior = prior;
        }
        self
    }

    /// The prior mean the model's predictions include, if any.
    pub fn prior_mean(&self) -> Option<&Arc<PriorMean>> {
        self.prior.as_ref()
    }

    /// The kernel the model was fitted with.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The fitted hyper-parameters.
    pub fn hyper(&self) -> &Hyper {
        &self.hyper
    }

    /// The maximised concentrated log-likelihood.
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    /// Noise sd τ of one observation, in the units of the observations.
    pub fn noise_sd(&self) -> f64 {
        (self.v * (1.0 - self.hyper.alpha)).max(0.0).sqrt() * self.y_sd
    }

    /// Signal sd σ, in the units of the observations.
    pub fn signal_sd(&self) -> f64 {
        (self.v * self.hyper.alpha).sqrt() * self.y_sd
    }

    /// Number of observations.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the model has no observations (never true for a fitted model).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Posterior at one point.
    pub fn predict(&self, x: &[f64]) -> Prediction {
        self.predict_many(std::slice::from_ref(&x.to_vec()))[0]
    }

    /// Posterior at many points (each exactly as [`Self::predict`] would give it).
    pub fn predict_many(&self, xs: &[Vec<f64>]) -> Vec<Prediction> {
        let mut out = Vec::with_capacity(xs.len());
        let mut block = Block::new(self, xs.len());
        for chunk in xs.chunks(BLOCK) {
            block.solve(self, chunk, None);
            out.extend(block.solved.iter().map(|s| s.prediction));
        }
        out
    }

    /// The posterior mean alone at one point (no variance: cheaper by a triangular
    /// solve), prior mean included.
    pub fn mean_at(&self, x: &[f64]) -> f64 {
        let mut scaled = [0.0f64; DIM_MAX];
        let scaled = self.scale_into(x, &mut scaled);
        let weighted = self
            .xs
            .chunks_exact(self.d)
            .zip(&self.w)
            .map(|(xi, wi)| correlation_between(self.kernel, scaled, xi) * wi)
            .fold(0.0, |acc, v| acc + v);
        self.mean_from(x, weighted)
    }

    /// `x` multiplied by the kernel's per-dimension scales, in `buf`.
    fn scale_into<'b>(&self, x: &[f64], buf: &'b mut [f64; DIM_MAX]) -> &'b [f64] {
        let d = self.d;
        // A point of another dimension would be silently cut short by the zips below.
        assert_eq!(
            x.len(),
            d,
            "GP of dimension {d} asked at a point of dimension {}",
            x.len()
        );
        for ((b, v), s) in buf.iter_mut().zip(x).zip(&self.scale) {
            *b = v * s;
        }
        &buf[..d]
    }

    /// The posterior mean at `x` in the units of the observations, prior mean included,
    /// from the weighted correlations.
    fn mean_from(&self, x: &[f64], weighted: f64) -> f64 {
        let offset = self.prior.as_ref().map_or(0.0, |p| p.at(x));
        offset + self.y_mean + self.y_sd * (self.mu + self.hyper.alpha * weighted)
    }

    /// A point whose posterior covariance with others [`Self::predict_against`] gives:
    /// its prediction and its solved correlations, computed once.
    pub fn reference(&self, x: &[f64]) -> Reference {
        let mut block = Block::new(self, 1);
        block.solve(self, std::slice::from_ref(&x.to_vec()), None);
        let s = block.solved[0];
        Reference {
            x: x.to_vec(),
            prediction: s.prediction,
            b: block.column(0),
            trend: s.trend,
        }
    }

    /// The posterior at each of `xs` with its covariance with `reference` (units of
    /// the observations squared): what a criterion comparing a candidate with the
    /// incumbent needs, since both are uncertain and correlated.
    pub fn predict_against(
        &self,
        xs: &[Vec<f64>],
        reference: &Reference,
    ) -> Vec<(Prediction, f64)> {
        let mut scaled = [0.0f64; DIM_MAX];
        let at = self.scale_into(&reference.x, &mut scaled);
        let mut out = Vec::with_capacity(xs.len());
        let mut block = Block::new(self, xs.len());
        for chunk in xs.chunks(BLOCK) {
            block.solve(self, chunk, Some(&reference.b));
            for (x, s) in chunk.iter().zip(&block.solved) {
                let mut candidate = [0.0f64; DIM_MAX];
                let candidate = self.scale_into(x, &mut candidate);
                let r = correlation_between(self.kernel, candidate, at);
                let cov = self.v
                    * (self.hyper.alpha * r - s.against
                        + s.trend * reference.trend / self.one_minv_one);
                out.push((s.prediction, cov * self.y_sd * self.y_sd));
            }
        }
        out
    }
}

/// Points predicted together: a block's solved correlations stay in cache, and the
/// triangular solve runs along the block (contiguous, vectorised) instead of along
/// one point's short rows.
const BLOCK: usize = 32;
const _: () = assert!(BLOCK <= crate::kernel::ALONG_MAX);

/// What one point of a block yields.
#[derive(Debug, Clone, Copy)]
struct Solved {
    prediction: Prediction,
    /// 1 − b·L⁻¹1, b = L⁻¹(α r(x)): the point's share of the trend's uncertainty.
    trend: f64,
    /// b · the `against` vector, when one was given.
    against: f64,
}

/// Workspace of a block prediction: the points scaled by the kernel's factors,
/// dimension-major (d × m, what [`correlations_along`] takes), and their solved
/// correlations b_j = L⁻¹(α r(x_j)), observation-major (n × m).
struct Block {
    points: Vec<f64>,
    b: Vec<f64>,
    m: usize,
    solved: Vec<Solved>,
}

impl Block {
    fn new(gp: &Gp, points: usize) -> Block {
        let m = points.clamp(1, BLOCK);
        Block {
            points: vec![0.0; m * gp.d],
            b: vec![0.0; m * gp.n],
            m,
            solved: Vec::with_capacity(m),
        }
    }

    /// Column `j` of the solved correlations: b_j.
    fn column(&self, j: usize) -> Vec<f64> {
        self.b.chunks_exact(self.m).map(|row| row[j]).collect()
    }

    /// Predicts the (at most `BLOCK`) points `xs`; with `against`, also each b_j · it.
    fn solve(&mut self, gp: &Gp, xs: &[Vec<f64>], against: Option<&[f64]>) {
        solve_block(self, gp, xs, against);
    }
}

dense::wide_fn! {
    /// [`Block::solve`]'s body, built for the machine's widest vectors.
    fn solve_block(block: &mut Block, gp: &Gp, xs: &[Vec<f64>], against: Option<&[f64]>) {
        block.solve_portable(gp, xs, against)
    }
}

/// Row i of the block's forward solve on columns `j..j + W`, before the division by
/// L[i, i]: (α r)[i, j..] − Σ_{k<i} L[i, k] B[k, j..], in k's order.
#[inline(always)]
fn solve_chunk<const W: usize>(row: &mut [f64], done: &[f64], l_row: &[f64], m: usize, j: usize) {
    let mut acc: [f64; W] = row[j..j + W].try_into().expect("W values");
    let terms = l_row.iter().zip(done.chunks_exact(m));
    dense::accumulate(&mut acc, terms.map(|(c, r)| (-c, &r[j..])));
    row[j..j + W].copy_from_slice(&acc);
}

impl Block {
    #[inline(always)]
    fn solve_portable(&mut self, gp: &Gp, xs: &[Vec<f64>], against: Option<&[f64]>) {
        let (n, d, m) = (gp.n, gp.d, xs.len());
        assert!(m <= self.m, "a block holds at most {} points", self.m);
        let alpha = gp.hyper.alpha;
        // The points scaled, dimension-major (m values of coordinate 0, then of 1, …).
        let points = &mut self.points[..m * d];
        for (j, x) in xs.iter().enumerate() {
            let mut scaled = [0.0f64; DIM_MAX];
            for (k, v) in gp.scale_into(x, &mut scaled).iter().enumerate() {
                points[k * m + j] = *v;
            }
        }
        let b = &mut self.b[..n * m];
        // α r(x_j) for every observation i (row i), and the mean's weighted sums.
        let mut weighted = vec![0.0; m];
        for ((xi, wi), row) in gp.xs.chunks_exact(d).zip(&gp.w).zip(b.chunks_exact_mut(m)) {
            correlations_along(gp.kernel, points, xi, row);
            for (v, acc) in row.iter_mut().zip(&mut weighted) {
                *acc += *v * wi;
                *v *= alpha;
            }
        }
        // L B = (α r(x_j))_j, forward, row by row along the block; with the sums the
        // variance needs as each row is done.
        let mut squares = vec![0.0; m];
        let mut ones = vec![0.0; m];
        let mut dots = vec![0.0; m];
        for i in 0..n {
            let (done, rest) = b.split_at_mut(i * m);
            let row = &mut rest[..m];
            dense::for_chunks!(0, m, solve_chunk(row, done, &gp.l[i * n..i * n + i], m));
            let diag = gp.l[i * n + i];
            let one = gp.linv_one[i];
            let other = against.map_or(0.0, |a| a[i]);
            for j in 0..m {
                row[j] /= diag;
                squares[j] += row[j] * row[j];
                ones[j] += row[j] * one;
                dots[j] += row[j] * other;
            }
        }
        self.solved.clear();
        for (j, x) in xs.iter().enumerate() {
            let trend = 1.0 - ones[j];
            let var = gp.v * (alpha - squares[j] + trend * trend / gp.one_minv_one);
            self.solved.push(Solved {
                prediction: Prediction {
                    mean: gp.mean_from(x, weighted[j]),
                    sd: gp.y_sd * var.max(0.0).sqrt(),
                },
                trend,
                against: dots[j],
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prior_gradients_match_finite_differences() {
        let hyper = Hyper {
            theta: vec![0.07, 0.6, 1.9],
            alpha: 0.83,
        };
        for prior in [
            HyperPrior::DimensionScaled,
            HyperPrior::DimensionScaledLogShare,
        ] {
            for noise in [NOISE_SHARE_PRIOR, (-1.5, KNOWN_SHARE_LOG_VARIANCE)] {
                let (_, g_theta, g_alpha) = log_prior_noise(prior, &hyper, noise);
                let at = |h: &Hyper| log_prior_noise(prior, h, noise).0;
                for (k, g) in g_theta.iter().enumerate() {
                    let step = 1e-6 * hyper.theta[k];
                    let (mut up, mut down) = (hyper.clone(), hyper.clone());
                    up.theta[k] += step;
                    down.theta[k] -= step;
                    let fd = (at(&up) - at(&down)) / (2.0 * step);
                    assert!((fd - g).abs() < 1e-5 * (1.0 + fd.abs()), "{prior:?} θ{k}");
                }
                let (mut up, mut down) = (hyper.clone(), hyper.clone());
                up.alpha += 1e-7;
                down.alpha -= 1e-7;
                let fd = (at(&up) - at(&down)) / 2e-7;
                assert!(
                    (fd - g_alpha).abs() < 1e-4 * (1.0 + fd.abs()),
                    "{prior:?} α: {fd} vs {g_alpha}"
                );
            }
        }
        // Only the Jacobian differs: the log-share form rewards a small share less.
        let small = Hyper {
            alpha: 0.999,
            ..hyper.clone()
        };
        let gain = |p: HyperPrior| log_prior(p, &small).0 - log_prior(p, &hyper).0;
        assert!(
            gain(HyperPrior::DimensionScaled) > gain(HyperPrior::DimensionScaledLogShare) + 1.0
        );
    }
}
