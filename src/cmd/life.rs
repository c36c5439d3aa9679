//! `engram life`: the robot meets part after part, tunes each by BO on the simulated
//! cell, and starts each new part from what worked on the most similar part it knows.
//!
//! The life is the driver of the actors (`Actors`): the similarity actor registers each
//! part and names its nearest known part, the optimizer actor drives the runs over the
//! bus, the evaluator and robot actors grasp (in this process, or elsewhere with
//! `engram actor evaluator`), and the memory actor writes every step to the log.
//!
//! Everything is in the log: killed at any moment and started again with the same
//! command, it skips finished runs, resumes the unfinished one at its next iteration,
//! and goes on — no trial lost or repeated.

use std::time::{Duration, Instant};

use actix::prelude::*;
use anyhow::Context;
use engram_bus::cloud::CloudLimits;
use engram_evaluator::EvaluatorActor;
use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, ObjectSource, ParamSpace, ParamSpec,
    RunStarted, TransferredPoint,
};
use engram_memory::{Append, MemoryActor, Read};
use engram_optimizer::actor::{Drive, OptimizerActor, OptimizerSettings, RunEnding, Timing};
use engram_optimizer::bo::BoConfig;
use engram_rng::Rng;
use engram_robot::Backend;
use engram_sim::eval::SimConfig;
use engram_sim::pipeline::PARAMS;
use engram_similarity::actor::{Listen, Nearest, Observe, SimilarityActor};
use engram_store::{ProceduralMemory, Store};
use serde_json::json;

use super::similarity::{part_cloud, Comparer, Method};
use crate::runner;
use crate::table::{num, Table};

/// One step of a life: this many runs of one part, learned this way.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The part.
    pub part: String,
    /// Runs wanted.
    pub runs: u32,
    /// Parameter sets transferred from the most similar known part (0: cold start).
    pub transfer_count: usize,
    /// Infill criterion.
    pub infill: InfillKind,
}

/// What `engram life` was asked to do.
pub struct LifeArgs {
    /// The steps, in the order the robot meets them.
    pub steps: Vec<Step>,
    /// Count a step's runs by its arm (same infill, same number of transferred points),
    /// not by part alone: what experiments that learn one part several ways need.
    pub by_arm: bool,
    /// Budget split.
    pub budget: Budget,
    /// Grasp attempts per evaluation.
    pub attempts: usize,
    /// Seed of the whole life.
    pub seed: u64,
    /// How similarity is measured.
    pub method: Method,
    /// PointNet weights.
    pub model: std::path::PathBuf,
    /// Print the summary as JSON.
    pub json: bool,
    /// Run an evaluator (and the simulated robot) in this process; otherwise one must
    /// be running elsewhere (`engram actor evaluator`).
    pub local_evaluator: bool,
    /// Register clouds published on `engram/vision/cloud` while the life runs.
    pub listen_vision: bool,
    /// How long to wait for an evaluator's answer.
    pub trial_timeout: Duration,
}

/// The built-in sequence: like the paper's A, B, C1, C2, D, D′.
pub const DEFAULT_PARTS: [&str; 6] = [
    "hex-nut",
    "l-bracket",
    "peg",
    "peg-xl",
    "bracket",
    "bracket-vhacd",
];

/// The grasp pipeline's parameter space.
pub fn grasp_space() -> ParamSpace {
    ParamSpace {
        params: PARAMS
            .iter()
            .map(|p| ParamSpec {
                name: p.name.into(),
                low: p.low,
                high: p.high,
                unit: p.unit.into(),
            })
            .collect(),
    }
}

/// The actors of one life, each on its own thread, and how to stop them.
pub struct Actors {
    /// The log's single writer.
    pub memory: Addr<MemoryActor>,
    /// Registers parts and names the nearest known one.
    pub similarity: Addr<SimilarityActor>,
    /// Drives runs over the bus.
    pub optimizer: Addr<OptimizerActor>,
    /// The in-process evaluator, when there is one.
    pub evaluator: Option<Addr<EvaluatorActor>>,
    arbiters: Vec<Arbiter>,
}

