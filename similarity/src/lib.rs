//! Visual similarity: which known object does a new one look like?
//!
//! Clouds ([`cloud`]: validation, resampling, normalisation, file readers), PointNet
//! ([`pointnet`] the model, [`fused`] fast inference, [`train`] pre-training and
//! fine-tuning, [`dataset`] the procedural shapes it learns from), the baselines
//! ([`baseline`]: Chamfer, D2) and comparison ([`compare`]: one descriptor per method,
//! distances, nearest).
//!
//! A pure engine: no actors, no bus, no log (its dependency tree holds no actix,
//! iceoryx2, tokio or sled); it reads files only for clouds and weights. The similarity
//! actor (`engram-similarity-actor`) is the thin shell that serves it on the bus.
#![deny(missing_docs)]

pub mod baseline;
pub mod cloud;
pub mod compare;
pub mod dataset;
pub mod fused;
pub mod pointnet;
pub mod train;
