//! Trials for the fleet: a run farms its evaluations to evaluators on other hosts.
//!
//! Request/reply on `engram.<fleet>.trial.<kind>` (`kind` names the robot: `sim` for
//! the simulated cell), served by a NATS queue group so that each request goes to one
//! evaluator of the kind, whichever the server picks. A request that no evaluator
//! answers within its time (the evaluator died, or is gone) is sent again — to the
//! queue group, so to another evaluator if one is there — and after the last try the
//! trial is a failure naming why. Each [`FarmClient::evaluate`] returns exactly one
//! evaluation: a late answer to an abandoned try goes nowhere, so nothing is recorded
//! twice. Both sides check what they receive: the JSON must parse, the parameters lie
//! in [0, 1], the counts are bounded.

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use engram_events::Evaluation;
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};

use crate::config::FleetConfig;
use crate::error::{nats, FleetError};
use crate::replicator::connect;

/// Most parameters a farmed trial may carry.
pub const PARAMS_MAX: usize = 64;
/// Most grasp attempts a farmed trial may ask for.
pub const ATTEMPTS_MAX: u32 = 1000;
/// Largest request or reply, bytes.
pub const TRIAL_BYTES_MAX: usize = 64 << 10;

/// The subject trials of robot kind `kind` are farmed on.
pub fn trial_subject(fleet: &str, kind: &str) -> String {
    format!("engram.{fleet}.trial.{kind}")
}

/// One trial to evaluate: what a robot needs, and who asks (for its log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialJob {
    /// The cell whose run it is.
    pub cell: String,
    /// The part in the bin.
    pub object: String,
    /// The run, in that cell.
    pub run: u64,
    /// The run's iteration.
    pub iteration: u32,
    /// The parameters, scaled to [0, 1].
    pub unit_params: Vec<f64>,
    /// Grasp attempts.
    pub attempts: u32,
    /// Seed of the heap and camera.
    pub seed: u64,
}

/// Why a farmed request was refused (answered as a failed trial).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JobRefused {
    /// The request is not a trial job.
    #[error("the request is not a trial job: {0}")]
    Malformed(String),
    /// Too large.
    #[error("the request is {0} bytes, more than {TRIAL_BYTES_MAX}")]
    TooLarge(usize),
    /// Wrong parameter count.
    #[error("the request has {got} parameters; this evaluator's space has {expected}")]
    WrongDimension {
        /// In the request.
        got: usize,
        /// Of the space.
        expected: usize,
    },
    /// A parameter outside [0, 1].
    #[error("parameter {index} is {value}, outside [0, 1]")]
    OutOfRange {
        /// Which.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// Attempts out of bounds.
    #[error("{0} attempts is outside 1..={ATTEMPTS_MAX}")]
    Attempts(u32),
    /// The object name is empty or too long.
    #[error("the object name is empty or longer than 128 bytes")]
    BadObject,
}

impl TrialJob {
    /// Parses and checks a request for an evaluator of `dim` parameters.
    pub fn parse(bytes: &[u8], dim: usize) -> Result<TrialJob, JobRefused> {
        if bytes.len() > TRIAL_BYTES_MAX {
            return Err(JobRefused::TooLarge(bytes.len()));
        }
        let job: TrialJob =
            serde_json::from_slice(bytes).map_err(|e| JobRefused::Malformed(e.to_string()))?;
        if job.unit_params.len() != dim || dim > PARAMS_MAX {
            return Err(JobRefused::WrongDimension {
                got: job.unit_params.len(),
                expected: dim,
            });
        }
        if let Some((index, value)) = job
            .unit_params
            .iter()
            .enumerate()
            .find(|(_, u)| !(u.is_finite() && (0.0..=1.0).contains(*u)))
        {
            return Err(JobRefused::OutOfRange {
                index,
                value: *value,
            });
        }
        if job.attempts == 0 || job.attempts > ATTEMPTS_MAX {
            return Err(JobRefused::Attempts(job.attempts));
        }
        if job.object.is_empty() || job.object.len() > 128 {
            return Err(JobRefused::BadObject);
        }
        Ok(job)
    }
}

/// An evaluation as it crosses the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Reply {
    Score {
        score: f64,
        attempts: u32,
        successes: u32,
        evaluator: String,
    },
    Failed {
        why: String,
        evaluator: String,
    },
}

