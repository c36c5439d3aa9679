//! The events themselves. Variant order is part of the wire format: append only.

use bincode::{Decode, Encode};
use serde::{Deserialize, Serialize};

use crate::engine::EngineSettings;
use crate::space::{Budget, ParamSpace};

/// Identifier of one optimisation run, unique within a log.
pub type RunId = u64;

/// Where an object's point cloud came from.
#[derive(Debug, Clone, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectSource {
    /// A part of the built-in simulated catalogue.
    Catalogue,
    /// A mesh or cloud file given by a user.
    File {
        /// Path as the user gave it.
        path: String,
    },
    /// A cloud published by an external vision process over the bus.
    Vision {
        /// Name the publisher gave itself.
        publisher: String,
    },
}

/// The phase of a run a trial belongs to.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Encode, Decode, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// A point of the space-filling initial design.
    Init,
    /// A point of the initial design carried over from a similar object's past run.
    Transfer,
    /// A point chosen by the acquisition function.
    Infill,
    /// A re-evaluation of the best predicted point.
    Final,
}

impl Phase {
    /// Every phase, in run order.
    pub const ALL: [Phase; 4] = [Phase::Init, Phase::Transfer, Phase::Infill, Phase::Final];

    /// The phase's number on the wire (the bus): its position in [`Phase::ALL`].
    pub fn code(self) -> u8 {
        match self {
            Phase::Init => 0,
            Phase::Transfer => 1,
            Phase::Infill => 2,
            Phase::Final => 3,
        }
    }

    /// The phase with this wire number, if any.
    pub fn from_code(code: u8) -> Option<Phase> {
        Phase::ALL.get(usize::from(code)).copied()
    }

    /// The snake_case name used in JSON and tables.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Init => "init",
            Phase::Transfer => "transfer",
            Phase::Infill => "infill",
            Phase::Final => "final",
        }
    }
}

/// Which acquisition function chooses infill points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InfillKind {
    /// Expected Quantile Improvement (Picheny et al. 2013), the paper's criterion.
    Eqi,
    /// EQI as mlrMBO computes it (τ for τ², nugget added to the sd), for comparison.
    EqiPaperCompat,
    /// Expected Improvement.
    Ei,
    /// Confidence bound (lower for minimisation, upper for maximisation).
    ConfidenceBound,
    /// Noisy Expected Improvement over the incumbent, correlation included.
    NoisyEi,
}

/// Covariance kernel of the Gaussian-process surrogate (all tensor-product, anisotropic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    /// Matérn ν = 3/2, the paper's kernel.
    Matern32,
    /// Matérn ν = 5/2.
    Matern52,
    /// Squared exponential (Gaussian).
    SquaredExponential,
    /// Chosen at every from-scratch fit: whichever of Matérn 3/2, Matérn 5/2 and the
    /// squared exponential has the highest posterior on the data (Engram's default
    /// engine). Warm-started refits keep the kernel their anchor fit chose.
    Selected,
}

/// Whether the score is to be maximised (grasp success) or minimised (a cost).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Larger scores are better.
    Maximize,
    /// Smaller scores are better.
    Minimize,
}

/// A parameter set placed in a new run's initial design because it worked on a similar
/// object: where it came from and how well it did there.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct TransferredPoint {
    /// The similar object it was optimised for.
    pub from_object: String,
    /// The run that found it.
    pub from_run: RunId,
    /// The parameters, in the unit cube of the new run's space.
    pub unit_params: Vec<f64>,
    /// Mean final score it reached on `from_object`.
    pub final_mean: f64,
}

/// Most source trials one [`TransferPrior`] carries: three full runs of the paper's
/// budget with room to spare, and small enough for one record.
pub const PRIOR_POINTS_MAX: usize = 1_000;

/// A similar object's experience handed to a new run as a prior for its model: the
/// source runs' scored trials, and how much the new run should believe them.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct TransferPrior {
    /// The similar object the trials were made on.
    pub from_object: String,
    /// How much visual similarity lets the source count, in \[0, 1\] (1: the most
    /// similar a known part can be; 0: the least, which fades the prior out).
    pub similarity_weight: f64,
    /// The source trials, each a point of the new run's unit cube and its score.
    pub points: Vec<PriorPoint>,
}

