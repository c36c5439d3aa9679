//! Where a fitted model says the optimum is: the rules behind
//! [`Recommend`](crate::Recommend), as pure functions of a model and its points.
//!
//! Minimisation form throughout: the best point has the lowest posterior mean.

use super::cmaes;
use super::gp::{Gp, Prediction};
use super::rng::Rng;

/// A recommended point (unit cube) and the model's posterior mean there.
pub type Point = (Vec<f64>, f64);

/// The evaluated point of lowest posterior mean (mlrMBO's `best.predicted`); an empty
/// point and 0 when `x` is empty.
pub fn best_evaluated(gp: &Gp, x: &[Vec<f64>]) -> Point {
    lowest_mean(gp, x).map_or_else(|| (Vec::new(), 0.0), |(i, p)| (x[i].clone(), p.mean))
}

/// The point of the box minimising mean + `sd_weight` · sd that a local CMA-ES search
/// from [`best_evaluated`] finds, kept only if it beats that point by this risk (an
/// empty point and 0 when `x` is empty).
pub fn box_minimum(gp: &Gp, x: &[Vec<f64>], sd_weight: f64, rng: &mut Rng) -> Point {
    let Some((i, at)) = lowest_mean(gp, x) else {
        return (Vec::new(), 0.0);
    };
    let mut risk = |pop: &[Vec<f64>]| -> Vec<f64> {
        gp.predict_many(pop)
            .into_iter()
            .map(|p| p.mean + sd_weight * p.sd)
            .collect()
    };
    let d = x[i].len();
    let found = cmaes::minimize_from(
        &mut risk,
        std::slice::from_ref(&x[i]),
        &vec![0.0; d],
        &vec![1.0; d],
        &cmaes::CmaesSettings::local_search(),
        rng,
    );
    if found.f < at.mean + sd_weight * at.sd {
        let unit: Vec<f64> = found.x.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let mean = gp.predict(&unit).mean;
        (unit, mean)
    } else {
        (x[i].clone(), at.mean)
    }
}

/// The index and prediction of the point of `x` of lowest posterior mean.
fn lowest_mean(gp: &Gp, x: &[Vec<f64>]) -> Option<(usize, Prediction)> {
    gp.predict_many(x)
        .into_iter()
        .enumerate()
        .min_by(|a, b| a.1.mean.total_cmp(&b.1.mean))
}

/// Euclidean distance from `u` to the nearest of `points` (infinite when there are none;
/// points of another dimension are a caller's bug): how far a recommendation lies from
/// any evidence.
///
/// ```
/// use engram_bo::recommend::nearest_distance;
/// let points = [vec![0.0, 0.0], vec![1.0, 1.0]];
/// assert_eq!(nearest_distance(&[1.0, 0.25], &points), 0.75);
/// assert_eq!(nearest_distance(&[0.5, 0.5], &[]), f64::INFINITY);
/// ```
pub fn nearest_distance(u: &[f64], points: &[Vec<f64>]) -> f64 {
    points
        .iter()
        .map(|p| {
            debug_assert_eq!(p.len(), u.len(), "a point of another dimension");
            p.iter()
                .zip(u)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Whether a second model's recommendation `other` is better supported by the evaluated
/// `points` than the run's own `own`: its nearest evaluation is strictly closer than
/// `ratio` times own's. With `ratio` ≤ 1 the second model wins only where the run's model
/// extrapolates past every evaluation and the second's point is among them; never with
/// `ratio` = 0, nor when `own` is itself an evaluated point.
///
/// ```
/// use engram_bo::recommend::better_supported;
/// let points = [vec![0.0, 0.0], vec![1.0, 0.0]];
/// let (own, other) = ([0.5, 0.0], [0.9, 0.0]); // 0.5 and 0.1 from an evaluation
/// assert!(better_supported(&other, &own, &points, 0.5));
/// assert!(!better_supported(&other, &own, &points, 0.15));
/// assert!(!better_supported(&other, &own, &points, 0.0));
/// assert!(!better_supported(&other, &[1.0, 0.0], &points, 1.0));
/// ```
pub fn better_supported(other: &[f64], own: &[f64], points: &[Vec<f64>], ratio: f64) -> bool {
    nearest_distance(other, points) < ratio * nearest_distance(own, points)
}
