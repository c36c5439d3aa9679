//! The loop of a life: observe each part, pick its transfer source, start or resume
//! its runs, drive them — all recorded, so a restart continues where it stopped.

use std::sync::Arc;
use std::time::Instant;

use engram_bo::run::{Ending, Status, Stop};
use engram_events::{Event, ObjectSource, RunId, RunStarted, SpaceDigest};
use engram_optimizer_actor::Timing;
use engram_similarity_actor::Observe;
use engram_store::Store;

use crate::drive::{drive, load_run};
use crate::error::LifeError;
use crate::plan::{LifeConfig, Step};
use crate::source::{random_points, transfer_source};
use crate::system::Actors;

/// What a life tells its observer (a progress display) as it goes.
#[derive(Debug, Clone)]
pub enum LifeEvent {
    /// A run already finished in the log was skipped.
    Skipped,
    /// A run begins (or resumes) with `told` trials already in the log.
    RunBegins {
        /// Its first event.
        started: RunStarted,
        /// Trials already told.
        told: u32,
    },
    /// A trial of run `run` was committed.
    Trial {
        /// The run.
        run: RunId,
        /// Where it stands.
        status: Status,
    },
    /// A run finished.
    RunEnds(RunRow),
}

/// Receives a life's [`LifeEvent`]s.
pub type Observer = Arc<dyn Fn(LifeEvent) + Send + Sync>;

/// One run this life drove to its end.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The part.
    pub part: String,
    /// The run.
    pub run: RunId,
    /// The transfer source and its distance (NaN when resumed: not recomputed).
    pub from: Option<(String, f32)>,
    /// Final scores at the recommendation.
    pub final_scores: Vec<f64>,
    /// Wall time of this drive, s.
    pub seconds: f64,
    /// Where its trials' time went.
    pub timing: Timing,
}

impl RunRow {
    /// Mean of the final scores (0 without any).
    pub fn final_mean(&self) -> f64 {
        let n = self.final_scores.len().max(1) as f64;
        self.final_scores.iter().sum::<f64>() / n
    }
}

/// A run a step still needs: its first event, its trials so far, its transfer source.
struct Job {
    started: RunStarted,
    trials: Vec<engram_events::TrialEvaluated>,
    from: Option<(String, f32)>,
}

/// How a life ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LifeReport {
    /// The runs driven to their end this time, in order.
    pub rows: Vec<RunRow>,
    /// Wall time, s.
    pub seconds: f64,
    /// Set when a run stopped early: which run, of which part, and why.
    pub stopped: Option<(RunId, String, Stop)>,
}

/// The runs of `step.part` on `space` (of its arm when `by_arm`): (run, finished).
fn runs_of_step(
    store: &Store,
    step: &Step,
    space: SpaceDigest,
    by_arm: bool,
) -> Result<Vec<(RunId, bool)>, engram_store::StoreError> {
    store.with_memories(|m| {
        m.episodic()
            .runs_in(&step.part, space)
            .filter(|(_, r)| !by_arm || r.arm == step.arm.name)
            .map(|(id, r)| (id, r.finished_seq.is_some()))
            .collect()
    })
}

