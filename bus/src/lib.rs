//! Engram's bus: the iceoryx2 services the actors talk over.
//!
//! Every service is named `engram/<topic>` ([`topic`]). Payloads are `#[repr(C)]` types
//! that live in shared memory ([`payload`]); point clouds travel as dynamically sized
//! slices of [`payload::Point`], written once by the publisher and read in place by the
//! subscriber. A subscription runs in its own thread and hands each sample to a callback
//! ([`port::subscribe`]; an actor forwards it to its mailbox), so a blocking wait never
//! holds up an arbiter. Transport only: what a payload means, and whether it can be
//! trusted, is for its receiver to decide (`engram-similarity-actor` checks clouds,
//! `engram-evaluator-actor` requests, `engram-optimizer-actor` results).
//!
//! The bus is not the record: iceoryx2 drops the oldest sample when a subscriber is slow.
//! Whatever must not be lost is an event in the log, and a consumer that missed a
//! `Committed` announcement catches up from the store by sequence number.
//!
//! | service | payload | published by | subscribed by |
//! |---|---|---|---|
//! | `engram/vision/cloud` | `[Point]` + [`payload::CloudHeader`] | a camera / vision process (e.g. `examples/vision_publisher.py`), `engram actor publish-cloud` | similarity actor |
//! | `engram/similarity/nearest` | [`payload::NearestAnswer`] | similarity actor | whoever published the cloud |
//! | `engram/trial/request` | [`payload::TrialRequest`] | optimizer actor | evaluator actor |
//! | `engram/trial/result` | [`payload::TrialResult`] | evaluator actor | optimizer actor |
//! | `engram/memory/committed` | [`payload::Committed`] | memory actor | any observer (projections, monitors) |
//!
//! Each pub-sub service has a companion event service `<name>/wake` that publishers
//! notify after sending, so subscribers sleep instead of polling.
#![deny(missing_docs)]

pub mod cleanup;
pub mod domain;
pub mod error;
pub mod payload;
pub mod port;
pub mod topic;

pub use error::BusError;
/// The marker of types that may live in shared memory (re-exported from iceoryx2).
pub use iceoryx2::prelude::ZeroCopySend;
pub use payload::{Committed, NearestAnswer, Point, Text, TrialRequest, TrialResult};
pub use port::{subscribe, Bus, CloudPublisher, Clouds, Inbox, Publisher, Subscription};
pub use topic::Topic;
