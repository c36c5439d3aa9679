//! What can go wrong on the bus.

/// A failure to set up or use an iceoryx2 port.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The node (this process's presence on the bus) could not be created.
    #[error("cannot join the iceoryx2 bus: {0}")]
    Node(String),
    /// A service could not be opened or created (often: the other side declared a
    /// different payload type or a different type name).
    #[error("cannot open service {service}: {why}")]
    Service {
        /// The service name.
        service: String,
        /// iceoryx2's reason.
        why: String,
    },
    /// A publisher, subscriber, notifier or listener could not be created.
    #[error("cannot create a {port} on {service}: {why}")]
    Port {
        /// Which kind of port.
        port: &'static str,
        /// The service name.
        service: String,
        /// iceoryx2's reason.
        why: String,
    },
    /// Sending or receiving failed.
    #[error("{op} on {service} failed: {why}")]
    Io {
        /// What was attempted.
        op: &'static str,
        /// The service name.
        service: String,
        /// iceoryx2's reason.
        why: String,
    },
    /// A subscription thread could not be started.
    #[error("cannot start the subscription thread for {0}")]
    Thread(String),
}
