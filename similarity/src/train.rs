//! Pre-training on the procedural dataset, fine-tuning the head, saving and loading.

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{loss, AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use engram_rng::Rng;

use crate::cloud;
use crate::dataset;
use crate::pointnet::{orthogonality_loss, PointNet};

/// Draws one instance of a class: `(points, rng) -> cloud` (any size, not normalised).
pub type ClassSampler = Box<dyn Fn(usize, &mut Rng) -> Vec<[f32; 3]> + Send + Sync>;

/// The procedural classes of [`dataset::CLASSES`] as samplers.
pub fn procedural_classes() -> Vec<(String, ClassSampler)> {
    (0..dataset::CLASSES.len())
        .map(|label| {
            let sampler: ClassSampler = Box::new(move |n, rng| dataset::instance(label, n, rng));
            (dataset::CLASSES[label].to_string(), sampler)
        })
        .collect()
}

/// Why training or loading failed.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A tensor operation failed.
    #[error("model: {0}")]
    Candle(#[from] candle_core::Error),
    /// The weights file is not a PointNet of this architecture.
    #[error("{path}: not a PointNet weights file of this architecture: {why}")]
    Architecture {
        /// The file.
        path: String,
        /// What did not match.
        why: String,
    },
    /// The weights file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A cloud was unusable.
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
}

/// Training settings. Built once, then immutable.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Points per training cloud.
    pub points: usize,
    /// Clouds per step.
    pub batch: usize,
    /// Most steps.
    pub steps: usize,
    /// Stop after this many seconds even if steps remain.
    pub seconds_max: f64,
    /// Learning rate.
    pub lr: f64,
    /// Weight of the feature-transform orthogonality loss.
    pub ortho_weight: f64,
    /// Seed of the data and the initial weights' draws.
    pub seed: u64,
    /// Share of training clouds shown as a top-down camera would see them: the part in
    /// a random pose, only its highest surface per cell, with noise.
    pub partial_fraction: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            points: 512,
            batch: 16,
            steps: 2_000,
            seconds_max: 15.0 * 60.0,
            lr: 1e-3,
            ortho_weight: 1e-3,
            seed: 1,
            partial_fraction: 0.0,
        }
    }
}

/// What a training run did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainReport {
    /// Steps made.
    pub steps: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Training throughput.
    pub clouds_per_s: f64,
    /// Mean loss over the first and the last 10 % of steps.
    pub loss_first: f32,
    /// See `loss_first`.
    pub loss_last: f32,
    /// Accuracy on the last 10 % of training batches.
    pub train_accuracy: f32,
}

/// One augmented, normalised training cloud: random rotation about z, scale, jitter;
/// with probability `partial`, first the partial view of a random pose.
pub fn augmented(
    sampler: &ClassSampler,
    n: usize,
    partial: f64,
    rng: &mut Rng,
) -> Result<Vec<[f32; 3]>, ModelError> {
    let raw = if rng.uniform() < partial {
        let posed = dataset::random_pose(&sampler(4 * n, rng), rng);
        let view = dataset::top_view(&posed, 24, 0.0, rng);
        cloud::resample(&view, n, rng)
    } else {
        sampler(n, rng)
    };
    let c = cloud::normalise(&raw)?;
    let c = dataset::rotate_z(&c, std::f32::consts::TAU * rng.uniform() as f32);
    let s = 0.8 + 0.45 * rng.uniform() as f32;
    Ok(c.iter()
        .map(|p| p.map(|v| s * v + (0.01 * rng.normal() as f32).clamp(-0.03, 0.03)))
        .collect())
}

fn batch(
    classes: &[(String, ClassSampler)],
    cfg: &TrainConfig,
    rng: &mut Rng,
    device: &Device,
) -> Result<(Tensor, Tensor), ModelError> {
    let mut flat: Vec<f32> = Vec::with_capacity(cfg.batch * cfg.points * 3);
    let mut labels = Vec::with_capacity(cfg.batch);
    for _ in 0..cfg.batch {
        let label = rng.below(classes.len());
        let c = augmented(&classes[label].1, cfg.points, cfg.partial_fraction, rng)?;
        flat.extend(c.iter().flatten());
        labels.push(label as u32);
    }
    Ok((
        Tensor::from_vec(flat, (cfg.batch, cfg.points, 3), device)?,
        Tensor::from_vec(labels, cfg.batch, device)?,
    ))
}

