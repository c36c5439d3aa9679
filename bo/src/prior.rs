//! Transfer by a prior mean: a similar object's trials, modelled once, become the prior
//! mean of a new run's model, which then learns only how the new object differs
//! (residual stacking, as in Golovin et al. 2017, "Google Vizier", §3.3).
//!
//! How much the source counts is the product of two weights in \[0, 1\]: the visual
//! similarity of the two objects (so a dissimilar source fades out before any trial is
//! made), and what the new run's own trials say — the least-squares slope of its scores
//! on the source model's predictions at the same points, clamped into \[0, 1\] (so a
//! source that does not predict the new object fades out as evidence comes in). With
//! the weight at 0 the model is the cold-start model exactly.

use std::sync::Arc;

use super::gp::{Gp, GpError, GpSettings};
use super::rng::Rng;

/// A source's trials as handed to a run: points of the run's unit cube and their
/// values in the run's minimisation form, with the similarity weight.
#[derive(Debug, Clone, PartialEq)]
pub struct SourcePrior {
    /// The source trials' points (unit cube).
    pub points: Vec<Vec<f64>>,
    /// Their values, in minimisation form (negated scores for a maximised score).
    pub values: Vec<f64>,
    /// Visual similarity weight in \[0, 1\].
    pub similarity_weight: f64,
}

/// The source model scaled by its weight: what a run's model adds to its predictions.
#[derive(Debug, Clone)]
pub struct PriorMean {
    source: Arc<Gp>,
    weight: f64,
}

impl PriorMean {
    /// The prior `weight · (source model's mean)`.
    pub fn new(source: Arc<Gp>, weight: f64) -> PriorMean {
        PriorMean { source, weight }
    }

    /// The prior's value at `x`.
    pub fn at(&self, x: &[f64]) -> f64 {
        if self.weight == 0.0 {
            0.0
        } else {
            self.weight * self.source.mean_at(x)
        }
    }

    /// The weight the source model is scaled by.
    pub fn weight(&self) -> f64 {
        self.weight
    }
}

/// Fits the model of a source's trials; `None` with fewer than two points or when they
/// cannot be modelled (a constant source says nothing about where to look).
pub fn fit_source(
    source: &SourcePrior,
    settings: &GpSettings,
    rng: &mut Rng,
) -> Result<Option<Arc<Gp>>, GpError> {
    if source.points.len() < 2 {
        return Ok(None);
    }
    match Gp::fit(&source.points, &source.values, settings, rng) {
        Ok(gp) => Ok(Some(Arc::new(gp))),
        Err(GpError::Singular) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The data weight: the least-squares slope of `y` on `prior` (the source model's
/// predictions at the same points), clamped into \[0, 1\]; 0 when the predictions do
/// not vary or there are fewer than three points.
pub fn data_weight(prior: &[f64], y: &[f64]) -> f64 {
    let n = prior.len().min(y.len());
    if n < 3 {
        return 0.0;
    }
    let (mp, my) = (
        prior[..n].iter().sum::<f64>() / n as f64,
        y[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (p, v) in prior[..n].iter().zip(&y[..n]) {
        sxy += (p - mp) * (v - my);
        sxx += (p - mp) * (p - mp);
    }
    // Predictions that do not vary (or are not finite) carry no slope.
    if sxx.is_nan() || sxx <= 1e-12 * (1.0 + mp * mp) || !sxy.is_finite() {
        return 0.0;
    }
    (sxy / sxx).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_data_weight_is_the_clamped_slope() {
        let p = [1.0, 2.0, 3.0, 4.0];
        assert!((data_weight(&p, &[2.0, 2.5, 3.0, 3.5]) - 0.5).abs() < 1e-12);
        assert_eq!(data_weight(&p, &[4.0, 3.0, 2.0, 1.0]), 0.0);
        assert_eq!(data_weight(&p, &[2.0, 4.0, 6.0, 8.0]), 1.0);
        assert_eq!(data_weight(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), 0.0);
        assert_eq!(data_weight(&[1.0, 2.0], &[1.0, 2.0]), 0.0);
    }

    #[test]
    fn a_source_model_predicts_its_trials_and_a_zero_weight_adds_nothing() {
        let points: Vec<Vec<f64>> = (0..12)
            .map(|i| vec![i as f64 / 11.0, ((i * 7) % 12) as f64 / 11.0])
            .collect();
        let values: Vec<f64> = points.iter().map(|p| (p[0] - 0.3).powi(2) + p[1]).collect();
        let source = SourcePrior {
            points: points.clone(),
            values: values.clone(),
            similarity_weight: 1.0,
        };
        let gp = fit_source(&source, &GpSettings::default(), &mut Rng::new(1))
            .unwrap()
            .unwrap();
        for (p, v) in points.iter().zip(&values) {
            assert!(
                (gp.mean_at(p) - v).abs() < 0.1,
                "{p:?}: {} vs {v}",
                gp.mean_at(p)
            );
            assert!((gp.mean_at(p) - gp.predict(p).mean).abs() < 1e-9);
        }
        assert_eq!(PriorMean::new(gp.clone(), 0.0).at(&points[3]), 0.0);
        let half = PriorMean::new(gp.clone(), 0.5);
        assert!((half.at(&points[3]) - 0.5 * gp.mean_at(&points[3])).abs() < 1e-12);
    }
}
