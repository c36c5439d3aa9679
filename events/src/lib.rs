//! Engram's event vocabulary and the binary envelope every event is stored in.
//!
//! Engram is event-sourced: every observation of an object, every run of the optimiser,
//! every trial the robot makes and every embedding the similarity model computes is one
//! immutable [`Event`]. The robot's memories are projections of the sequence of events
//! (see `engram-store`); nothing else is a source of truth. This crate defines those
//! events, checks that they are well-formed ([`Event::validate`]), and turns them into
//! self-describing, checksummed byte records ([`envelope`]) and back. It does no I/O.
//!
//! The wire format is frozen: enum variants are encoded by position, so variants are
//! only ever appended, never reordered or removed, and every event type carries a
//! schema version. Golden-byte fixtures in `tests/golden/` fail the build of any change
//! that would make old logs unreadable. The codec sits behind the small [`Codec`] trait
//! so that bincode can be replaced without touching the envelope.
//!
//! ```
//! use engram_events::{envelope, Event, EmbeddingComputed};
//!
//! let event = Event::EmbeddingComputed(EmbeddingComputed {
//!     object: "hex-nut".into(),
//!     model_id: "pointnet-v1".into(),
//!     vector: vec![0.5, -1.0, 2.0],
//! });
//! let bytes = envelope::encode(7, 1_700_000_000_000_000, &event)?;
//! let record = envelope::decode(7, &bytes)?;
//! assert_eq!(record.event, event);
//! assert_eq!(record.seq, 7);
//! // A flipped bit anywhere is caught by the CRC, never decoded into garbage.
//! let mut bad = bytes.clone();
//! bad[20] ^= 0x10;
//! assert!(envelope::decode(7, &bad).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod codec;
pub mod engine;
pub mod envelope;
mod event;
mod origin;
mod space;
mod validate;

pub use codec::{BincodeCodec, Codec};
pub use engine::EngineSettings;
pub use envelope::{DecodeError, EncodeError, Record};
pub use event::{
    cloud_digest, Direction, EmbeddingComputed, Evaluation, Event, EventType, InfillKind,
    KernelKind, ObjectObserved, ObjectSource, Phase, PriorPoint, RunFinished, RunId, RunStarted,
    Termination, TransferPrior, TransferredPoint, TrialEvaluated, PRIOR_POINTS_MAX,
};
pub use origin::{check_cell_name, CellNameError, Origin, CELL_NAME_BYTES_MAX};
pub use space::{Budget, ParamSpace, ParamSpec, SpaceDigest};
pub use validate::{
    ValidationError, BOUND_ABS_MAX, CLOUD_POINTS_MAX, EMBEDDING_DIM_MAX, NAME_BYTES_MAX,
    PARAMS_MAX, RUN_ID_MAX, SCORE_ABS_MAX,
};
