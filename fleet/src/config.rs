//! Which fleet a cell belongs to, remembered in its data directory.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::FleetError;

/// The file in the data directory that holds a cell's [`FleetConfig`].
pub const CONFIG_FILE: &str = "fleet.json";

/// How a cell takes part in a fleet: where the NATS servers are, its own name, the
/// fleet's name, and how it proves who it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FleetConfig {
    /// Server URLs, comma-separated (`nats://HOST:PORT`, `tls://HOST:PORT`).
    pub url: String,
    /// This cell's name: one subject token, unique in the fleet, never changed.
    pub cell: String,
    /// The fleet's name: its stream is `engram-<fleet>`, its subjects `engram.<fleet>.…`.
    pub fleet: String,
    /// A NATS credentials file (`.creds`: JWT and nkey seed), if the servers ask for one.
    #[serde(default)]
    pub creds: Option<PathBuf>,
    /// A PEM file of root certificates to trust for TLS, if the servers' are private.
    #[serde(default)]
    pub tls_ca: Option<PathBuf>,
    /// Replicas of the fleet's stream when this cell creates it (1 on one server,
    /// 3 on a three-server cluster).
    #[serde(default = "one")]
    pub replicas: usize,
}

fn one() -> usize {
    1
}

impl FleetConfig {
    /// Checks the names and the replica count.
    pub fn validate(&self) -> Result<(), FleetError> {
        engram_events::check_cell_name(&self.cell)
            .map_err(|e| FleetError::Config(format!("--cell: {e}")))?;
        engram_events::check_cell_name(&self.fleet)
            .map_err(|e| FleetError::Config(format!("--fleet: {e}")))?;
        if self.url.trim().is_empty() {
            return Err(FleetError::Config(
                "--url must name at least one server".into(),
            ));
        }
        if !(1..=5).contains(&self.replicas) {
            return Err(FleetError::Config(format!(
                "--replicas {} is outside 1..=5 (JetStream's limit)",
                self.replicas
            )));
        }
        Ok(())
    }

    /// The config remembered in `data`, if the cell has joined a fleet.
    pub fn load(data: &Path) -> Result<Option<FleetConfig>, FleetError> {
        let path = data.join(CONFIG_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(FleetError::Io(format!("reading {}: {e}", path.display()))),
        };
        let config: FleetConfig = serde_json::from_str(&text)
            .map_err(|e| FleetError::Config(format!("{} is malformed: {e}", path.display())))?;
        config.validate()?;
        Ok(Some(config))
    }

    /// Remembers the config in `data` (written to a temporary file, then renamed).
    pub fn save(&self, data: &Path) -> Result<(), FleetError> {
        self.validate()?;
        let path = data.join(CONFIG_FILE);
        let tmp = data.join(format!("{CONFIG_FILE}.tmp"));
        let io = |e: std::io::Error| FleetError::Io(format!("writing {}: {e}", path.display()));
        std::fs::create_dir_all(data).map_err(io)?;
        let text =
            serde_json::to_string_pretty(self).map_err(|e| FleetError::Config(e.to_string()))?;
        std::fs::write(&tmp, text).map_err(io)?;
        std::fs::rename(&tmp, &path).map_err(io)
    }

    /// Forgets the fleet; `false` if the cell had not joined one.
    pub fn remove(data: &Path) -> Result<bool, FleetError> {
        let path = data.join(CONFIG_FILE);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(FleetError::Io(format!("removing {}: {e}", path.display()))),
        }
    }

    /// The fleet's stream.
    pub fn stream(&self) -> String {
        format!("engram-{}", self.fleet)
    }

    /// The subject this cell's records are published on.
    pub fn own_subject(&self) -> String {
        crate::wire::events_subject(&self.fleet, &self.cell)
    }

    /// The durable consumer this cell reads the fleet's records with.
    pub fn consumer(&self) -> String {
        format!("cell-{}", self.cell)
    }
}
