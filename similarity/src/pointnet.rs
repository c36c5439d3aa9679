//! PointNet (Qi et al. 2017) in candle: one model, one file.
//!
//! ```text
//! cloud (B, N, 3) ─ input T-Net (3×3) ─ shared MLP 64-64 ─ feature T-Net (64×64)
//!   ─ shared MLP 64-128-1024 ─ max-pool over points → global feature (B, 1024)
//!   ─ head FC 512-256-k (batch norm, dropout 0.3) → class logits
//! ```
//! Shared MLPs are per-point linear layers, run as one (B·N, C) matmul each; batch norm
//! normalises over all points of the batch. The global feature is the embedding Engram
//! compares objects by. Weights are found by path (`vb.pp("feat").pp("conv1")`), and the
//! shape tests build the model on `VarBuilder::zeros` without a weights file.

use candle_core::{DType, Device, Module, ModuleT, Result, Tensor, D};
use candle_nn::{batch_norm, linear, BatchNorm, BatchNormConfig, Linear, VarBuilder};

/// Width of the global feature (the embedding).
pub const GLOBAL_DIM: usize = 1024;
/// Dropout probability in the head during training.
const DROPOUT: f32 = 0.3;

fn bn_config() -> BatchNormConfig {
    BatchNormConfig {
        eps: 1e-5,
        remove_mean: true,
        affine: true,
        momentum: 0.1,
    }
}

/// A per-point linear layer with batch norm and ReLU.
#[derive(Debug, Clone)]
struct PointLayer {
    linear: Linear,
    bn: BatchNorm,
}

impl PointLayer {
    fn new(c_in: usize, c_out: usize, vb: VarBuilder) -> Result<Self> {
        Ok(PointLayer {
            linear: linear(c_in, c_out, vb.pp("lin"))?,
            bn: batch_norm(c_out, bn_config(), vb.pp("bn"))?,
        })
    }

    /// x: (M, c_in) → (M, c_out).
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.bn.forward_t(&self.linear.forward(x)?, train)?.relu()
    }
}

/// A fully connected layer with batch norm and ReLU (for pooled features).
type DenseLayer = PointLayer;

/// Stack of per-point layers applied to (B, N, C) and max-pooled over points.
#[derive(Debug, Clone)]
struct PointMlp {
    layers: Vec<PointLayer>,
}

impl PointMlp {
    fn new(widths: &[usize], vb: VarBuilder) -> Result<Self> {
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| PointLayer::new(w[0], w[1], vb.pp(format!("conv{}", i + 1))))
            .collect::<Result<_>>()?;
        Ok(PointMlp { layers })
    }

    /// x: (B·N, c) → (B·N, c_out).
    fn forward_flat(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let mut x = x.clone();
        for l in &self.layers {
            x = l.forward_t(&x, train)?;
        }
        Ok(x)
    }
}

/// Predicts a k×k transform of the points (or features) from the cloud itself.
#[derive(Debug, Clone)]
struct TNet {
    k: usize,
    mlp: PointMlp,
    fc1: DenseLayer,
    fc2: DenseLayer,
    out: Linear,
}

impl TNet {
    fn new(k: usize, vb: VarBuilder) -> Result<Self> {
        Ok(TNet {
            k,
            mlp: PointMlp::new(&[k, 64, 128, GLOBAL_DIM], vb.pp("mlp"))?,
            fc1: DenseLayer::new(GLOBAL_DIM, 512, vb.pp("fc1"))?,
            fc2: DenseLayer::new(512, 256, vb.pp("fc2"))?,
            // Zero-initialised so every T-Net starts as the identity (as in PointNet).
            out: Linear::new(
                vb.pp("out")
                    .get_with_hints((k * k, 256), "weight", candle_nn::Init::Const(0.0))?,
                Some(
                    vb.pp("out")
                        .get_with_hints(k * k, "bias", candle_nn::Init::Const(0.0))?,
                ),
            ),
        })
    }

    /// x: (B, N, k) → transform (B, k, k), identity plus a learnt offset.
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let (b, n, k) = x.dims3()?;
        let f = self.mlp.forward_flat(&x.reshape((b * n, k))?, train)?;
        let g = f.reshape((b, n, GLOBAL_DIM))?.max(1)?;
        let g = self.fc2.forward_t(&self.fc1.forward_t(&g, train)?, train)?;
        let t = self.out.forward(&g)?.reshape((b, self.k, self.k))?;
        let eye = Tensor::eye(self.k, t.dtype(), t.device())?;
        t.broadcast_add(&eye)
    }
}

/// A per-point or dense layer with its batch norm folded in: y = relu(x W + b).
#[derive(Debug, Clone)]
pub(crate) struct FoldedLayer {
    /// Weights, row-major (inputs × outputs).
    pub w: Vec<f32>,
    /// Bias per output.
    pub b: Vec<f32>,
    /// Inputs.
    pub k: usize,
    /// Outputs.
    pub n: usize,
    /// Whether a ReLU follows.
    pub relu: bool,
}

