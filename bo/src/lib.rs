//! Engram's Bayesian-optimisation engine: noisy BO as in Petit et al. 2018, pure.
//!
//! A Gaussian-process surrogate with a
//! tensor-product Matérn 3/2 kernel (5/2 and squared exponential too, or the one of the
//! three with the highest posterior at each fit) and a nugget, fitted by maximum
//! likelihood or a posterior; a maximin Latin-hypercube initial design (with points
//! transferred from similar objects in place of its last points); Expected Quantile
//! Improvement (or EI, or a confidence bound) maximised by CMA-ES with restarts; and a
//! final phase that re-evaluates the best *predicted* point.
//!
//! [`Optimizer`] is an ask/tell state machine whose state is a fold over the run's
//! trial events: resuming an interrupted run is replaying its trials. It knows nothing
//! of actors, processes or files (its dependency tree holds no actix, iceoryx2, tokio
//! or sled). [`record`] turns its steps into log events, and [`run`] is the one state
//! machine of a whole run that every driver (the optimizer actor, `engram optimize`,
//! `engram demo`) steps through.
//!
//! ```
//! use engram_bo::{BoConfig, Evaluation, Optimizer};
//! use engram_events::Budget;
//!
//! let config = BoConfig::builder(2)
//!     .budget(Budget { init: 6, infill: 4, final_evals: 2 })
//!     .seed(7)
//!     .build()?;
//! let mut opt = Optimizer::new(config);
//! while let Some(p) = opt.ask()? {
//!     let score = 1.0 - (p.unit[0] - 0.3).powi(2) - (p.unit[1] - 0.6).powi(2);
//!     opt.tell(p.iteration, &Evaluation::score(score))?;
//! }
//! assert!(opt.is_finished());
//! assert_eq!(opt.final_scores().len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod acquisition;
pub mod cmaes;
pub mod config;
pub mod dense;
pub mod gp;
pub mod kernel;
pub mod lbfgs;
pub mod lhs;
pub mod noise;
pub mod normal;
pub mod optimizer;
pub mod prior;
pub mod recommend;
pub mod record;
pub mod run;
pub mod schedule;
pub mod warp;

pub use config::{
    default_engine, engine_kernel, BatchStrategy, BoConfig, BoConfigBuilder, ConfigError, Recommend,
};
pub use engram_events::Evaluation;
/// The seedable generator (re-exported from `engram-rng`).
pub use engram_rng as rng;
pub use optimizer::{BoError, Observation, Optimizer, Proposal, Recommendation};
