//! Bus domains: separate buses on one machine.
//!
//! Processes see each other only within one domain (an iceoryx2 file prefix): the
//! default `engram`, or another chosen with `engram --bus-domain NAME` (the Python
//! publisher takes the same `--domain`). Tests use a domain each so they can run side by
//! side.

use std::sync::OnceLock;

use iceoryx2::prelude::*;

use crate::error::BusError;

static CONFIG: OnceLock<Config> = OnceLock::new();

/// Publishers (and subscribers, notifiers, listeners) a service of ours admits.
pub const PORTS_MAX: usize = 16;
/// Nodes (≈ processes and subscription threads) that may open one service.
pub const NODES_MAX: usize = 64;

/// The iceoryx2 file prefix of a domain.
pub fn prefix(domain: &str) -> String {
    format!("iox2_{domain}_")
}

fn config_for(domain: &str) -> Result<Config, BusError> {
    let mut config = Config::default();
    // Room for several lives, actors and observers on one bus (iceoryx2's defaults allow
    // two publishers per service). Services take these when they are created.
    config.defaults.publish_subscribe.max_publishers = PORTS_MAX;
    config.defaults.publish_subscribe.max_subscribers = PORTS_MAX;
    config.defaults.publish_subscribe.max_nodes = NODES_MAX;
    config.defaults.event.max_notifiers = PORTS_MAX;
    config.defaults.event.max_listeners = PORTS_MAX;
    config.defaults.event.max_nodes = NODES_MAX;
    config.global.prefix = FileName::new(prefix(domain).as_bytes()).map_err(|e| {
        BusError::Node(format!(
            "bus domain {domain:?} is not a valid file prefix: {e:?}"
        ))
    })?;
    Ok(config)
}

/// Chooses this process's domain; call before anything joins the bus. Refused if
/// the bus is already in use with another domain.
pub fn use_domain(domain: &str) -> Result<(), BusError> {
    let wanted = config_for(domain)?;
    let set = CONFIG.get_or_init(|| wanted.clone());
    if *set != wanted {
        return Err(BusError::Node(format!(
            "the bus is already in use with another domain than {domain:?}"
        )));
    }
    Ok(())
}

/// The configuration every node of this process uses (the `engram` domain unless
/// [`use_domain`] chose another).
pub fn config() -> &'static Config {
    CONFIG.get_or_init(|| config_for("engram").unwrap_or_default())
}
