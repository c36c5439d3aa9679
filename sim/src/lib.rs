//! Engram's simulated bin-picking cell: the black box the optimiser tunes.
//!
//! A bin holds a cluttered heap of identical [`parts`](parts::catalogue) dropped at
//! seeded random poses and settled by rapier3d physics ([`cell::Cell`]). A top-down depth
//! camera ray-casts a noisy height map ([`camera::capture`]). The 9-parameter grasp
//! pipeline ([`pipeline::plan`]) looks only at that image and proposes one parallel-jaw
//! grasp; a gripper with force-limited finger motors executes it ([`gripper::execute`]).
//! [`eval::evaluate`] makes K attempts from one heap and scores the % that lift exactly
//! one part. Same seed and parameters ⇒ same score, bit for bit.
//!
//! ```no_run
//! use engram_sim::{eval, parts, pipeline::GraspParams};
//! let part = parts::part("peg").unwrap();
//! let params = GraspParams::from_unit(&[0.5; 9])?;
//! let result = eval::evaluate(part, &params, &eval::SimConfig::default(), 15, 1);
//! println!("{:.1} % of 15 grasps succeeded", result.score);
//! # Ok::<(), engram_sim::pipeline::ParamError>(())
//! ```
#![deny(missing_docs)]

pub mod camera;
pub mod cell;
pub mod eval;
pub mod gripper;
pub mod mesh;
pub mod parts;
pub mod pipeline;
pub mod render;
