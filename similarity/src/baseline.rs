//! Shape distances that need no training: Chamfer distance between clouds, and the D2
//! shape distribution (histogram of distances between random point pairs; Osada et al.).

use engram_rng::Rng;

fn d2(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

fn mean_nearest(from: &[[f32; 3]], to: &[[f32; 3]]) -> f32 {
    let total: f64 = from
        .iter()
        .map(|p| f64::from(to.iter().map(|q| d2(*p, *q)).fold(f32::INFINITY, f32::min)))
        .sum();
    (total / from.len().max(1) as f64) as f32
}

/// Symmetric Chamfer distance: mean squared distance to the nearest point, both ways.
pub fn chamfer(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    mean_nearest(a, b) + mean_nearest(b, a)
}

/// Bins of the D2 histogram (distances in [0, 2] for a cloud in the unit sphere).
pub const D2_BINS: usize = 64;
/// Point pairs sampled for one D2 histogram.
pub const D2_PAIRS: usize = 20_000;

/// The D2 shape distribution of a normalised cloud: a histogram of the distances between
/// `D2_PAIRS` random point pairs, summing to 1. Rotation invariant.
pub fn d2_histogram(cloud: &[[f32; 3]], seed: u64) -> Vec<f32> {
    let mut rng = Rng::derive(seed, 0xD2);
    let mut h = vec![0.0f32; D2_BINS];
    if cloud.len() < 2 {
        return h;
    }
    for _ in 0..D2_PAIRS {
        let (i, j) = (rng.below(cloud.len()), rng.below(cloud.len()));
        let d = d2(cloud[i], cloud[j]).sqrt();
        let bin = ((d / 2.0) * D2_BINS as f32).floor() as usize;
        h[bin.min(D2_BINS - 1)] += 1.0 / D2_PAIRS as f32;
    }
    h
}

/// L1 distance between two histograms (or any vectors).
pub fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

/// Euclidean distance between two vectors.
pub fn l2(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f32>()
        .sqrt()
}
