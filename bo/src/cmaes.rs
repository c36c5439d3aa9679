//! CMA-ES (Hansen's covariance matrix adaptation evolution strategy) on a box, with
//! IPOP restarts: the population doubles at each restart, and restarts begin at uniform
//! random points. Candidates outside the box are evaluated at their projection onto it
//! and ranked behind in proportion to how far out they were.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use super::rng::Rng;

/// Settings of one minimisation.
#[derive(Debug, Clone, PartialEq)]
pub struct CmaesSettings {
    /// Initial step size as a fraction of each dimension's range.
    pub sigma0: f64,
    /// Objective evaluations over all restarts: a run that has not converged when they
    /// are spent ends the search (with the default settings, in 6–9 dimensions the
    /// first run spends them all; docs/optimiser.md, "The acquisition's optimiser").
    pub evals_max: usize,
    /// Restarts after the first run.
    pub restarts: usize,
    /// Stop a run when every coordinate's step is below this (fraction of range).
    pub tol_x: f64,
    /// Stop a run when the best values of recent generations differ by less than this.
    pub tol_fun: f64,
    /// Population of the first run (`None`: 4 + ⌊3 ln d⌋).
    pub popsize: Option<usize>,
    /// Random candidates the optimiser screens by the criterion to choose the runs'
    /// starting points (0: the first run starts at the best evaluated point and restarts
    /// at uniform random points, as in the paper's mlrMBO + cmaesr).
    pub screen: usize,
}

impl CmaesSettings {
    /// The paper's maximiser: 2 000 evaluations, the first run at the best evaluated
    /// point, restarts at random.
    pub fn paper() -> CmaesSettings {
        CmaesSettings {
            evals_max: 2_000,
            screen: 0,
            ..CmaesSettings::default()
        }
    }
}

impl CmaesSettings {
    /// A single local run from its start (small first step, no restart): how the
    /// recommendation refines the best evaluated point on the final model. Spelled out
    /// and frozen, not derived from [`CmaesSettings::default`]: a run's recorded engine
    /// settings do not include it, so a changed default must not change it.
    pub fn local_search() -> CmaesSettings {
        CmaesSettings {
            sigma0: 0.05,
            evals_max: 1_000,
            restarts: 0,
            tol_x: 1e-6,
            tol_fun: 1e-9,
            popsize: None,
            screen: 512,
        }
    }
}

impl Default for CmaesSettings {
    /// Engram's: 512 screened candidates choose the starts, 1 000 evaluations (no worse
    /// than 2 000 on the paired ablation of `bench/peers.py`, docs/optimiser.md, at half
    /// the cost; nor than sharing them out among the starts or 4 000).
    fn default() -> Self {
        CmaesSettings {
            sigma0: 0.25,
            evals_max: 1_000,
            restarts: 3,
            tol_x: 1e-6,
            tol_fun: 1e-9,
            popsize: None,
            screen: 512,
        }
    }
}

/// The best point found.
#[derive(Debug, Clone)]
pub struct CmaesResult {
    /// Best point (inside the box).
    pub x: Vec<f64>,
    /// Its value.
    pub f: f64,
    /// Evaluations used.
    pub evals: usize,
    /// Runs made (1 + restarts used).
    pub runs: usize,
}

/// Minimises `f`, which scores a whole population at once, over the box
/// [`lower`, `upper`], starting the first run at `x0`.
pub fn minimize(
    f: &mut dyn FnMut(&[Vec<f64>]) -> Vec<f64>,
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    settings: &CmaesSettings,
    rng: &mut Rng,
) -> CmaesResult {
    minimize_from(
        f,
        std::slice::from_ref(&x0.to_vec()),
        lower,
        upper,
        settings,
        rng,
    )
}

/// [`minimize`] with a starting point per run: run `r` starts at `starts[r]` while there
/// are any, then at uniform random points. `starts` must not be empty.
pub fn minimize_from(
    f: &mut dyn FnMut(&[Vec<f64>]) -> Vec<f64>,
    starts: &[Vec<f64>],
    lower: &[f64],
    upper: &[f64],
    settings: &CmaesSettings,
    rng: &mut Rng,
) -> CmaesResult {
    assert!(!starts.is_empty(), "CMA-ES needs a starting point");
    let x0 = &starts[0];
    let n = x0.len();
    let range: Vec<f64> = lower.iter().zip(upper).map(|(l, u)| u - l).collect();
    let clamp = |x: &[f64]| -> Vec<f64> {
        x.iter()
            .zip(lower.iter().zip(upper))
            .map(|(v, (l, u))| v.clamp(*l, *u))
            .collect()
    };
    let mut best = CmaesResult {
        x: clamp(x0),
        f: f64::INFINITY,
        evals: 0,
        runs: 0,
    };
    let base_lambda = settings
        .popsize
        .unwrap_or(4 + (3.0 * (n as f64).ln()).floor() as usize)
        .max(4);
    for run in 0..=settings.restarts {
        if best.evals >= settings.evals_max {
            break;
        }
        let start: Vec<f64> = if let Some(s) = starts.get(run) {
            clamp(s)
        } else {
            lower
                .iter()
                .zip(&range)
                .map(|(l, r)| l + r * rng.uniform())
                .collect()
        };
        best.runs += 1;
        let lambda = base_lambda << run.min(6);
        one_run(f, &start, lower, &range, lambda, settings, rng, &mut best);
    }
    best
}