impl Actors {
    /// Starts the memory, similarity, optimizer and (with `local_evaluator`) the
    /// evaluator and robot actors. Must be called inside an actix system.
    pub fn start(
        store: Store,
        comparer: Comparer,
        local_evaluator: bool,
        listen_vision: bool,
        settings: OptimizerSettings,
    ) -> anyhow::Result<Actors> {
        let arbiters: Vec<Arbiter> = (0..4).map(|_| Arbiter::new()).collect();
        let memory = engram_memory::start(store, true, &arbiters[0].handle());
        let listen = if listen_vision {
            Listen::Bus(CloudLimits::default())
        } else {
            Listen::Messages
        };
        let similarity = engram_similarity::actor::start(
            comparer,
            memory.clone(),
            listen,
            &arbiters[1].handle(),
        )
        .context("starting the similarity actor")?;
        let optimizer =
            engram_optimizer::actor::start(memory.clone(), settings, &arbiters[2].handle())
                .context("starting the optimizer actor")?;
        let evaluator = if local_evaluator {
            Some(
                engram_evaluator::start(
                    Backend::Sim(SimConfig::default()),
                    grasp_space(),
                    "engram-evaluator",
                    &arbiters[3].handle(),
                )
                .context("starting the evaluator actor")?,
            )
        } else {
            None
        };
        Ok(Actors {
            memory,
            similarity,
            optimizer,
            evaluator,
            arbiters,
        })
    }

    /// Runs a read-only query on the store through the memory actor.
    pub async fn read<T: Send + 'static>(
        &self,
        f: impl FnOnce(&Store) -> Result<T, engram_store::StoreError> + Send + 'static,
    ) -> anyhow::Result<T> {
        Ok(self
            .memory
            .send(Read::new(f))
            .await
            .map_err(|_| anyhow::anyhow!("the memory actor stopped"))??)
    }

    /// Appends events through the memory actor.
    pub async fn append(&self, events: Vec<Event>) -> anyhow::Result<std::ops::Range<u64>> {
        Ok(self
            .memory
            .send(Append(events))
            .await
            .map_err(|_| anyhow::anyhow!("the memory actor stopped"))??
            .seqs)
    }

    /// Stops every actor and waits for their threads (ports are released, the store
    /// is closed).
    pub fn stop(self) {
        let Actors {
            memory,
            similarity,
            optimizer,
            evaluator,
            arbiters,
        } = self;
        drop((memory, similarity, optimizer, evaluator));
        for a in &arbiters {
            a.stop();
        }
        for a in arbiters {
            let _ = a.join();
        }
    }
}

/// The runs of `part` (of one arm when `arm` is given): (run, finished).
fn runs_of_step(
    store: &Store,
    part: &str,
    arm: Option<&Step>,
) -> Result<Vec<(u64, bool)>, engram_store::StoreError> {
    let runs: Vec<(u64, bool, Option<u64>)> = store.with_memories(|m| {
        m.episodic()
            .runs_of(part)
            .map(|(id, r)| (id, r.finished_seq.is_some(), r.started_seq))
            .collect()
    })?;
    let mut out = Vec::new();
    for (id, finished, started) in runs {
        if let Some(arm) = arm {
            let Some(Event::RunStarted(s)) = started
                .map(|seq| store.get(seq))
                .transpose()?
                .flatten()
                .map(|r| r.event)
            else {
                continue;
            };
            if s.infill != arm.infill || s.transferred.len() != arm.transfer_count {
                continue;
            }
        }
        out.push((id, finished));
    }
    Ok(out)
}

/// The most similar other part with finished runs, its distance, and its best sets.
async fn transfer_source(
    actors: &Actors,
    part: &str,
    count: usize,
) -> anyhow::Result<Option<(String, f32, Vec<TransferredPoint>)>> {
    let procedural = actors
        .read(|s| s.with_memories(|m| m.procedural().clone()))
        .await?;
    // Only parts tuned in this parameter space can lend their parameters (a log may also
    // hold runs of other black boxes, e.g. `engram optimize` or `engram demo`).
    let dim = grasp_space().params.len();
    let candidates: Vec<String> = procedural
        .objects()
        .iter()
        .filter(|(name, entries)| {
            name.as_str() != part && entries.iter().any(|e| e.best_unit_params.len() == dim)
        })
        .map(|(name, _)| name.clone())
        .collect();
    if candidates.is_empty() {
        return Ok(None);
    }
    let nearest = actors
        .similarity
        .send(Nearest {
            object: part.to_string(),
            among: Some(candidates),
        })
        .await
        .map_err(|_| anyhow::anyhow!("the similarity actor stopped"))?
        .map_err(|e| anyhow::anyhow!("finding the part most similar to {part}: {e}"))?;
    Ok(nearest.map(|(name, d)| {
        let points = procedural
            .ranked(&name)
            .iter()
            .filter(|e| e.best_unit_params.len() == dim)
            .take(count)
            .map(|e| TransferredPoint {
                from_object: name.clone(),
                from_run: e.run,
                unit_params: e.best_unit_params.clone(),
                final_mean: e.final_mean,
            })
            .collect();
        (name, d, points)
    }))
}

struct Row {
    part: String,
    run: u64,
    from: Option<(String, f32)>,
    final_scores: Vec<f64>,
    seconds: f64,
    timing: Timing,
}