fn reply_bytes(e: &Evaluation, evaluator: &str) -> Vec<u8> {
    let reply = match e {
        Evaluation::Score {
            score,
            attempts,
            successes,
        } => Reply::Score {
            score: *score,
            attempts: *attempts,
            successes: *successes,
            evaluator: evaluator.to_owned(),
        },
        Evaluation::Failed(why) => Reply::Failed {
            why: why.clone(),
            evaluator: evaluator.to_owned(),
        },
    };
    serde_json::to_vec(&reply).unwrap_or_default()
}

fn parse_reply(bytes: &[u8], asked: u32) -> Result<Evaluation, String> {
    if bytes.len() > TRIAL_BYTES_MAX {
        return Err(format!("a reply of {} bytes", bytes.len()));
    }
    match serde_json::from_slice::<Reply>(bytes).map_err(|e| format!("a malformed reply: {e}"))? {
        Reply::Score {
            score,
            attempts,
            successes,
            ..
        } if score.is_finite() && successes <= attempts && attempts <= asked => {
            Ok(Evaluation::Score {
                score,
                attempts,
                successes,
            })
        }
        Reply::Score { score, .. } => Err(format!("a reply with an impossible score {score}")),
        Reply::Failed { why, evaluator } => Ok(Evaluation::Failed(format!(
            "{} (evaluator {evaluator})",
            why.chars().take(2000).collect::<String>()
        ))),
    }
}

/// The optimizer's side: sends trials to the fleet's evaluators and waits for one answer.
pub struct FarmClient {
    runtime: tokio::runtime::Runtime,
    client: async_nats::Client,
    subject: String,
    cell: String,
    try_timeout: Duration,
    tries: u32,
}

impl std::fmt::Debug for FarmClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FarmClient")
            .field("subject", &self.subject)
            .finish()
    }
}

impl FarmClient {
    /// Connects to the fleet `config` names, to farm trials of robot kind `kind`; each
    /// try waits `try_timeout` for an answer, `tries` tries in all.
    pub fn connect(
        config: &FleetConfig,
        kind: &str,
        try_timeout: Duration,
        tries: u32,
    ) -> Result<FarmClient, FleetError> {
        engram_events::check_cell_name(kind)
            .map_err(|e| FleetError::Config(format!("robot kind: {e}")))?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| FleetError::Io(format!("starting the farm's runtime: {e}")))?;
        let client = runtime.block_on(connect(config, true))?;
        Ok(FarmClient {
            runtime,
            client,
            subject: trial_subject(&config.fleet, kind),
            cell: config.cell.clone(),
            try_timeout,
            tries: tries.max(1),
        })
    }

    /// Evaluates one trial somewhere in the fleet; blocks until an answer or the last
    /// try's timeout. Always exactly one evaluation.
    pub fn evaluate(&self, mut job: TrialJob) -> Evaluation {
        job.cell.clone_from(&self.cell);
        let payload = match serde_json::to_vec(&job) {
            Ok(p) => bytes::Bytes::from(p),
            Err(e) => return Evaluation::failed(format!("encoding the trial: {e}")),
        };
        self.runtime.block_on(async {
            let mut last = String::from("no evaluator answered");
            for attempt in 1..=self.tries {
                // The client's own request timeout (10 s by default) would cut a long
                // trial short: each try gets the try timeout, no more, no less.
                let request = self.client.send_request(
                    self.subject.clone(),
                    async_nats::Request::new()
                        .payload(payload.clone())
                        .timeout(Some(self.try_timeout)),
                );
                match tokio::time::timeout(self.try_timeout + Duration::from_secs(1), request).await
                {
                    Ok(Ok(msg)) => match parse_reply(&msg.payload, job.attempts) {
                        Ok(e) => return e,
                        Err(why) => last = format!("evaluator sent {why}"),
                    },
                    Ok(Err(e)) => {
                        last = format!("{e}");
                        // No responders: wait a little for an evaluator to come back.
                        tokio::time::sleep(Duration::from_millis(200).min(self.try_timeout)).await;
                    }
                    Err(_) => {
                        last = format!("no answer within {:?}", self.try_timeout);
                    }
                }
                tracing::warn!(
                    run = job.run,
                    iteration = job.iteration,
                    "fleet trial, try {attempt} of {}: {last}",
                    self.tries
                );
            }
            Evaluation::failed(format!(
                "no evaluator of the fleet answered {} tries on {} ({last})",
                self.tries, self.subject
            ))
        })
    }
}

