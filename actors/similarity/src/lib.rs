//! Visual similarity: which known object does a new one look like?
//!
//! The pure parts — clouds ([`cloud`]), PointNet ([`pointnet`], [`fused`], [`train`]),
//! the baselines ([`baseline`]) and comparison ([`compare`]) — know nothing of actors;
//! [`actor`] is the thin similarity actor around them.
#![deny(missing_docs)]

pub mod actor;
pub mod baseline;
pub mod cloud;
pub mod compare;
pub mod dataset;
pub mod fused;
pub mod pointnet;
pub mod train;