/// Runs the life to its end (or to a clean stop on Ctrl-C).
pub fn run(store: Store, args: &LifeArgs) -> anyhow::Result<std::process::ExitCode> {
    let comparer = Comparer::new(args.method, &args.model)?;
    let system = actix_rt::System::new();
    let settings = OptimizerSettings {
        trial_timeout: args.trial_timeout,
        max_failures: 5,
        stop: runner::stop_flag(),
    };
    let actors = system.block_on(async {
        Actors::start(
            store,
            comparer,
            args.local_evaluator,
            args.listen_vision,
            settings,
        )
    })?;
    let result = system.block_on(live(&actors, args));
    actors.stop();
    result
}

async fn live(actors: &Actors, args: &LifeArgs) -> anyhow::Result<std::process::ExitCode> {
    let total_runs: u64 = args.steps.iter().map(|s| u64::from(s.runs)).sum();
    let overall = indicatif::ProgressBar::with_draw_target(
        Some(total_runs),
        indicatif::ProgressDrawTarget::stderr(),
    );
    overall.set_style(
        indicatif::ProgressStyle::with_template("life [{bar:30}] {pos}/{len} runs ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let life_span = tracing::info_span!("life", steps = args.steps.len(), runs = total_runs);
    let mut rows = Vec::new();
    let life_start = Instant::now();
    for step in &args.steps {
        let name = &step.part;
        let part = engram_sim::parts::part(name)
            .with_context(|| format!("unknown part {name:?} (see `engram sim parts`)"))?;
        actors
            .similarity
            .send(Observe {
                object: name.clone(),
                cloud: part_cloud(part),
                source: ObjectSource::Catalogue,
            })
            .await
            .map_err(|_| anyhow::anyhow!("the similarity actor stopped"))?
            .map_err(|e| anyhow::anyhow!("registering {name}: {e}"))?;
        for k in 0..step.runs {
            let (of, arm, by_arm) = (name.clone(), step.clone(), args.by_arm);
            let runs: Vec<(u64, bool)> = actors
                .read(move |s| runs_of_step(s, &of, by_arm.then_some(&arm)))
                .await?;
            let finished = runs.iter().filter(|(_, f)| *f).count() as u32;
            if finished > k {
                overall.inc(1);
                continue;
            }
            let t = Instant::now();
            let (started, trials, from) = match runs.iter().find(|(_, f)| !*f) {
                Some((id, _)) => {
                    let id = *id;
                    let (started, trials) =
                        actors.read(move |s| Ok(runner::load_run(s, id))).await??;
                    let from = started
                        .transferred
                        .first()
                        .map(|p| (p.from_object.clone(), f32::NAN));
                    (started, trials, from)
                }
                None => {
                    let source = if step.transfer_count > 0 {
                        transfer_source(actors, name, step.transfer_count).await?
                    } else {
                        None
                    };
                    let run = actors
                        .read(|s| s.with_memories(|m| m.episodic().next_run_id()))
                        .await?;
                    let transferred = source.as_ref().map(|s| s.2.clone()).unwrap_or_default();
                    let started = RunStarted {
                        run,
                        object: name.clone(),
                        space: grasp_space(),
                        budget: args.budget,
                        seed: Rng::derive(args.seed, run).next_u64(),
                        beta: 0.7,
                        infill: step.infill,
                        kernel: KernelKind::Matern32,
                        direction: Direction::Maximize,
                        parallel: 1,
                        transferred,
                    };
                    BoConfig::from_run_started(&started)?;
                    actors
                        .append(vec![Event::RunStarted(started.clone())])
                        .await?;
                    (started, Vec::new(), source.map(|s| (s.0, s.1)))
                }
            };
            let run_span = tracing::info_span!(
                parent: &life_span,
                "run",
                run = started.run,
                part = name.as_str()
            );
            let bar = runner::progress(&started, trials.len() as u32);
            let progress_bar = bar.clone();
            let report = actors
                .optimizer
                .send(Drive {
                    started: started.clone(),
                    trials,
                    attempts: args.attempts as u32,
                    span: run_span,
                    progress: Box::new(move |done, status| {
                        progress_bar.set_position(u64::from(done));
                        progress_bar.set_message(status.to_string());
                    }),
                })
                .await
                .map_err(|_| anyhow::anyhow!("the optimizer actor stopped"))??;
            bar.finish_and_clear();
            let finished = match report.ending {
                RunEnding::Finished(f) => f,
                RunEnding::Interrupted => {
                    eprintln!("life stopped during run {} on {name}; start the same command again to continue", started.run);
                    return Ok(std::process::ExitCode::from(130));
                }
                RunEnding::TooManyFailures(n) => {
                    anyhow::bail!(
                        "run {} on {name} stopped after {n} failed trials in a row (the last reason is in `engram memory episodic --run {}`); start the same command again to retry",
                        started.run,
                        started.run
                    );
                }
            };
            overall.suspend(|| {
                eprintln!(
                    "run {} on {name}: final mean {} % ± {}{}",
                    started.run,
                    num(finished.final_mean(), 1),
                    num(finished.final_sd(), 1),
                    from.as_ref()
                        .map(|(f, _)| format!(" (transfer from {f})"))
                        .unwrap_or_default()
                )
            });
            rows.push(Row {
                part: name.clone(),
                run: started.run,
                from,
                final_scores: finished.final_scores,
                seconds: t.elapsed().as_secs_f64(),
                timing: report.timing,
            });
            overall.inc(1);
        }
    }
    overall.finish_and_clear();
    let procedural = actors
        .read(|s| s.with_memories(|m| m.procedural().clone()))
        .await?;
    summary(&procedural, args, &rows, life_start.elapsed().as_secs_f64());
    Ok(std::process::ExitCode::SUCCESS)
}

fn summary(procedural: &ProceduralMemory, args: &LifeArgs, rows: &[Row], seconds: f64) {
    if args.json {
        let list: Vec<_> = rows
            .iter()
            .map(|r| {
                let n = r.final_scores.len().max(1) as f64;
                json!({
                    "part": r.part, "run": r.run,
                    "transfer_from": r.from.as_ref().map(|f| &f.0),
                    "distance": r.from.as_ref().map(|f| f.1).filter(|d| d.is_finite()),
                    "final_scores": r.final_scores,
                    "final_mean": r.final_scores.iter().sum::<f64>() / n,
                    "seconds": r.seconds,
                    "robot_seconds": r.timing.robot_us.iter().sum::<u64>() as f64 / 1e6,
                })
            })
            .collect();
        println!(
            "{}",
            json!({"runs": list, "seconds": seconds, "time": time_split(rows)})
        );
        return;
    }
    let mut t = Table::new(&[
        "part",
        "runs",
        "best final mean",
        "mean of runs",
        "transfer from (this life)",
    ]);
    let mut parts: Vec<&String> = Vec::new();
    for s in &args.steps {
        if !parts.contains(&&s.part) {
            parts.push(&s.part);
        }
    }
    for name in parts {
        let entries = procedural.ranked(name);
        let mean = if entries.is_empty() {
            None
        } else {
            Some(entries.iter().map(|e| e.final_mean).sum::<f64>() / entries.len() as f64)
        };
        let from: Vec<String> = rows
            .iter()
            .filter(|r| &r.part == name)
            .filter_map(|r| {
                r.from.as_ref().map(|(f, d)| {
                    if d.is_finite() {
                        format!("{f} ({d:.3})")
                    } else {
                        f.clone()
                    }
                })
            })
            .collect();
        t.row(vec![
            name.clone(),
            entries.len().to_string(),
            num(entries.first().map(|e| e.final_mean), 1),
            num(mean, 1),
            if from.is_empty() {
                "-".into()
            } else {
                from.join(", ")
            },
        ]);
    }
    print!("{}", t.render());
    println!(
        "{} runs in {:.0} s this time; every trial is in the log (`engram memory episodic`).",
        rows.len(),
        seconds
    );
    let t = time_split(rows);
    if t["trials"].as_u64().unwrap_or(0) > 0 {
        println!(
            "time per trial: robot {} s, model {} ms, orchestration {} µs of which the durable write {} µs (medians); robot share of all run time {} %",
            num(t["robot_s_median"].as_f64(), 3),
            num(t["model_ms_median"].as_f64(), 2),
            num(t["orchestration_us_median"].as_f64(), 0),
            num(t["durable_write_us_median"].as_f64(), 0),
            num(t["robot_share_percent"].as_f64(), 1),
        );
    }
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
        (v[n / 2 - 1] + v[n / 2]) as f64 / 2.0
    })
}

/// Where this life's trial time went: robot, model, orchestration.
fn time_split(rows: &[Row]) -> serde_json::Value {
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
    let robot_total = robot.iter().sum::<u64>() as f64 / 1e6;
    json!({
        "trials": robot.len(),
        "robot_s_median": median(&mut robot).map(|v| v / 1e6),
        "model_ms_median": median(&mut model).map(|v| v / 1e3),
        "orchestration_us_median": median(&mut over),
        "durable_write_us_median": median(&mut durable),
        "robot_seconds": robot_total,
        "robot_share_percent": if run_seconds > 0.0 { Some(100.0 * robot_total / run_seconds) } else { None },
    })
}
