//! Maximin Latin hypercube designs: space-filling initial points for a run.

use super::rng::Rng;

/// A random Latin hypercube of `n` points in [0, 1]^`d` (one point per stratum and
/// dimension, uniformly placed inside its stratum).
pub fn random_lhs(n: usize, d: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let mut points = vec![vec![0.0; d]; n];
    for k in 0..d {
        let perm = rng.permutation(n);
        for (i, p) in points.iter_mut().enumerate() {
            p[k] = (perm[i] as f64 + rng.uniform()) / n as f64;
        }
    }
    points
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

/// Smallest pairwise Euclidean distance of a design (∞ for fewer than two points).
pub fn min_distance(points: &[Vec<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..points.len() {
        for j in (i + 1)..points.len() {
            best = best.min(dist2(&points[i], &points[j]));
        }
    }
    best.sqrt()
}

/// Morris–Mitchell φ_p criterion (smaller is more space-filling), p = 15.
fn phi_p(points: &[Vec<f64>]) -> f64 {
    let mut s = 0.0;
    for i in 0..points.len() {
        for j in (i + 1)..points.len() {
            s += dist2(&points[i], &points[j]).sqrt().max(1e-12).powi(-15);
        }
    }
    s
}

/// A maximin Latin hypercube: the best of several random designs, then improved by
/// swapping coordinates between points (which keeps it a Latin hypercube) while the
/// φ_p criterion — a smooth surrogate of the minimum distance — decreases.
pub fn maximin_lhs(n: usize, d: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    const CANDIDATES: usize = 20;
    const SWAPS: usize = 2_000;
    if n < 2 {
        return random_lhs(n, d, rng);
    }
    let mut best = random_lhs(n, d, rng);
    let mut best_phi = phi_p(&best);
    for _ in 1..CANDIDATES {
        let c = random_lhs(n, d, rng);
        let phi = phi_p(&c);
        if phi < best_phi {
            (best, best_phi) = (c, phi);
        }
    }
    for _ in 0..SWAPS {
        let (i, j, k) = (rng.below(n), rng.below(n), rng.below(d));
        if i == j {
            continue;
        }
        let (a, b) = (best[i][k], best[j][k]);
        best[i][k] = b;
        best[j][k] = a;
        let phi = phi_p(&best);
        if phi < best_phi {
            best_phi = phi;
        } else {
            best[i][k] = a;
            best[j][k] = b;
        }
    }
    best
}
