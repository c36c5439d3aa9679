//! Engram's optimiser: noisy Bayesian optimisation as in Petit et al. 2018.
//!
//! [`bo`] is the engine, a pure library: a Gaussian-process surrogate with a
//! tensor-product Matérn 3/2 kernel (5/2 and squared exponential too) and a nugget,
//! fitted by maximum likelihood; a maximin Latin-hypercube initial design (with points
//! transferred from similar objects in place of its last points); Expected Quantile
//! Improvement (or EI, or a confidence bound) maximised by CMA-ES with restarts; and a
//! final phase that re-evaluates the best *predicted* point.
//!
//! [`bo::Optimizer`] is an ask/tell state machine whose state is a fold over the run's
//! trial events: resuming an interrupted run is replaying its trials. It knows nothing
//! of actors, processes or files. [`record`] turns its steps into log events, and
//! [`actor`] is the thin actor that drives a run over the bus.
//!
//! ```
//! use engram_optimizer::bo::{BoConfig, Optimizer, Outcome};
//! use engram_events::Budget;
//!
//! let config = BoConfig::builder(2)
//!     .budget(Budget { init: 6, infill: 4, final_evals: 2 })
//!     .seed(7)
//!     .build()?;
//! let mut opt = Optimizer::new(config);
//! while let Some(p) = opt.ask()? {
//!     let score = 1.0 - (p.unit[0] - 0.3).powi(2) - (p.unit[1] - 0.6).powi(2);
//!     opt.tell(p.iteration, &Outcome::Score(score))?;
//! }
//! assert!(opt.is_finished());
//! assert_eq!(opt.final_scores().len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod actor;
pub mod bo;
pub mod record;
