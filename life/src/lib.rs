//! The lifelong loop: the robot meets part after part, tunes each by BO on the cell,
//! and starts each new part from what worked on the most similar part it knows.
//!
//! This crate holds the loop's domain logic, the part a command line only calls:
//! - [`plan`] — the steps of a life (which parts, how many runs, which arm) and each
//!   run's configuration ([`plan::RunPlan`]: β, kernel, budget, seeds, arm — nothing
//!   hard-coded at the call site);
//! - [`source`] — which known part lends its parameters (the nearest by visual
//!   similarity among parts tuned in the same parameter space);
//! - [`system`] — the actor system of one process (memory, similarity, optimizer,
//!   evaluator and robots), started and stopped as one;
//! - [`drive()`](fn@drive) — **the one function that drives every run** (`engram life`,
//!   `engram optimize`, `engram demo`, the experiments): a `Drive` message to the
//!   optimizer actor, whose [`engram_bo::run::Run`] state machine does the rest;
//! - [`life`] — the loop itself, resumable: its progress is a fold over the log, so a
//!   restart skips finished runs and resumes the open one at its next iteration.
#![deny(missing_docs)]

pub mod drive;
pub mod error;
pub mod life;
pub mod plan;
pub mod source;
pub mod space;
pub mod system;

pub use drive::{drive, load_run};
pub use error::LifeError;
pub use life::{live, LifeEvent, LifeReport, RunRow, TimeSplit};
pub use plan::{Arm, LifeConfig, RunPlan, SourceChoice, Step, DEFAULT_PARTS};
pub use space::grasp_space;
pub use system::{Actors, LocalEvaluator, SystemConfig};
