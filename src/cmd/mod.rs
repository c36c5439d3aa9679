//! One module per command family; each owns its clap arguments and a `run` that turns
//! them into library calls and prints.

pub mod actor;
pub mod args;
pub mod demo;
pub mod experiment;
pub mod fleet;
pub mod life;
pub mod log;
pub mod memory;
pub mod optimize;
pub mod report;
pub mod sim;
pub mod similarity;
pub mod vision;

use std::path::Path;

use anyhow::Context;
use engram_store::Store;

/// Opens the store in the data directory, with a message that names it.
pub fn open(data: &Path) -> anyhow::Result<Store> {
    Store::open(data).with_context(|| format!("opening the event log in {}", data.display()))
}