/// One source trial of a [`TransferPrior`].
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct PriorPoint {
    /// The parameters, in the unit cube of the new run's space.
    pub unit_params: Vec<f64>,
    /// The score the source object got there.
    pub score: f64,
}

/// An object entered the robot's world, with the point cloud of its shape.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct ObjectObserved {
    /// The object's name, unique in the semantic memory.
    pub object: String,
    /// Where the cloud came from.
    pub source: ObjectSource,
    /// Surface points as the similarity compares them (resampled, normalised into the
    /// unit sphere); may be empty when only the digest is recorded.
    pub cloud: Vec<[f32; 3]>,
    /// [`cloud_digest`] of the full cloud, so a cloud kept elsewhere can be matched.
    pub cloud_digest: u64,
    /// The part's size: RMS distance of its surface points to their centroid, in metres,
    /// measured before normalisation (which erases it). `None` when unknown (schema v1
    /// records, clouds of unknown scale). Schema v2.
    #[serde(default)]
    pub size_m: Option<f32>,
}

/// Schema v1 of [`ObjectObserved`], kept to decode old logs.
#[derive(Debug, Clone, PartialEq, Decode)]
pub(crate) struct ObjectObservedV1 {
    pub object: String,
    pub source: ObjectSource,
    pub cloud: Vec<[f32; 3]>,
    pub cloud_digest: u64,
}

impl ObjectObservedV1 {
    /// The v2 event: size unknown.
    pub(crate) fn upgrade(self) -> ObjectObserved {
        ObjectObserved {
            object: self.object,
            source: self.source,
            cloud: self.cloud,
            cloud_digest: self.cloud_digest,
            size_m: None,
        }
    }
}

/// An optimisation run began: everything needed to replay or resume it.
///
/// Schema v2 added [`arm`](RunStarted::arm) and [`heap_seed`](RunStarted::heap_seed);
/// v1 records decode with an empty arm and a heap seed derived from the run seed.
/// Schema v3 added [`prior`](RunStarted::prior) and
/// [`transferred_first`](RunStarted::transferred_first); older records decode without a
/// prior, their transferred points last. Schema v4 added [`engine`](RunStarted::engine);
/// older records decode without it.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct RunStarted {
    /// The run's id.
    pub run: RunId,
    /// The object being tuned for.
    pub object: String,
    /// The parameter space.
    pub space: ParamSpace,
    /// Split of the evaluation budget.
    pub budget: Budget,
    /// Seed of every random choice the optimiser makes in this run (design, proposals).
    pub seed: u64,
    /// EQI quantile level β.
    pub beta: f64,
    /// Acquisition function.
    pub infill: InfillKind,
    /// Surrogate kernel.
    pub kernel: KernelKind,
    /// Optimisation direction of the score.
    pub direction: Direction,
    /// Proposals evaluated at once (1 = sequential).
    pub parallel: u32,
    /// Parameter sets taken from similar objects into the initial design.
    pub transferred: Vec<TransferredPoint>,
    /// The experiment arm this run belongs to (`""`: none), so arms are told apart by
    /// name, never by counting transferred points.
    #[serde(default)]
    pub arm: String,
    /// Seed of the robot's side of every trial (heaps, camera noise), independent of
    /// [`seed`](RunStarted::seed): two runs can share their heaps and differ in design,
    /// or the reverse.
    #[serde(default)]
    pub heap_seed: u64,
    /// A similar object's trials as a prior for the model (`None`: the paper's transfer
    /// or a cold start).
    #[serde(default)]
    pub prior: Option<TransferPrior>,
    /// Whether the transferred points open the initial design (tried first) instead of
    /// closing it (the paper).
    #[serde(default)]
    pub transferred_first: bool,
    /// The engine's other settings (`None`: not recorded, as in every run of schema
    /// ≤ 3; such a run goes on with [`EngineSettings::schema_v3`] of its infill). Boxed: most events are
    /// trials, and an [`Event`] is as large as its largest variant.
    #[serde(default)]
    pub engine: Option<Box<EngineSettings>>,
}

