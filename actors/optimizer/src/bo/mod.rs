//! The Bayesian-optimisation engine, pure: no actors, no I/O, no clocks. Randomness
//! comes only from the run's seed.

pub mod acquisition;
pub mod cmaes;
pub mod config;
pub mod dense;
pub mod gp;
pub mod kernel;
pub mod lbfgs;
pub mod lhs;
pub mod normal;
pub mod optimizer;

pub use config::{BatchStrategy, BoConfig, BoConfigBuilder, ConfigError};
/// The seedable generator (re-exported from `engram-rng`).
pub use engram_rng as rng;
pub use optimizer::{BoError, Observation, Optimizer, Outcome, Proposal, Recommendation};