/// Which layers fine-tuning re-trains; the rest keep their pre-trained weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FineTune {
    /// The paper's: conv5 (the last shared layer, whose max-pool is the embedding) and
    /// the head — the embedding that similarity uses moves with the new parts.
    #[default]
    Conv5,
    /// The head alone: the embedding stays the pre-trained one.
    Head,
}

impl FineTune {
    /// Whether the weight at `path` (`head.fc1.lin.weight`, …) is re-trained.
    fn trains(self, path: &str) -> bool {
        path.starts_with("head.") || (self == FineTune::Conv5 && path.starts_with(CONV5_PREFIX))
    }
}

/// Where conv5's weights live (the second layer of the second shared MLP).
const CONV5_PREFIX: &str = "feat.mlp2.conv2.";

/// What a training step runs and re-trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Trained {
    /// Every layer (pre-training).
    All,
    /// The layers of a fine-tuning.
    Tuned(FineTune),
}

/// Trains `vars` (all of the model, or those of a fine-tuning) on `classes`.
fn fit(
    model: &PointNet,
    vars: Vec<Var>,
    classes: &[(String, ClassSampler)],
    cfg: &TrainConfig,
    trained: Trained,
    progress: &mut dyn FnMut(usize, f32),
) -> Result<TrainReport, ModelError> {
    let device = Device::Cpu;
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: cfg.lr,
            weight_decay: 1e-4,
            ..ParamsAdamW::default()
        },
    )?;
    let mut rng = Rng::derive(cfg.seed, 0x7EA1);
    let t = Instant::now();
    let mut losses = Vec::new();
    let mut correct = Vec::new();
    for step in 0..cfg.steps {
        if t.elapsed().as_secs_f64() > cfg.seconds_max {
            break;
        }
        let (x, y) = batch(classes, cfg, &mut rng, &device)?;
        let out = match trained {
            Trained::All => model.forward_t(&x, true)?,
            // Early layers frozen: features in inference mode, gradients stop there.
            Trained::Tuned(FineTune::Head) => {
                let (global, t64) = model.features(&x, false)?;
                model.head_forward(&global.detach(), true, t64.detach())?
            }
            Trained::Tuned(FineTune::Conv5) => {
                let (global, t64) = model.features_from_conv5(&x, true)?;
                model.head_forward(&global, true, t64)?
            }
        };
        let mut l = loss::cross_entropy(&out.logits, &y)?;
        if trained == Trained::All {
            l = (l + (orthogonality_loss(&out.feature_transform)? * cfg.ortho_weight)?)?;
        }
        opt.backward_step(&l)?;
        let lv = l.to_scalar::<f32>()?;
        let pred = out.logits.argmax(1)?.to_vec1::<u32>()?;
        let truth = y.to_vec1::<u32>()?;
        correct.push(
            pred.iter().zip(&truth).filter(|(a, b)| a == b).count() as f32 / truth.len() as f32,
        );
        losses.push(lv);
        progress(step, lv);
    }
    let n = losses.len().max(1);
    let tail = (n / 10).max(1);
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
    let seconds = t.elapsed().as_secs_f64();
    Ok(TrainReport {
        steps: losses.len(),
        seconds,
        clouds_per_s: (losses.len() * cfg.batch) as f64 / seconds.max(1e-9),
        loss_first: mean(&losses[..tail.min(losses.len())]),
        loss_last: mean(&losses[losses.len().saturating_sub(tail)..]),
        train_accuracy: mean(&correct[correct.len().saturating_sub(tail)..]),
    })
}

/// Pre-trains a fresh PointNet on `classes`.
pub fn pretrain(
    classes: &[(String, ClassSampler)],
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(usize, f32),
) -> Result<(VarMap, PointNet, TrainReport), ModelError> {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = PointNet::new(classes.len(), vb)?;
    let report = fit(
        &model,
        varmap.all_vars(),
        classes,
        cfg,
        Trained::All,
        progress,
    )?;
    Ok((varmap, model, report))
}