/// Schema v3 of [`RunStarted`], kept to decode old logs.
#[derive(Debug, Clone, PartialEq, Decode)]
pub(crate) struct RunStartedV3 {
    pub run: RunId,
    pub object: String,
    pub space: ParamSpace,
    pub budget: Budget,
    pub seed: u64,
    pub beta: f64,
    pub infill: InfillKind,
    pub kernel: KernelKind,
    pub direction: Direction,
    pub parallel: u32,
    pub transferred: Vec<TransferredPoint>,
    pub arm: String,
    pub heap_seed: u64,
    pub prior: Option<TransferPrior>,
    pub transferred_first: bool,
}

impl RunStartedV3 {
    /// The current event: the engine settings not recorded.
    pub(crate) fn upgrade(self) -> RunStarted {
        RunStarted {
            run: self.run,
            object: self.object,
            space: self.space,
            budget: self.budget,
            seed: self.seed,
            beta: self.beta,
            infill: self.infill,
            kernel: self.kernel,
            direction: self.direction,
            parallel: self.parallel,
            transferred: self.transferred,
            arm: self.arm,
            heap_seed: self.heap_seed,
            prior: self.prior,
            transferred_first: self.transferred_first,
            engine: None,
        }
    }
}

/// Schema v2 of [`RunStarted`], kept to decode old logs.
#[derive(Debug, Clone, PartialEq, Decode)]
pub(crate) struct RunStartedV2 {
    pub run: RunId,
    pub object: String,
    pub space: ParamSpace,
    pub budget: Budget,
    pub seed: u64,
    pub beta: f64,
    pub infill: InfillKind,
    pub kernel: KernelKind,
    pub direction: Direction,
    pub parallel: u32,
    pub transferred: Vec<TransferredPoint>,
    pub arm: String,
    pub heap_seed: u64,
}

impl RunStartedV2 {
    /// The current event: no prior, transferred points last, the engine settings not
    /// recorded.
    pub(crate) fn upgrade(self) -> RunStarted {
        RunStarted {
            run: self.run,
            object: self.object,
            space: self.space,
            budget: self.budget,
            seed: self.seed,
            beta: self.beta,
            infill: self.infill,
            kernel: self.kernel,
            direction: self.direction,
            parallel: self.parallel,
            transferred: self.transferred,
            arm: self.arm,
            heap_seed: self.heap_seed,
            prior: None,
            transferred_first: false,
            engine: None,
        }
    }
}

/// Schema v1 of [`RunStarted`], kept to decode old logs.
#[derive(Debug, Clone, PartialEq, Decode)]
pub(crate) struct RunStartedV1 {
    pub run: RunId,
    pub object: String,
    pub space: ParamSpace,
    pub budget: Budget,
    pub seed: u64,
    pub beta: f64,
    pub infill: InfillKind,
    pub kernel: KernelKind,
    pub direction: Direction,
    pub parallel: u32,
    pub transferred: Vec<TransferredPoint>,
}

impl RunStartedV1 {
    /// The current event: no arm, the heap seed a v2 run of this seed gets by default,
    /// no prior, the engine settings not recorded.
    pub(crate) fn upgrade(self) -> RunStarted {
        RunStarted {
            heap_seed: RunStarted::default_heap_seed(self.seed),
            prior: None,
            transferred_first: false,
            engine: None,
            run: self.run,
            object: self.object,
            space: self.space,
            budget: self.budget,
            seed: self.seed,
            beta: self.beta,
            infill: self.infill,
            kernel: self.kernel,
            direction: self.direction,
            parallel: self.parallel,
            transferred: self.transferred,
            arm: String::new(),
        }
    }
}

