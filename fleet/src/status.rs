//! What the stream and this cell's log say of every cell of the fleet.

use std::collections::BTreeMap;

use async_nats::jetstream;
use engram_store::Store;
use futures_util::StreamExt;
use serde::Serialize;

use crate::config::FleetConfig;
use crate::error::{nats, FleetError};
use crate::replicator::{connect, ensure_stream, last_on_stream};

/// One other cell, as the stream and this log see it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CellStatus {
    /// Its name.
    pub cell: String,
    /// Its records on the stream.
    pub on_stream: u64,
    /// The seq, in its log, of its last record on the stream.
    pub last_seq: Option<u64>,
    /// Its records in this log.
    pub received: u64,
    /// The seq, in its log, of its last record in this log.
    pub received_last_seq: Option<u64>,
    /// Records on the stream not yet in this log.
    pub lag: u64,
}

/// This cell and every other, as the stream and this log see them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FleetStatus {
    /// This cell's name.
    pub cell: String,
    /// The fleet's name.
    pub fleet: String,
    /// The servers.
    pub url: String,
    /// Records this cell recorded itself.
    pub own_records: u64,
    /// The seq of its last own record.
    pub own_last_seq: Option<u64>,
    /// Its records on the stream.
    pub published: u64,
    /// The seq of its last record on the stream.
    pub published_last_seq: Option<u64>,
    /// Own records not on the stream yet (too large ones are never published).
    pub unpublished: u64,
    /// Every other cell with records on the stream or in this log.
    pub cells: Vec<CellStatus>,
}

/// Asks the stream and reads the log.
pub async fn status(config: &FleetConfig, store: &Store) -> Result<FleetStatus, FleetError> {
    let client = connect(config, false).await?;
    let js = jetstream::new(client);
    let stream = ensure_stream(&js, config).await?;
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let prefix = format!("engram.{}.events.", config.fleet);
    let mut subjects = stream
        .info_with_subjects(crate::wire::events_wildcard(&config.fleet))
        .await
        .map_err(|e| nats("reading the stream's subjects", e))?;
    while let Some(entry) = subjects.next().await {
        let (subject, n) = entry.map_err(|e| nats("reading the stream's subjects", e))?;
        if let Some(cell) = subject.strip_prefix(&prefix) {
            counts.insert(cell.to_owned(), n as u64);
        }
    }
    let ledger = store.with_memories(|m| m.replication().clone())?;
    let mut names: Vec<String> = counts.keys().cloned().collect();
    names.extend(ledger.cells().keys().cloned());
    names.sort();
    names.dedup();
    let mut cells = Vec::new();
    for name in names.into_iter().filter(|n| *n != config.cell) {
        let on_stream = counts.get(&name).copied().unwrap_or(0);
        let held = ledger.cell(&name);
        let received = held.map_or(0, |p| p.count);
        cells.push(CellStatus {
            last_seq: last_on_stream(&stream, &config.fleet, &name).await?,
            received_last_seq: held.map(|p| p.last_seq),
            lag: on_stream.saturating_sub(received),
            cell: name,
            on_stream,
            received,
        });
    }
    let published = counts.get(&config.cell).copied().unwrap_or(0);
    Ok(FleetStatus {
        cell: config.cell.clone(),
        fleet: config.fleet.clone(),
        url: config.url.clone(),
        own_records: ledger.own_count(),
        own_last_seq: ledger.own_last(),
        published,
        published_last_seq: last_on_stream(&stream, &config.fleet, &config.cell).await?,
        unpublished: ledger.own_count().saturating_sub(published),
        cells,
    })
}

/// [`status`] on a runtime of its own, for callers that are not async.
pub fn status_blocking(config: &FleetConfig, store: &Store) -> Result<FleetStatus, FleetError> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| FleetError::Io(format!("starting a runtime: {e}")))?
        .block_on(status(config, store))
}
