//! When the surrogate's hyper-parameters are fitted from scratch, and which points the
//! surrogate sees: what keeps a proposal cheap as a run (or a lifetime) grows, while
//! every proposal stays a pure function of the data told before it.
//!
//! A full multi-start fit runs only at *anchor* sizes, a geometric sequence of model
//! sizes, on the anchor-sized prefix of the data (in iteration order); a proposal between
//! anchors warm-starts a few local steps from its anchor's fit. Past `local_max` points the
//! model keeps the points nearest the incumbent. The anchor fit is cached, never stored:
//! a resumed run recomputes it from the same prefix and lands on the same proposals.

use super::gp::Hyper;

/// The refit and model-size policy of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelSchedule {
    /// Ratio between successive anchor sizes; `None`: a full fit at every proposal (the
    /// paper's mlrMBO).
    pub anchor_growth: Option<f64>,
    /// Local L-BFGS steps from the anchor's fit, between anchors.
    pub refine_iters: usize,
    /// Most points in the model; beyond, the `local_max` nearest the incumbent.
    pub local_max: Option<usize>,
}

impl Default for ModelSchedule {
    fn default() -> Self {
        ModelSchedule {
            anchor_growth: Some(1.25),
            refine_iters: 8,
            local_max: Some(200),
        }
    }
}

/// The smallest anchor size: models start at a handful of points.
const ANCHOR_FIRST: usize = 8;

impl ModelSchedule {
    /// The schedule of the paper: a full fit every time, every point in the model.
    pub fn every_proposal() -> ModelSchedule {
        ModelSchedule {
            anchor_growth: None,
            refine_iters: 0,
            local_max: None,
        }
    }

    /// The anchor a model of `n` points warm-starts from: the largest anchor size ≤ `n`,
    /// or `None` when every proposal fits in full (or `n` is below the first anchor).
    pub fn anchor(&self, n: usize) -> Option<usize> {
        let growth = self.anchor_growth?;
        if n < ANCHOR_FIRST || growth.is_nan() || growth <= 1.0 {
            return None;
        }
        let mut size = ANCHOR_FIRST;
        loop {
            let next = ((size as f64) * growth).ceil() as usize;
            let next = next.max(size + 1);
            if next > n {
                return Some(size);
            }
            size = next;
        }
    }

    /// Indices of the points the model keeps, in their order: all of them, or past
    /// `local_max` the nearest (Euclidean, ties by index) to the best value's point.
    pub fn keep(&self, x: &[Vec<f64>], y: &[f64]) -> Vec<usize> {
        let all: Vec<usize> = (0..x.len()).collect();
        let Some(cap) = self.local_max else {
            return all;
        };
        if x.len() <= cap {
            return all;
        }
        let best = y
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        let dist = |i: usize| -> f64 {
            x[i].iter()
                .zip(&x[best])
                .map(|(a, b)| (a - b).powi(2))
                .sum()
        };
        let mut order = all;
        order.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
        order.truncate(cap);
        order.sort_unstable();
        order
    }
}

/// A cached anchor fit: the iterations it was fitted on and what it found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct AnchorFit {
    /// Iterations of the observations in the anchor's prefix, in order.
    pub iterations: Vec<u32>,
    /// The fitted hyper-parameters.
    pub hyper: Hyper,
    /// The kernel they belong to (the one selected, when the settings select).
    pub kernel: crate::kernel::Kernel,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn anchors_grow_geometrically_and_never_exceed_the_model_size() {
        let s = ModelSchedule::default();
        assert_eq!(s.anchor(7), None);
        assert_eq!(s.anchor(8), Some(8));
        assert_eq!(s.anchor(9), Some(8));
        assert_eq!(s.anchor(10), Some(10));
        let sizes: Vec<usize> = (8..400).filter_map(|n| s.anchor(n)).collect();
        for (n, a) in (8..400).zip(&sizes) {
            assert!(
                *a <= n && (*a as f64) * 1.25 + 1.0 >= n as f64,
                "n {n} anchor {a}"
            );
        }
        let distinct: std::collections::BTreeSet<_> = sizes.into_iter().collect();
        assert!(distinct.len() < 25, "{} anchors below 400", distinct.len());
        assert_eq!(ModelSchedule::every_proposal().anchor(50), None);
    }

    #[test]
    fn a_capped_model_keeps_the_points_nearest_the_incumbent() {
        let s = ModelSchedule {
            local_max: Some(2),
            ..ModelSchedule::default()
        };
        let x = vec![vec![0.0], vec![0.9], vec![0.5], vec![0.45]];
        let y = vec![1.0, 2.0, -1.0, 0.0];
        assert_eq!(s.keep(&x, &y), vec![2, 3]);
        assert_eq!(
            ModelSchedule::every_proposal().keep(&x, &y),
            vec![0, 1, 2, 3]
        );
    }
}