impl RunStarted {
    /// The heap seed of a run that was given none: a SplitMix64 step of the run seed
    /// under its own constant, so it never equals a seed the optimiser draws from.
    pub fn default_heap_seed(seed: u64) -> u64 {
        let mut z = seed ^ 0x6865_6170_735f_7631; // "heaps_v1"
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// One parameter set was evaluated (or the evaluation failed).
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct TrialEvaluated {
    /// The run it belongs to.
    pub run: RunId,
    /// 0-based position in the run's sequence of trials.
    pub iteration: u32,
    /// The phase of the run.
    pub phase: Phase,
    /// The parameters in the unit cube.
    pub unit_params: Vec<f64>,
    /// The same parameters in physical units.
    pub params: Vec<f64>,
    /// The score; `None` exactly when `failure` is set.
    pub score: Option<f64>,
    /// Grasp attempts made (0 when the black box does not report them).
    pub attempts: u32,
    /// Successful attempts among them.
    pub successes: u32,
    /// Wall-clock time of the evaluation, µs.
    pub wall_time_us: u64,
    /// Why the evaluation failed, when it did.
    pub failure: Option<String>,
}

/// What one evaluation of a parameter set gave: the one result type from the robot to
/// the optimiser and the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Evaluation {
    /// A finite score.
    Score {
        /// The score.
        score: f64,
        /// Attempts made (0 if the black box does not say).
        attempts: u32,
        /// Successes among them.
        successes: u32,
    },
    /// No score, for this reason.
    Failed(String),
}

impl Evaluation {
    /// A bare score, from a black box that does not count attempts.
    pub fn score(score: f64) -> Evaluation {
        Evaluation::Score {
            score,
            attempts: 0,
            successes: 0,
        }
    }

    /// A failure, for this reason.
    pub fn failed(why: impl Into<String>) -> Evaluation {
        Evaluation::Failed(why.into())
    }

    /// The score, if there is one.
    pub fn value(&self) -> Option<f64> {
        match self {
            Evaluation::Score { score, .. } => Some(*score),
            Evaluation::Failed(_) => None,
        }
    }
}

impl TrialEvaluated {
    /// What the evaluation gave, as the optimiser is told it.
    pub fn evaluation(&self) -> Evaluation {
        match (self.score, &self.failure) {
            (Some(score), _) => Evaluation::Score {
                score,
                attempts: self.attempts,
                successes: self.successes,
            },
            (None, why) => Evaluation::Failed(why.clone().unwrap_or_default()),
        }
    }
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The whole budget was spent.
    Completed,
    /// Too many consecutive evaluations failed.
    TooManyFailures {
        /// The number of consecutive failures that stopped it.
        consecutive: u32,
    },
    /// The run was abandoned for another reason.
    Aborted {
        /// What happened.
        reason: String,
    },
}

/// An optimisation run ended.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct RunFinished {
    /// The run's id.
    pub run: RunId,
    /// The object it tuned for.
    pub object: String,
    /// The recommended point (best GP mean among evaluated points), unit cube.
    pub best_unit_params: Vec<f64>,
    /// The same in physical units.
    pub best_params: Vec<f64>,
    /// The surrogate's predicted score at the recommended point, if a model existed.
    pub predicted: Option<f64>,
    /// Scores of the final evaluations of the recommended point.
    pub final_scores: Vec<f64>,
    /// Why it ended.
    pub termination: Termination,
}

impl RunFinished {
    /// Mean of the final scores (`None` without final scores).
    pub fn final_mean(&self) -> Option<f64> {
        if self.final_scores.is_empty() {
            return None;
        }
        Some(self.final_scores.iter().sum::<f64>() / self.final_scores.len() as f64)
    }

    /// Sample standard deviation of the final scores (`None` with fewer than two).
    pub fn final_sd(&self) -> Option<f64> {
        let n = self.final_scores.len();
        let mean = self.final_mean()?;
        if n < 2 {
            return None;
        }
        let ss: f64 = self.final_scores.iter().map(|s| (s - mean).powi(2)).sum();
        Some((ss / (n - 1) as f64).sqrt())
    }
}

/// The similarity model embedded an object's cloud.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct EmbeddingComputed {
    /// The object.
    pub object: String,
    /// Identifier of the model and weights that produced it.
    pub model_id: String,
    /// The global feature vector.
    pub vector: Vec<f32>,
}

