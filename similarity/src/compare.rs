//! Comparing clouds by one method: PointNet embeddings, Chamfer distance or D2.
//!
//! A [`Comparer`] describes a cloud once ([`Descriptor`]) and measures the distance
//! between two descriptions; the most similar object is the one at the smallest
//! distance. Pure: no actors, no store.

use std::path::Path;

use crate::fused::FastEmbedder;
use crate::train::{self, ModelError};
use crate::{baseline, cloud};

/// Points every compared cloud is resampled to.
pub const CLOUD_POINTS: usize = 1024;

/// Distance added per unit of |ln(size ratio)| between two parts of known size: a copy
/// 5 % larger adds 1.0 (the sampling noise between twin clouds), one 3× larger 22 — as
/// far as unrelated shapes are in PointNet's space (3–75 here) — because the gripper's
/// opening and the grasp depth that suit a part depend on its size, which the
/// normalisation into the unit sphere erases.
pub const SIZE_WEIGHT: f32 = 20.0;

/// A shape distance with size weighed back in: `shape + SIZE_WEIGHT · |ln(a / b)|`, or
/// the shape distance alone when either size is unknown.
pub fn with_size(shape: f32, a: Option<f32>, b: Option<f32>) -> f32 {
    match (a, b) {
        (Some(a), Some(b)) if a > 0.0 && b > 0.0 => shape + SIZE_WEIGHT * (a / b).ln().abs(),
        _ => shape,
    }
}

/// How clouds are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// L2 distance between PointNet global features.
    PointNet,
    /// Chamfer distance between normalised clouds.
    Chamfer,
    /// L1 distance between D2 shape distributions.
    D2,
}

/// A ready comparison: the model (for PointNet) and how to describe clouds.
pub struct Comparer {
    method: Method,
    embedder: Option<FastEmbedder>,
    model_id: String,
}

/// What a cloud is compared by.
#[derive(Debug, Clone, PartialEq)]
pub enum Descriptor {
    /// An embedding or histogram.
    Vector(Vec<f32>),
    /// The normalised cloud itself.
    Cloud(Vec<[f32; 3]>),
}

/// Why a comparer could not be built or a cloud not described.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The PointNet weights are unusable.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The weights file cannot be read.
    #[error("reading PointNet weights {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The cloud is unusable.
    #[error(transparent)]
    Cloud(#[from] cloud::CloudError),
    /// The fast inference path could not be set up.
    #[error("preparing PointNet inference: {0}")]
    Candle(#[from] candle_core::Error),
}

/// CRC-32 (IEEE) of the weights: the model's identity in `EmbeddingComputed` events.
fn crc32_of(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

impl Comparer {
    /// A comparer by `method`; PointNet loads its weights from `model`.
    pub fn new(method: Method, model: &Path) -> Result<Comparer, CompareError> {
        let name = model.display().to_string();
        let bytes = match method {
            Method::PointNet => std::fs::read(model).map_err(|source| CompareError::Io {
                path: name.clone(),
                source,
            })?,
            Method::Chamfer | Method::D2 => Vec::new(),
        };
        Comparer::from_bytes(method, &bytes, &name)
    }

    /// A comparer by `method`; PointNet reads its weights from `bytes` (a safetensors
    /// file's contents; `name` says where they came from in errors).
    pub fn from_bytes(method: Method, bytes: &[u8], name: &str) -> Result<Comparer, CompareError> {
        let (embedder, model_id) = match method {
            Method::PointNet => {
                let m = train::load_bytes(bytes, name)?;
                let id = format!("pointnet-{:08x}", crc32_of(bytes));
                (Some(FastEmbedder::new(&m)?), id)
            }
            Method::Chamfer => (None, "chamfer".into()),
            Method::D2 => (None, "d2".into()),
        };
        Ok(Comparer {
            method,
            embedder,
            model_id,
        })
    }

    /// The method.
    pub fn method(&self) -> Method {
        self.method
    }

    /// Identifier of the model (for `EmbeddingComputed` events).
    pub fn model_id(&self) -> &str {
        &self.model_id
    }

    /// Describes a raw cloud (validated, resampled, normalised).
    pub fn describe(&self, raw: &[[f32; 3]]) -> Result<Descriptor, CompareError> {
        let c = cloud::prepare(raw, CLOUD_POINTS, 0)?;
        Ok(self.describe_prepared(c))
    }

    /// Describes a cloud already prepared by [`cloud::prepare`].
    pub fn describe_prepared(&self, c: Vec<[f32; 3]>) -> Descriptor {
        match (self.method, &self.embedder) {
            (Method::PointNet, Some(e)) => Descriptor::Vector(e.embed(&c)),
            (Method::D2, _) => Descriptor::Vector(baseline::d2_histogram(&c, 0)),
            _ => Descriptor::Cloud(c),
        }
    }

    /// The embedding to record for a prepared cloud (PointNet only).
    pub fn embedding(&self, prepared: &[[f32; 3]]) -> Option<Vec<f32>> {
        match (self.method, &self.embedder) {
            (Method::PointNet, Some(e)) => Some(e.embed(prepared)),
            _ => None,
        }
    }

    /// Distance between two descriptors of this comparer.
    pub fn distance(&self, a: &Descriptor, b: &Descriptor) -> f32 {
        match (self.method, a, b) {
            (Method::D2, Descriptor::Vector(x), Descriptor::Vector(y)) => baseline::l1(x, y),
            (_, Descriptor::Vector(x), Descriptor::Vector(y)) => baseline::l2(x, y),
            (_, Descriptor::Cloud(x), Descriptor::Cloud(y)) => baseline::chamfer(x, y),
            _ => f32::INFINITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_standard_check_value() {
        assert_eq!(crc32_of(b"123456789"), 0xCBF4_3926);
    }
}