fn fold_linear(linear: &Linear, bn: Option<&BatchNorm>) -> Result<FoldedLayer> {
    let w = linear.weight().to_dtype(DType::F32)?; // (out, in)
    let (n, k) = w.dims2()?;
    let w_out_in: Vec<Vec<f32>> = w.to_vec2()?;
    let bias: Vec<f32> = match linear.bias() {
        Some(b) => b.to_dtype(DType::F32)?.to_vec1()?,
        None => vec![0.0; n],
    };
    let (scale, shift) = match bn {
        None => (vec![1.0; n], vec![0.0; n]),
        Some(bn) => {
            let mean: Vec<f32> = bn.running_mean().to_dtype(DType::F32)?.to_vec1()?;
            let var: Vec<f32> = bn.running_var().to_dtype(DType::F32)?.to_vec1()?;
            let (g, beta): (Vec<f32>, Vec<f32>) = match bn.weight_and_bias() {
                Some((g, b)) => (
                    g.to_dtype(DType::F32)?.to_vec1()?,
                    b.to_dtype(DType::F32)?.to_vec1()?,
                ),
                None => (vec![1.0; n], vec![0.0; n]),
            };
            let eps = bn.eps() as f32;
            let scale: Vec<f32> = (0..n).map(|j| g[j] / (var[j] + eps).sqrt()).collect();
            let shift: Vec<f32> = (0..n).map(|j| beta[j] - mean[j] * scale[j]).collect();
            (scale, shift)
        }
    };
    let mut wt = vec![0.0f32; k * n];
    for (j, row) in w_out_in.iter().enumerate() {
        for (i, v) in row.iter().enumerate() {
            wt[i * n + j] = v * scale[j];
        }
    }
    let b = (0..n).map(|j| bias[j] * scale[j] + shift[j]).collect();
    Ok(FoldedLayer {
        w: wt,
        b,
        k,
        n,
        relu: bn.is_some(),
    })
}

impl PointLayer {
    fn fold(&self) -> Result<FoldedLayer> {
        fold_linear(&self.linear, Some(&self.bn))
    }
}

/// The folded layers of a T-Net: point MLP, two dense layers, output (no ReLU).
pub(crate) struct FoldedTNet {
    pub k: usize,
    pub mlp: Vec<FoldedLayer>,
    pub fc: Vec<FoldedLayer>,
    pub out: FoldedLayer,
}

impl TNet {
    fn fold(&self) -> Result<FoldedTNet> {
        Ok(FoldedTNet {
            k: self.k,
            mlp: self
                .mlp
                .layers
                .iter()
                .map(PointLayer::fold)
                .collect::<Result<_>>()?,
            fc: vec![self.fc1.fold()?, self.fc2.fold()?],
            out: fold_linear(&self.out, None)?,
        })
    }
}

/// Every layer of the feature extractor with batch norm folded in, for fast inference.
pub(crate) struct FoldedFeatures {
    pub tnet3: FoldedTNet,
    pub mlp1: Vec<FoldedLayer>,
    pub tnet64: FoldedTNet,
    pub mlp2: Vec<FoldedLayer>,
}

impl PointNet {
    pub(crate) fn fold_features(&self) -> Result<FoldedFeatures> {
        Ok(FoldedFeatures {
            tnet3: self.input_tnet.fold()?,
            mlp1: self
                .mlp1
                .layers
                .iter()
                .map(PointLayer::fold)
                .collect::<Result<_>>()?,
            tnet64: self.feature_tnet.fold()?,
            mlp2: self
                .mlp2
                .layers
                .iter()
                .map(PointLayer::fold)
                .collect::<Result<_>>()?,
        })
    }
}

/// What one forward pass returns.
#[derive(Debug)]
pub struct Forward {
    /// Global feature (B, 1024): the embedding.
    pub global: Tensor,
    /// Class logits (B, k).
    pub logits: Tensor,
    /// The feature transform (B, 64, 64), for the orthogonality regulariser.
    pub feature_transform: Tensor,
}

/// The PointNet classifier and embedder.
#[derive(Debug, Clone)]
pub struct PointNet {
    input_tnet: TNet,
    mlp1: PointMlp,
    feature_tnet: TNet,
    mlp2: PointMlp,
    head1: DenseLayer,
    head2: DenseLayer,
    head_out: Linear,
    classes: usize,
}

impl PointNet {
    /// The model with `classes` outputs, weights found under `vb`.
    pub fn new(classes: usize, vb: VarBuilder) -> Result<Self> {
        let feat = vb.pp("feat");
        let head = vb.pp("head");
        Ok(PointNet {
            input_tnet: TNet::new(3, feat.pp("tnet3"))?,
            mlp1: PointMlp::new(&[3, 64, 64], feat.pp("mlp1"))?,
            feature_tnet: TNet::new(64, feat.pp("tnet64"))?,
            mlp2: PointMlp::new(&[64, 128, GLOBAL_DIM], feat.pp("mlp2"))?,
            head1: DenseLayer::new(GLOBAL_DIM, 512, head.pp("fc1"))?,
            head2: DenseLayer::new(512, 256, head.pp("fc2"))?,
            head_out: linear(256, classes, head.pp("out"))?,
            classes,
        })
    }