/// Every fact Engram records. Each variant's payload is encoded on its own, behind
/// the envelope's explicit type tag ([`EventType::tag`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// See [`ObjectObserved`].
    ObjectObserved(ObjectObserved),
    /// See [`RunStarted`].
    RunStarted(RunStarted),
    /// See [`TrialEvaluated`].
    TrialEvaluated(TrialEvaluated),
    /// See [`RunFinished`].
    RunFinished(RunFinished),
    /// See [`EmbeddingComputed`].
    EmbeddingComputed(EmbeddingComputed),
}

/// The type of an event: its envelope tag, schema version and JSON name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EventType {
    /// [`ObjectObserved`].
    ObjectObserved,
    /// [`RunStarted`].
    RunStarted,
    /// [`TrialEvaluated`].
    TrialEvaluated,
    /// [`RunFinished`].
    RunFinished,
    /// [`EmbeddingComputed`].
    EmbeddingComputed,
}

impl EventType {
    /// Every event type, in tag order.
    pub const ALL: [EventType; 5] = [
        EventType::ObjectObserved,
        EventType::RunStarted,
        EventType::TrialEvaluated,
        EventType::RunFinished,
        EventType::EmbeddingComputed,
    ];

    /// The envelope's type tag. Frozen: never renumber.
    pub fn tag(self) -> u8 {
        match self {
            EventType::ObjectObserved => 1,
            EventType::RunStarted => 2,
            EventType::TrialEvaluated => 3,
            EventType::RunFinished => 4,
            EventType::EmbeddingComputed => 5,
        }
    }

    /// The type with this tag, if any.
    pub fn from_tag(tag: u8) -> Option<EventType> {
        EventType::ALL.into_iter().find(|t| t.tag() == tag)
    }

    /// The current schema version of this type's payload.
    pub fn schema_version(self) -> u16 {
        match self {
            EventType::RunStarted => 4,
            EventType::ObjectObserved => 2,
            _ => 1,
        }
    }

    /// Every schema version of this type's payload that this build decodes.
    pub fn schema_versions(self) -> std::ops::RangeInclusive<u16> {
        1..=self.schema_version()
    }

    /// The snake_case name used in the JSON-lines export (`trial_evaluated`, …).
    pub fn name(self) -> &'static str {
        match self {
            EventType::ObjectObserved => "object_observed",
            EventType::RunStarted => "run_started",
            EventType::TrialEvaluated => "trial_evaluated",
            EventType::RunFinished => "run_finished",
            EventType::EmbeddingComputed => "embedding_computed",
        }
    }

    /// The type with this snake_case name, if any.
    pub fn from_name(name: &str) -> Option<EventType> {
        EventType::ALL.into_iter().find(|t| t.name() == name)
    }
}

impl Event {
    /// This event's type.
    pub fn event_type(&self) -> EventType {
        match self {
            Event::ObjectObserved(_) => EventType::ObjectObserved,
            Event::RunStarted(_) => EventType::RunStarted,
            Event::TrialEvaluated(_) => EventType::TrialEvaluated,
            Event::RunFinished(_) => EventType::RunFinished,
            Event::EmbeddingComputed(_) => EventType::EmbeddingComputed,
        }
    }

    /// The run this event belongs to, for run and trial events.
    pub fn run(&self) -> Option<RunId> {
        match self {
            Event::RunStarted(e) => Some(e.run),
            Event::TrialEvaluated(e) => Some(e.run),
            Event::RunFinished(e) => Some(e.run),
            Event::ObjectObserved(_) | Event::EmbeddingComputed(_) => None,
        }
    }

    /// The object this event names, when it names one directly.
    pub fn object(&self) -> Option<&str> {
        match self {
            Event::ObjectObserved(e) => Some(&e.object),
            Event::RunStarted(e) => Some(&e.object),
            Event::RunFinished(e) => Some(&e.object),
            Event::EmbeddingComputed(e) => Some(&e.object),
            Event::TrialEvaluated(_) => None,
        }
    }
}

/// A 64-bit FNV-1a digest of a cloud's coordinates (content identity, not security).
pub fn cloud_digest(cloud: &[[f32; 3]]) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for point in cloud {
        for coord in point {
            for byte in coord.to_le_bytes() {
                hash ^= u64::from(byte);
                hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    hash
}