/// Re-trains a new head (for `classes`) and, with [`FineTune::Conv5`], conv5 on top of
/// the frozen pre-trained layers before it.
pub fn finetune(
    weights: &Path,
    classes: &[(String, ClassSampler)],
    cfg: &TrainConfig,
    layers: FineTune,
    progress: &mut dyn FnMut(usize, f32),
) -> Result<(VarMap, PointNet, TrainReport), ModelError> {
    let (varmap, _) = load_varmap(&read(weights)?, &weights.display().to_string())?;
    // Replace the head: drop its tensors, build a head of the new width.
    {
        let mut data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("poisoned var map".into()))?;
        data.retain(|k, _| !k.starts_with("head."));
    }
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = PointNet::new(classes.len(), vb)?;
    let tuned: Vec<Var> = {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("poisoned var map".into()))?;
        data.iter()
            .filter(|(k, _)| layers.trains(k))
            .map(|(_, v)| v.clone())
            .collect()
    };
    let report = fit(
        &model,
        tuned,
        classes,
        cfg,
        Trained::Tuned(layers),
        progress,
    )?;
    Ok((varmap, model, report))
}

/// Saves the weights as f16 safetensors (half the size; embeddings change < 1e-3).
pub fn save(varmap: &VarMap, path: &Path) -> Result<(), ModelError> {
    let data = varmap
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("poisoned var map".into()))?;
    let mut tensors: HashMap<String, Tensor> = HashMap::new();
    for (k, v) in data.iter() {
        tensors.insert(k.clone(), v.as_tensor().to_dtype(DType::F16)?);
    }
    candle_core::safetensors::save(&tensors, path)?;
    Ok(())
}

fn read(path: &Path) -> Result<Vec<u8>, ModelError> {
    std::fs::read(path).map_err(|source| ModelError::Io {
        path: path.display().to_string(),
        source,
    })
}

fn load_varmap(bytes: &[u8], name: &str) -> Result<(VarMap, usize), ModelError> {
    let name = name.to_string();
    let tensors = candle_core::safetensors::load_buffer(bytes, &Device::Cpu).map_err(|e| {
        ModelError::Architecture {
            path: name.clone(),
            why: e.to_string(),
        }
    })?;
    let classes = tensors
        .get("head.out.weight")
        .and_then(|t| t.dims().first().copied())
        .ok_or_else(|| ModelError::Architecture {
            path: name.clone(),
            why: "no head.out.weight tensor".into(),
        })?;
    let varmap = VarMap::new();
    {
        let mut data = varmap
            .data()
            .lock()
            .map_err(|_| candle_core::Error::Msg("poisoned var map".into()))?;
        for (k, t) in tensors {
            data.insert(k, Var::from_tensor(&t.to_dtype(DType::F32)?)?);
        }
    }
    // Building the model checks every tensor's presence and shape.
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let before = varmap.all_vars().len();
    PointNet::new(classes, vb).map_err(|e| ModelError::Architecture {
        path: name.clone(),
        why: e.to_string(),
    })?;
    if varmap.all_vars().len() != before {
        return Err(ModelError::Architecture {
            path: name,
            why: "tensors are missing (the file is of another architecture)".into(),
        });
    }
    Ok((varmap, classes))
}

/// Loads weights saved by [`save`]; the head's width is read from the file.
pub fn load(path: &Path) -> Result<PointNet, ModelError> {
    Ok(load_with_vars(path)?.1)
}

/// Like [`load`], from the file's bytes (`name` says where they came from in errors).
pub fn load_bytes(bytes: &[u8], name: &str) -> Result<PointNet, ModelError> {
    let (varmap, classes) = load_varmap(bytes, name)?;
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    Ok(PointNet::new(classes, vb)?)
}

/// Like [`load`], also returning the variables (to train further or save again).
pub fn load_with_vars(path: &Path) -> Result<(VarMap, PointNet), ModelError> {
    let (varmap, classes) = load_varmap(&read(path)?, &path.display().to_string())?;
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let model = PointNet::new(classes, vb)?;
    Ok((varmap, model))
}