    /// Number of classes of the head.
    pub fn classes(&self) -> usize {
        self.classes
    }

    /// The feature extractor: points (B, N, 3) → (global feature, feature transform).
    pub fn features(&self, points: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let (x, t64) = self.before_conv5(points, train)?;
        Ok((self.conv5_pooled(&x, points.dims3()?, train)?, t64))
    }

    /// The feature extractor with every layer before the paper's conv5 (the last shared
    /// layer, 128 → 1024) frozen — run in inference mode, passing no gradient — and
    /// conv5 itself trained when `train`: fine-tuning through it reshapes the embedding
    /// Engram compares parts by, as the paper's fine-tuning did.
    pub fn features_from_conv5(&self, points: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let (x, t64) = self.before_conv5(points, false)?;
        let global = self.conv5_pooled(&x.detach(), points.dims3()?, train)?;
        Ok((global, t64.detach()))
    }

    /// Points (B, N, 3) → per-point features before conv5 (B·N, 128), and the feature
    /// transform.
    fn before_conv5(&self, points: &Tensor, train: bool) -> Result<(Tensor, Tensor)> {
        let (b, n, c) = points.dims3()?;
        if c != 3 {
            candle_core::bail!("PointNet takes (batch, points, 3), got {:?}", points.dims());
        }
        let t3 = self.input_tnet.forward_t(points, train)?;
        let x = points.matmul(&t3)?;
        let x = self
            .mlp1
            .forward_flat(&x.reshape((b * n, 3))?, train)?
            .reshape((b, n, 64))?;
        let t64 = self.feature_tnet.forward_t(&x, train)?;
        let x = x.matmul(&t64)?;
        let (first, _) = self.mlp2.layers.split_at(1);
        let mut x = x.reshape((b * n, 64))?;
        for l in first {
            x = l.forward_t(&x, train)?;
        }
        Ok((x, t64))
    }

    /// conv5 on per-point features (B·N, 128), max-pooled over the points of each cloud.
    fn conv5_pooled(
        &self,
        x: &Tensor,
        (b, n, _): (usize, usize, usize),
        train: bool,
    ) -> Result<Tensor> {
        let (_, last) = self.mlp2.layers.split_at(1);
        let mut x = x.clone();
        for l in last {
            x = l.forward_t(&x, train)?;
        }
        x.reshape((b, n, GLOBAL_DIM))?.max(1)
    }

    /// The whole network; dropout and batch statistics only when `train`.
    pub fn forward_t(&self, points: &Tensor, train: bool) -> Result<Forward> {
        let (global, feature_transform) = self.features(points, train)?;
        self.head_forward(&global, train, feature_transform)
    }

    /// The head alone on global features (fine-tuning runs it on frozen features).
    pub fn head_forward(
        &self,
        global: &Tensor,
        train: bool,
        feature_transform: Tensor,
    ) -> Result<Forward> {
        let global = global.clone();
        let mut h = self.head1.forward_t(&global, train)?;
        if train {
            h = candle_nn::ops::dropout(&h, DROPOUT)?;
        }
        let mut h = self.head2.forward_t(&h, train)?;
        if train {
            h = candle_nn::ops::dropout(&h, DROPOUT)?;
        }
        let logits = self.head_out.forward(&h)?;
        Ok(Forward {
            global,
            logits,
            feature_transform,
        })
    }

    /// Embeddings of normalised clouds, all of the same size: (B, 1024) rows.
    pub fn embed(&self, clouds: &[Vec<[f32; 3]>], device: &Device) -> Result<Vec<Vec<f32>>> {
        let Some(first) = clouds.first() else {
            return Ok(Vec::new());
        };
        let n = first.len();
        if clouds.iter().any(|c| c.len() != n) {
            candle_core::bail!("all clouds of one batch must have the same number of points");
        }
        let flat: Vec<f32> = clouds.iter().flatten().flatten().copied().collect();
        let x = Tensor::from_vec(flat, (clouds.len(), n, 3), device)?;
        let (global, _) = self.features(&x, false)?;
        global.to_dtype(DType::F32)?.to_vec2()
    }
}

/// ‖I − A Aᵀ‖²_F averaged over the batch: keeps the feature transform near orthogonal.
pub fn orthogonality_loss(transform: &Tensor) -> Result<Tensor> {
    let (_, k, _) = transform.dims3()?;
    let aat = transform.matmul(&transform.transpose(1, 2)?)?;
    let eye = Tensor::eye(k, transform.dtype(), transform.device())?;
    aat.broadcast_sub(&eye)?.sqr()?.sum((1, 2))?.mean(D::Minus1)
}