/// Lives `config` on `actors` (which must include a similarity actor) until every step
/// is done or a run stops.
pub async fn live(
    actors: &Actors,
    config: &LifeConfig,
    catalogue_cloud: impl Fn(&str) -> Option<Vec<[f32; 3]>>,
    observer: Observer,
) -> Result<LifeReport, LifeError> {
    let total_runs: u64 = config.steps.iter().map(|s| u64::from(s.runs)).sum();
    let life_span = tracing::info_span!("life", steps = config.steps.len(), runs = total_runs);
    let similarity = actors
        .similarity
        .as_ref()
        .ok_or(LifeError::ActorGone("similarity"))?;
    let space = config.plan.space.digest();
    let mut rows = Vec::new();
    let life_start = Instant::now();
    for step in &config.steps {
        let name = &step.part;
        let cloud = catalogue_cloud(name).ok_or_else(|| LifeError::UnknownPart(name.clone()))?;
        similarity
            .send(Observe {
                object: name.clone(),
                // Catalogue clouds are in metres.
                size_m: engram_similarity::cloud::size(&cloud),
                cloud,
                source: ObjectSource::Catalogue,
            })
            .await
            .map_err(|_| LifeError::ActorGone("similarity"))?
            .map_err(|source| LifeError::Similarity {
                what: format!("registering {name}"),
                source,
            })?;
        let (of, by_arm) = (step.clone(), config.by_arm);
        let runs = actors
            .read(move |s| runs_of_step(s, &of, space, by_arm))
            .await?;
        let finished = runs.iter().filter(|(_, f)| *f).count() as u32;
        for _ in 0..finished.min(step.runs) {
            observer(LifeEvent::Skipped);
        }
        let need = step.runs.saturating_sub(finished) as usize;
        // The runs this step still needs: the open ones resumed first, then new ones.
        // Every run's configuration is fixed before any is driven (its transfer source
        // is another part, finished in an earlier step), so driving them at once gives
        // each the very trials it would have had alone.
        let mut jobs: Vec<Job> = Vec::with_capacity(need);
        for &(id, _) in runs.iter().filter(|(_, f)| !*f).take(need) {
            let (started, trials) = actors
                .read(move |s| Ok(load_run(s, id, Some(space))))
                .await??;
            let from = started
                .transferred
                .first()
                .map(|p| (p.from_object.clone(), f32::NAN));
            jobs.push(Job {
                started,
                trials,
                from,
            });
        }
        let mut k = finished + jobs.len() as u32;
        while jobs.len() < need {
            let count = step.arm.transfer_count;
            let source = match (count, step.arm.source.rank()) {
                (0, _) => None,
                (_, Some(rank)) => transfer_source(actors, name, space, rank, &step.arm).await?,
                (_, None) => Some(random_points(
                    config.plan.space.dim(),
                    count,
                    config.plan.run_seed(name, k),
                )),
            };
            let run = actors
                .read(|s| s.with_memories(|m| m.episodic().next_run_id()))
                .await?;
            let (transferred, prior, from) = match source {
                Some(s) => (s.points, s.prior, Some((s.object, s.distance))),
                None => {
                    if count > 0 {
                        tracing::warn!(
                            part = name.as_str(),
                            arm = step.arm.name.as_str(),
                            "no known part to transfer from yet: this run of the arm starts cold"
                        );
                    }
                    (Vec::new(), None, None)
                }
            };
            let started = config
                .plan
                .started(run, name, k, &step.arm, transferred, prior);
            // Refuse a bad configuration before anything is recorded.
            // (The configuration alone: the design is drawn once, by the actor that drives.)
            engram_bo::BoConfig::from_run_started(&started)
                .map_err(engram_bo::run::RunError::from)?;
            actors
                .append(vec![Event::RunStarted(started.clone())])
                .await?;
            jobs.push(Job {
                started,
                trials: Vec::new(),
                from,
            });
            k += 1;
        }
        let at_once = actors.optimizers.len().max(1);
        while !jobs.is_empty() {
            let batch: Vec<Job> = jobs.drain(..at_once.min(jobs.len())).collect();
            let mut meta = Vec::with_capacity(batch.len());
            let mut drives = Vec::with_capacity(batch.len());
            for (i, job) in batch.into_iter().enumerate() {
                let run = job.started.run;
                let run_span = tracing::info_span!(
                    parent: &life_span,
                    "run",
                    run,
                    part = name.as_str()
                );
                observer(LifeEvent::RunBegins {
                    started: job.started.clone(),
                    told: job.trials.len() as u32,
                });
                let obs = observer.clone();
                let driving = drive(
                    &actors.optimizers[i],
                    job.started,
                    job.trials,
                    config.attempts,
                    run_span,
                    Box::new(move |status| {
                        obs(LifeEvent::Trial {
                            run,
                            status: status.clone(),
                        })
                    }),
                );
                // Each run's own wall time, not its batch's.
                drives.push(async move {
                    let t = Instant::now();
                    (driving.await, t.elapsed())
                });
                meta.push((run, job.from));
            }
            let reports = futures_util::future::join_all(drives).await;
            let mut stopped = None;
            for ((run, from), (report, took)) in meta.into_iter().zip(reports) {
                let report = report?;
                match report.ending {
                    Ending::Finished(f) => {
                        let row = RunRow {
                            part: name.clone(),
                            run,
                            from,
                            final_scores: f.final_scores,
                            seconds: took.as_secs_f64(),
                            timing: report.timing,
                        };
                        observer(LifeEvent::RunEnds(row.clone()));
                        rows.push(row);
                    }
                    Ending::Stopped(stop) => {
                        stopped.get_or_insert((run, name.clone(), stop));
                    }
                }
            }
            if stopped.is_some() {
                return Ok(LifeReport {
                    rows,
                    seconds: life_start.elapsed().as_secs_f64(),
                    stopped,
                });
            }
        }
    }
    Ok(LifeReport {
        rows,
        seconds: life_start.elapsed().as_secs_f64(),
        stopped: None,
    })
}

/// Where a life's trial time went (medians over its trials).
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSplit {
    /// Trials counted.
    pub trials: usize,
    /// The robot's own work per trial, s.
    pub robot_s_median: Option<f64>,
    /// The engine's work per trial, ms.
    pub model_ms_median: Option<f64>,
    /// Everything else per trial (bus, evaluator, durable write), µs.
    pub orchestration_us_median: Option<f64>,
    /// Of which the durable write, µs.
    pub durable_write_us_median: Option<f64>,
    /// The robot's total time, s.
    pub robot_seconds: f64,
    /// The robot's share of all run time, %.
    pub robot_share_percent: Option<f64>,
}

fn median(v: &mut [u64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2] as f64
    } else {
        (v[n / 2 - 1] as f64 + v[n / 2] as f64) / 2.0
    })
}

impl TimeSplit {
    /// The split of `rows`' trials.
    pub fn of(rows: &[RunRow]) -> TimeSplit {
        let all = |f: fn(&Timing) -> &Vec<u64>| -> Vec<u64> {
            rows.iter()
                .flat_map(|r| f(&r.timing).iter().copied())
                .collect()
        };
        let (mut robot, mut model, mut over, mut durable) = (
            all(|t| &t.robot_us),
            all(|t| &t.model_us),
            all(|t| &t.overhead_us),
            all(|t| &t.durable_us),
        );
        let run_seconds: f64 = rows.iter().map(|r| r.seconds).sum();
        let robot_seconds = robot.iter().map(|&v| v as f64).sum::<f64>() / 1e6;
        TimeSplit {
            trials: robot.len(),
            robot_s_median: median(&mut robot).map(|v| v / 1e6),
            model_ms_median: median(&mut model).map(|v| v / 1e3),
            orchestration_us_median: median(&mut over),
            durable_write_us_median: median(&mut durable),
            robot_seconds,
            robot_share_percent: (run_seconds > 0.0).then(|| 100.0 * robot_seconds / run_seconds),
        }
    }
}
