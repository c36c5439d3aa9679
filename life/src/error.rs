//! What can stop a life or a run's drive.

use engram_events::RunId;

/// Why a life (or one run of it) could not go on.
#[derive(Debug, thiserror::Error)]
pub enum LifeError {
    /// The log refused a read or an append.
    #[error("memory: {0}")]
    Store(#[from] engram_store::StoreError),
    /// The optimizer actor could not drive the run.
    #[error(transparent)]
    Drive(#[from] engram_optimizer_actor::DriveError),
    /// The run state machine refused the run's configuration.
    #[error(transparent)]
    Run(#[from] engram_bo::run::RunError),
    /// The bus failed while starting an actor.
    #[error("starting the {actor} actor: {source}")]
    Start {
        /// Which actor.
        actor: &'static str,
        /// What the bus said.
        source: engram_bus::BusError,
    },
    /// An actor stopped while the life needed it.
    #[error("the {0} actor stopped")]
    ActorGone(&'static str),
    /// A part the cell does not know.
    #[error("unknown part {0:?} (see `engram sim parts`)")]
    UnknownPart(String),
    /// The similarity actor refused.
    #[error("{what}: {source}")]
    Similarity {
        /// What was asked.
        what: String,
        /// Why it was refused.
        source: engram_similarity_actor::SimilarityError,
    },
    /// No such run in the log.
    #[error("there is no run {0} in this log")]
    NoSuchRun(RunId),
    /// The run has already finished.
    #[error("run {0} has already finished; nothing to resume")]
    AlreadyFinished(RunId),
    /// The log holds trials of a run but not its start.
    #[error("run {0} has trials but no run_started event")]
    NoStart(RunId),
    /// A run of another parameter space was asked to be resumed here.
    #[error("run {run} on {object} is in another parameter space ({got}) than this driver's ({expected}); it is left alone")]
    ForeignSpace {
        /// The run.
        run: RunId,
        /// Its object.
        object: String,
        /// Its space digest.
        got: engram_events::SpaceDigest,
        /// The driver's.
        expected: engram_events::SpaceDigest,
    },
}
