//! Infill criteria, all in minimisation form (the optimiser negates scores to be
//! maximised) and all returned as "larger is better" values for the maximiser.

use super::gp::{Gp, Prediction, Reference};
use super::normal;

/// Which criterion, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Criterion {
    /// Expected Quantile Improvement at quantile level `beta` (Picheny et al. 2013).
    Eqi {
        /// Quantile level β ∈ (0, 1); 0.7 in the paper.
        beta: f64,
        /// mlrMBO's variant (τ for τ² in m_Q, nugget added to s) instead of the paper's.
        paper_compat: bool,
    },
    /// Expected Improvement over the best posterior mean at the evaluated points.
    Ei,
    /// Noisy Expected Improvement over the incumbent (the evaluated point of best
    /// posterior mean), its uncertainty and its correlation with the candidate included:
    /// E[max(f(x*) − f(x), 0)] under the joint posterior — the one-incumbent form of
    /// Letham et al.'s noisy EI (BoTorch's qLogNEI averages over all incumbents). At
    /// the incumbent itself it is zero, so it never re-evaluates a point for the noise.
    NoisyEi,
    /// Lower confidence bound m − κ s (returned negated).
    ConfidenceBound {
        /// Exploration weight κ.
        kappa: f64,
    },
}

/// A criterion bound to a fitted model and its evaluated points, ready to score
/// candidates. Scores are comparable within one `Acquisition` only.
#[derive(Debug, Clone)]
pub struct Acquisition<'a> {
    gp: &'a Gp,
    criterion: Criterion,
    /// q_min for EQI, m_min for EI.
    threshold: f64,
    quantile: f64,
    tau: f64,
    /// The incumbent, for [`Criterion::NoisyEi`].
    incumbent: Option<Reference>,
}

/// EQI's m_Q and s_Q for a prediction, with noise sd `tau`, in either variant.
pub fn eqi_moments(p: Prediction, tau: f64, beta_quantile: f64, paper_compat: bool) -> (f64, f64) {
    let tau2 = tau * tau;
    if paper_compat {
        let s2 = p.sd * p.sd + tau2;
        let m_q = p.mean + beta_quantile * (tau * s2 / (tau + s2)).sqrt();
        (m_q, s2 / (tau2 + s2).sqrt())
    } else {
        let s2 = p.sd * p.sd;
        let m_q = p.mean + beta_quantile * (tau2 * s2 / (tau2 + s2)).sqrt();
        (m_q, s2 / (tau2 + s2).sqrt())
    }
}

/// EQI value: (q_min − m_Q)Φ(u) + s_Q φ(u), u = (q_min − m_Q)/s_Q.
pub fn eqi_value(q_min: f64, m_q: f64, s_q: f64) -> f64 {
    if s_q <= 0.0 {
        return (q_min - m_q).max(0.0);
    }
    let u = (q_min - m_q) / s_q;
    (q_min - m_q) * normal::cdf(u) + s_q * normal::pdf(u)
}

impl<'a> Acquisition<'a> {
    /// Binds `criterion` to `gp`, whose evaluated points are `design`.
    pub fn new(gp: &'a Gp, criterion: Criterion, design: &[Vec<f64>]) -> Acquisition<'a> {
        let tau = gp.noise_sd();
        let at_design = gp.predict_many(design);
        let incumbent = match criterion {
            Criterion::NoisyEi => at_design
                .iter()
                .zip(design)
                .min_by(|a, b| a.0.mean.total_cmp(&b.0.mean))
                .map(|(_, x)| gp.reference(x)),
            _ => None,
        };
        let (threshold, quantile) = match criterion {
            Criterion::Eqi { beta, paper_compat } => {
                let z = normal::quantile(beta);
                let q_min = at_design
                    .iter()
                    .map(|p| {
                        let s = if paper_compat {
                            (p.sd * p.sd + tau * tau).sqrt()
                        } else {
                            p.sd
                        };
                        p.mean + z * s
                    })
                    .fold(f64::INFINITY, f64::min);
                (q_min, z)
            }
            Criterion::Ei | Criterion::NoisyEi => (
                at_design
                    .iter()
                    .map(|p| p.mean)
                    .fold(f64::INFINITY, f64::min),
                0.0,
            ),
            Criterion::ConfidenceBound { .. } => (0.0, 0.0),
        };
        Acquisition {
            gp,
            criterion,
            threshold,
            quantile,
            tau,
            incumbent,
        }
    }

    /// The criterion's value at a prediction (larger is better).
    pub fn value(&self, p: Prediction) -> f64 {
        match self.criterion {
            Criterion::Eqi { paper_compat, .. } => {
                let (m_q, s_q) = eqi_moments(p, self.tau, self.quantile, paper_compat);
                eqi_value(self.threshold, m_q, s_q)
            }
            Criterion::Ei => eqi_value(self.threshold, p.mean, p.sd),
            // Without the covariance (a prediction alone), as if independent.
            Criterion::NoisyEi => {
                let r = self.incumbent.as_ref().map_or(p, |r| r.prediction);
                eqi_value(r.mean, p.mean, (p.sd * p.sd + r.sd * r.sd).sqrt())
            }
            Criterion::ConfidenceBound { kappa } => -(p.mean - kappa * p.sd),
        }
    }

    /// A monotone transform of [`value`](Self::value) that keeps its resolution where
    /// the value underflows (log of the improvement criteria): what the maximiser ranks.
    pub fn rank_value(&self, p: Prediction) -> f64 {
        let (gap, s) = match self.criterion {
            Criterion::Eqi { paper_compat, .. } => {
                let (m_q, s_q) = eqi_moments(p, self.tau, self.quantile, paper_compat);
                (self.threshold - m_q, s_q)
            }
            Criterion::Ei => (self.threshold - p.mean, p.sd),
            Criterion::NoisyEi => {
                let r = self.incumbent.as_ref().map_or(p, |r| r.prediction);
                (r.mean - p.mean, (p.sd * p.sd + r.sd * r.sd).sqrt())
            }
            Criterion::ConfidenceBound { .. } => return self.value(p),
        };
        log_improvement(gap, s)
    }

    /// Rank values of many points at once.
    pub fn rank_many(&self, xs: &[Vec<f64>]) -> Vec<f64> {
        if let (Criterion::NoisyEi, Some(r)) = (self.criterion, &self.incumbent) {
            let (m, s2) = (r.prediction.mean, r.prediction.sd * r.prediction.sd);
            return self
                .gp
                .predict_against(xs, r)
                .into_iter()
                .map(|(p, cov)| {
                    let var = p.sd * p.sd + s2 - 2.0 * cov;
                    log_improvement(m - p.mean, var.max(0.0).sqrt())
                })
                .collect();
        }
        self.gp
            .predict_many(xs)
            .into_iter()
            .map(|p| self.rank_value(p))
            .collect()
    }
}

/// ln of the improvement criterion (gap)Φ(gap/s) + sφ(gap/s), resolved where it underflows.
fn log_improvement(gap: f64, s: f64) -> f64 {
    if s <= 1e-300 {
        return if gap > 0.0 {
            gap.ln()
        } else {
            f64::NEG_INFINITY
        };
    }
    s.ln() + normal::log_ei_kernel(gap / s)
}
