//! Visual similarity: which known object does a new one look like?
#![deny(missing_docs)]

pub mod baseline;
pub mod cloud;
pub mod dataset;
pub mod fused;
pub mod pointnet;
pub mod train;