/// The evaluator's side: answers trials of robot kind `kind` for the fleet until `stop`,
/// `workers` at once, each with `evaluate` (a robot of this host). `dim` is the size of
/// the parameter space the robot understands.
pub async fn serve<F, Fut>(
    config: &FleetConfig,
    kind: &str,
    dim: usize,
    workers: usize,
    evaluate: F,
    stop: Arc<AtomicBool>,
) -> Result<u64, FleetError>
where
    F: Fn(TrialJob) -> Fut + Clone + 'static,
    Fut: Future<Output = Evaluation> + 'static,
{
    engram_events::check_cell_name(kind)
        .map_err(|e| FleetError::Config(format!("robot kind: {e}")))?;
    let client = connect(config, true).await?;
    let subject = trial_subject(&config.fleet, kind);
    let mut requests = client
        .queue_subscribe(subject.clone(), format!("evaluators-{kind}"))
        .await
        .map_err(|e| nats(&format!("subscribing to {subject}"), e))?;
    let slots = Arc::new(tokio::sync::Semaphore::new(workers.max(1)));
    let mut served = 0u64;
    while !stop.load(Ordering::Acquire) {
        let Ok(next) = tokio::time::timeout(Duration::from_millis(100), requests.next()).await
        else {
            continue;
        };
        let Some(msg) = next else { break };
        let Some(reply) = msg.reply.clone() else {
            continue;
        };
        let Ok(permit) = slots.clone().acquire_owned().await else {
            break;
        };
        served += 1;
        let (client, evaluate, cell) = (client.clone(), evaluate.clone(), config.cell.clone());
        tokio::task::spawn_local(async move {
            let evaluation = match TrialJob::parse(&msg.payload, dim) {
                Ok(job) => evaluate(job).await,
                Err(why) => {
                    tracing::warn!("refused a farmed trial: {why}");
                    Evaluation::failed(why.to_string())
                }
            };
            if let Err(e) = client
                .publish(reply, reply_bytes(&evaluation, &cell).into())
                .await
            {
                tracing::warn!("answering a farmed trial: {e}");
            }
            drop(permit);
        });
    }
    let _ = client.flush().await;
    Ok(served)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job() -> TrialJob {
        TrialJob {
            cell: "a".into(),
            object: "peg".into(),
            run: 1,
            iteration: 2,
            unit_params: vec![0.5, 0.25],
            attempts: 15,
            seed: 9,
        }
    }

    #[test]
    fn a_job_and_its_answer_cross_intact_and_nonsense_is_refused() {
        let bytes = serde_json::to_vec(&job()).unwrap();
        assert_eq!(TrialJob::parse(&bytes, 2).unwrap(), job());
        assert!(matches!(
            TrialJob::parse(&bytes, 3),
            Err(JobRefused::WrongDimension { .. })
        ));
        assert!(matches!(
            TrialJob::parse(b"{", 2),
            Err(JobRefused::Malformed(_))
        ));
        let mut out = job();
        out.unit_params[1] = 1.5;
        let bytes = serde_json::to_vec(&out).unwrap();
        assert!(matches!(
            TrialJob::parse(&bytes, 2),
            Err(JobRefused::OutOfRange { index: 1, .. })
        ));
        let mut zero = job();
        zero.attempts = 0;
        assert!(matches!(
            TrialJob::parse(&serde_json::to_vec(&zero).unwrap(), 2),
            Err(JobRefused::Attempts(0))
        ));
        let e = Evaluation::Score {
            score: 40.0,
            attempts: 15,
            successes: 6,
        };
        assert_eq!(parse_reply(&reply_bytes(&e, "x"), 15).unwrap(), e);
        assert!(
            parse_reply(&reply_bytes(&e, "x"), 10).is_err(),
            "more attempts than asked"
        );
        let failed = parse_reply(&reply_bytes(&Evaluation::failed("jammed"), "x"), 15).unwrap();
        assert_eq!(failed, Evaluation::failed("jammed (evaluator x)"));
        assert!(parse_reply(
            br#"{"score":{"score":1.0,"attempts":1,"successes":2,"evaluator":"x"}}"#,
            15
        )
        .is_err());
        assert!(parse_reply(b"nonsense", 15).is_err());
    }
}
