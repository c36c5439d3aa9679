//! Removing what dead processes left on the bus.
//!
//! A process killed with SIGKILL leaves its node, ports and shared memory behind;
//! iceoryx2 can tell its node is dead and remove them. Every process does this once,
//! when it first joins the bus, so a restarted actor finds a clean bus.

use std::sync::Once;

use iceoryx2::prelude::*;

/// What a cleanup pass found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub removed: usize,
    /// Dead nodes that could not be cleaned (another process may be doing it).
    pub failed: usize,
}

/// Removes the resources of every dead node on the bus.
pub fn remove_stale_resources() -> CleanupReport {
    let mut report = CleanupReport::default();
    let listed = Node::<ipc::Service>::list(crate::domain::config(), |state| {
        if let NodeState::<ipc::Service>::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => report.removed += 1,
                Err(e) => {
                    tracing::debug!("could not clean a dead node: {e:?}");
                    report.failed += 1;
                }
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("could not list the nodes on the bus: {e:?}");
    }
    if report.removed > 0 {
        tracing::info!(
            removed = report.removed,
            "removed the bus resources of dead processes"
        );
    }
    report
}

/// [`remove_stale_resources`], once per process.
pub fn once() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        remove_stale_resources();
    });
}
