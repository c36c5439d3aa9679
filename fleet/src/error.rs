//! The fleet's error type.

/// What can go wrong taking part in a fleet. Each variant says what and where.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    /// The fleet configuration is invalid.
    #[error("fleet configuration: {0}")]
    Config(String),
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
    /// The NATS servers could not be reached or refused a request.
    #[error("NATS: {0}")]
    Nats(String),
    /// The local log failed; replication stops rather than lose anything.
    #[error("event log: {0}")]
    Store(#[from] engram_store::StoreError),
    /// The replication thread ended abnormally.
    #[error("the replication thread panicked")]
    Panicked,
}

/// A NATS client error as a [`FleetError::Nats`] naming what was being done.
pub(crate) fn nats(doing: &str, e: impl std::fmt::Display) -> FleetError {
    FleetError::Nats(format!("{doing}: {e}"))
}