#[allow(clippy::too_many_arguments)]
fn one_run(
    f: &mut dyn FnMut(&[Vec<f64>]) -> Vec<f64>,
    start: &[f64],
    lower: &[f64],
    range: &[f64],
    lambda: usize,
    settings: &CmaesSettings,
    rng: &mut Rng,
    best: &mut CmaesResult,
) {
    let n = start.len();
    let nf = n as f64;
    let mu = lambda / 2;
    let raw: Vec<f64> = (0..mu)
        .map(|i| (mu as f64 + 0.5).ln() - ((i + 1) as f64).ln())
        .collect();
    let wsum: f64 = raw.iter().sum();
    let weights: Vec<f64> = raw.iter().map(|w| w / wsum).collect();
    let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
    let cs = (mueff + 2.0) / (nf + mueff + 5.0);
    let ds = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
    let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
    let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
    let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
    let chin = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

    // Work in coordinates scaled to the box so one σ fits every dimension.
    let to_x =
        |u: &DVector<f64>| -> Vec<f64> { (0..n).map(|k| lower[k] + u[k] * range[k]).collect() };
    let mut mean = DVector::from_iterator(n, (0..n).map(|k| (start[k] - lower[k]) / range[k]));
    let mut sigma = settings.sigma0;
    let mut c = DMatrix::<f64>::identity(n, n);
    let mut b = DMatrix::<f64>::identity(n, n);
    let mut dvec = DVector::from_element(n, 1.0);
    let mut ps = DVector::zeros(n);
    let mut pc = DVector::zeros(n);
    let mut history: Vec<f64> = Vec::new();
    let mut generation = 0usize;
    while best.evals + lambda <= settings.evals_max.max(lambda) {
        generation += 1;
        let mut ys = Vec::with_capacity(lambda);
        let mut us = Vec::with_capacity(lambda);
        for _ in 0..lambda {
            let z = DVector::from_iterator(n, (0..n).map(|_| rng.normal()));
            let y = &b * z.component_mul(&dvec);
            us.push(&mean + sigma * &y);
            ys.push(y);
        }
        let repaired: Vec<Vec<f64>> = us
            .iter()
            .map(|u| to_x(&u.map(|v| v.clamp(0.0, 1.0))))
            .collect();
        let values = f(&repaired);
        best.evals += lambda;
        let out: Vec<f64> = us
            .iter()
            .map(|u| {
                u.iter()
                    .map(|v| (v - v.clamp(0.0, 1.0)).powi(2))
                    .sum::<f64>()
            })
            .collect();
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let spread = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - finite.iter().copied().fold(f64::INFINITY, f64::min);
        let penalty_scale = if spread.is_finite() && spread > 0.0 {
            spread * 10.0
        } else {
            1.0
        };
        let fitness: Vec<f64> = values
            .iter()
            .zip(&out)
            .map(|(v, o)| {
                if v.is_finite() {
                    v + penalty_scale * o
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        for (v, x) in values.iter().zip(&repaired) {
            if v.is_finite() && *v < best.f {
                best.f = *v;
                best.x = x.clone();
            }
        }
        let mut order: Vec<usize> = (0..lambda).collect();
        order.sort_by(|&i, &j| fitness[i].total_cmp(&fitness[j]));
        history.push(fitness[order[0]]);

        mean = DVector::zeros(n);
        let mut yw = DVector::zeros(n);
        for (w, &i) in weights.iter().zip(&order) {
            mean += *w * &us[i];
            yw += *w * &ys[i];
        }
        // C^{-1/2} y_w = B D^{-1} Bᵀ y_w.
        let cinv_yw = &b * (b.transpose() * &yw).component_div(&dvec);
        ps = (1.0 - cs) * &ps + (cs * (2.0 - cs) * mueff).sqrt() * cinv_yw;
        let ps_norm = ps.norm();
        let hsig = ps_norm / (1.0 - (1.0 - cs).powi(2 * generation as i32)).sqrt() / chin
            < 1.4 + 2.0 / (nf + 1.0);
        let hs = if hsig { 1.0 } else { 0.0 };
        pc = (1.0 - cc) * &pc + hs * (cc * (2.0 - cc) * mueff).sqrt() * &yw;
        let mut rank_mu = DMatrix::<f64>::zeros(n, n);
        for (w, &i) in weights.iter().zip(&order) {
            rank_mu += *w * &ys[i] * ys[i].transpose();
        }
        c = (1.0 - c1 - cmu) * &c
            + c1 * (&pc * pc.transpose() + (1.0 - hs) * cc * (2.0 - cc) * &c)
            + cmu * rank_mu;
        sigma *= ((cs / ds) * (ps_norm / chin - 1.0)).exp();

        // Decompose C (symmetrised) for the next generation.
        let sym = (&c + c.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        if eig.eigenvalues.iter().any(|v| !v.is_finite()) {
            break;
        }
        b = eig.eigenvectors;
        dvec = eig.eigenvalues.map(|v| v.max(1e-20).sqrt());

        // Termination of this run.
        let dmax = dvec.iter().copied().fold(0.0, f64::max);
        let dmin = dvec.iter().copied().fold(f64::INFINITY, f64::min);
        if sigma * dmax < settings.tol_x || (dmax / dmin).powi(2) > 1e14 || !sigma.is_finite() {
            break;
        }
        let window = 10 + (30.0 * nf / lambda as f64).ceil() as usize;
        if history.len() > window {
            let recent = &history[history.len() - window..];
            let hi = recent.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lo = recent.iter().copied().fold(f64::INFINITY, f64::min);
            if hi - lo < settings.tol_fun {
                break;
            }
        }
    }
}
