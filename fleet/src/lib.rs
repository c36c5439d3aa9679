//! A fleet: several cells learn as one over NATS JetStream.
//!
//! Each cell keeps its sled log as its local truth. Its [`Replicator`] publishes every
//! record the cell recorded itself to the fleet's stream (`engram-<fleet>`, subject
//! `engram.<fleet>.events.<cell>`, message id `<cell>.<seq>`), and reads the other
//! cells' records from its durable consumer into its log, each with its origin
//! (cell, seq) and exactly once ([`engram_store::Store::append_replicated`]). The
//! memories fold them all: the semantic memory knows every cell's parts, the
//! procedural memory every cell's finished runs — so transfer draws on the fleet.
//! A cell without the network goes on learning; it catches up when the servers are back.
//!
//! [`wire`] is the format on the stream and its checks (pure); [`FleetConfig`] what a
//! cell remembers of its fleet; [`status`] what the stream and the log say of each cell;
//! [`trials`] farms a run's trials to evaluators on other hosts.
#![deny(missing_docs)]

mod config;
mod error;
pub mod local;
mod replicator;
pub mod status;
pub mod trials;
pub mod wire;

pub use config::{FleetConfig, CONFIG_FILE};
pub use error::FleetError;
pub use replicator::{connect, ensure_stream, last_on_stream, Replicator, Stats, StatsSnapshot};
