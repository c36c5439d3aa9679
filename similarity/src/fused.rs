//! Fast inference: the PointNet feature extractor with batch norm folded into each layer,
//! run as one gemm plus one fused bias+ReLU pass per layer and a single max-pool pass.
//! candle's element-wise CPU kernels cost more than the matmuls at this size (measured:
//! bias+ReLU on 1 M floats 4.6 ms vs a 1024×128×1024 matmul 3.4 ms); this path keeps the
//! embedding under the latency target and gives the same numbers as `PointNet::embed`.

use crate::pointnet::{FoldedFeatures, FoldedLayer, FoldedTNet, PointNet, GLOBAL_DIM};

/// y (m × n) = x (m × k) · w (k × n), row-major, two threads.
fn matmul(x: &[f32], m: usize, k: usize, w: &[f32], n: usize) -> Vec<f32> {
    assert_eq!(x.len(), m * k, "lhs shape");
    assert_eq!(w.len(), k * n, "rhs shape");
    let mut y = vec![0.0f32; m * n];
    if m == 0 || n == 0 {
        return y;
    }
    // SAFETY: the three buffers are live, distinct, and exactly m×k, k×n and m×n
    // row-major (checked above); strides describe that layout.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            y.as_mut_ptr(),
            1,
            n as isize,
            false,
            x.as_ptr(),
            1,
            k as isize,
            w.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            if m * n * k > 1 << 18 {
                gemm::Parallelism::Rayon(2)
            } else {
                gemm::Parallelism::None
            },
        );
    }
    y
}

fn layer(l: &FoldedLayer, x: &[f32], m: usize) -> Vec<f32> {
    let mut y = matmul(x, m, l.k, &l.w, l.n);
    for row in y.chunks_exact_mut(l.n) {
        for (v, b) in row.iter_mut().zip(&l.b) {
            *v += b;
            if l.relu && *v < 0.0 {
                *v = 0.0;
            }
        }
    }
    y
}

fn max_pool(x: &[f32], n: usize) -> Vec<f32> {
    let mut out = vec![f32::NEG_INFINITY; n];
    for row in x.chunks_exact(n) {
        for (o, v) in out.iter_mut().zip(row) {
            if *v > *o {
                *o = *v;
            }
        }
    }
    out
}

fn tnet(t: &FoldedTNet, x: &[f32], m: usize) -> Vec<f32> {
    let mut h = x.to_vec();
    for l in &t.mlp {
        h = layer(l, &h, m);
    }
    let mut g = max_pool(&h, GLOBAL_DIM);
    for l in &t.fc {
        g = layer(l, &g, 1);
    }
    let mut out = layer(&t.out, &g, 1);
    for i in 0..t.k {
        out[i * t.k + i] += 1.0;
    }
    out
}

/// The feature extractor of a trained PointNet, folded for inference.
pub struct FastEmbedder {
    folded: FoldedFeatures,
}

impl FastEmbedder {
    /// Folds the model's current weights and batch-norm statistics.
    pub fn new(model: &PointNet) -> candle_core::Result<FastEmbedder> {
        Ok(FastEmbedder {
            folded: model.fold_features()?,
        })
    }

    /// The 1024-d global feature of one normalised cloud.
    pub fn embed(&self, cloud: &[[f32; 3]]) -> Vec<f32> {
        let m = cloud.len();
        let f = &self.folded;
        let x: Vec<f32> = cloud.iter().flatten().copied().collect();
        let t3 = tnet(&f.tnet3, &x, m);
        let mut h = matmul(&x, m, 3, &t3, 3);
        for l in &f.mlp1 {
            h = layer(l, &h, m);
        }
        let t64 = tnet(&f.tnet64, &h, m);
        let mut h = matmul(&h, m, 64, &t64, 64);
        for l in &f.mlp2 {
            h = layer(l, &h, m);
        }
        max_pool(&h, GLOBAL_DIM)
    }
}
