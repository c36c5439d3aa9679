//! `engram life`: the robot meets part after part, tunes each by BO on the simulated
//! cell, and starts each new part from what worked on the most similar part it knows.
//!
//! Everything is in the log: killed at any moment and started again with the same
//! command, it skips finished runs, resumes the unfinished one at its next iteration,
//! and goes on — no trial lost or repeated.

use std::time::{Duration, Instant};

use anyhow::Context;
use engram_events::{
    cloud_digest, Budget, Direction, EmbeddingComputed, Event, InfillKind, KernelKind,
    ObjectObserved, ObjectSource, ParamSpace, ParamSpec, RunStarted, TransferredPoint,
};
use engram_optimizer::bo::{BoConfig, Optimizer};
use engram_rng::Rng;
use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::pipeline::{GraspParams, PARAMS};
use engram_store::Store;
use serde_json::json;

use super::similarity::{part_cloud, Comparer, Descriptor, Method, CLOUD_POINTS};
use crate::blackbox::Reply;
use crate::runner::{self, Ending};
use crate::table::{num, Table};

/// What `engram life` was asked to do.
pub struct LifeArgs {
    /// Parts in the order the robot meets them.
    pub parts: Vec<String>,
    /// Runs per part.
    pub runs: u32,
    /// Whether to transfer from the most similar known part.
    pub transfer: bool,
    /// How many parameter sets to transfer.
    pub transfer_count: usize,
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

fn ensure_observed(
    store: &Store,
    part: &engram_sim::parts::Part,
    comparer: &Comparer,
) -> anyhow::Result<()> {
    let known = store.with_memories(|m| {
        m.semantic()
            .object(&part.name)
            .is_some_and(|e| !e.cloud.is_empty())
    })?;
    if known {
        return Ok(());
    }
    let cloud = engram_similarity::cloud::prepare(&part_cloud(part), CLOUD_POINTS, 0)?;
    let mut events = vec![Event::ObjectObserved(ObjectObserved {
        object: part.name.clone(),
        source: ObjectSource::Catalogue,
        cloud_digest: cloud_digest(&cloud),
        cloud: cloud.clone(),
    })];
    if let (Method::PointNet, Descriptor::Vector(vector)) =
        (comparer.method(), comparer.describe(&cloud)?)
    {
        events.push(Event::EmbeddingComputed(EmbeddingComputed {
            object: part.name.clone(),
            model_id: comparer.model_id().to_string(),
            vector,
        }));
    }
    store.append_batch(&events)?;
    Ok(())
}

/// The most similar other part with finished runs, its distance, and its best sets.
fn transfer_source(
    store: &Store,
    part: &str,
    comparer: &Comparer,
    count: usize,
) -> anyhow::Result<Option<(String, f32, Vec<TransferredPoint>)>> {
    let (semantic, procedural) =
        store.with_memories(|m| (m.semantic().clone(), m.procedural().clone()))?;
    let Some(me) = semantic.object(part) else {
        return Ok(None);
    };
    // The semantic memory already holds each part's embedding by model id (recorded when
    // the part was observed): use it, and embed only what has none.
    let describe = |entry: &engram_store::SemanticEntry| -> anyhow::Result<Descriptor> {
        match (comparer.method(), entry.embeddings.get(comparer.model_id())) {
            (Method::PointNet, Some(stored)) => Ok(Descriptor::Vector(stored.vector.clone())),
            _ => comparer.describe(&entry.cloud),
        }
    };
    let mine = describe(me)?;
    let mut best: Option<(String, f32)> = None;
    for (name, entries) in procedural.objects() {
        if name == part || entries.is_empty() {
            continue;
        }
        let Some(other) = semantic.object(name).filter(|e| !e.cloud.is_empty()) else {
            continue;
        };
        let d = comparer.distance(&mine, &describe(other)?);
        if best.as_ref().is_none_or(|(_, bd)| d < *bd) {
            best = Some((name.clone(), d));
        }
    }
    Ok(best.map(|(name, d)| {
        let points = procedural
            .ranked(&name)
            .iter()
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
}

/// Runs the life to its end (or to a clean stop on Ctrl-C).
pub fn run(store: &Store, args: &LifeArgs) -> anyhow::Result<std::process::ExitCode> {
    let comparer = Comparer::new(args.method, &args.model)?;
    let config = SimConfig::default();
    let stop = runner::stop_flag();
    let total_runs = args.parts.len() as u64 * u64::from(args.runs);
    let overall = indicatif::ProgressBar::with_draw_target(
        Some(total_runs),
        indicatif::ProgressDrawTarget::stderr(),
    );
    overall.set_style(
        indicatif::ProgressStyle::with_template("life [{bar:30}] {pos}/{len} runs ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut rows = Vec::new();
    let life_start = Instant::now();
    for name in &args.parts {
        let part = engram_sim::parts::part(name)
            .with_context(|| format!("unknown part {name:?} (see `engram sim parts`)"))?;
        ensure_observed(store, part, &comparer)?;
        for k in 0..args.runs {
            let runs: Vec<(u64, bool)> = store.with_memories(|m| {
                m.episodic()
                    .runs_of(name)
                    .map(|(id, r)| (id, r.finished_seq.is_some()))
                    .collect()
            })?;
            let finished = runs.iter().filter(|(_, f)| *f).count() as u32;
            if finished > k {
                overall.inc(1);
                continue;
            }
            let t = Instant::now();
            let (started, trials, from) = match runs.iter().find(|(_, f)| !*f) {
                Some((id, _)) => {
                    let (started, trials) = runner::load_run(store, *id)?;
                    let from = started
                        .transferred
                        .first()
                        .map(|p| (p.from_object.clone(), f32::NAN));
                    (started, trials, from)
                }
                None => {
                    let source = if args.transfer {
                        transfer_source(store, name, &comparer, args.transfer_count)?
                    } else {
                        None
                    };
                    let run = store.with_memories(|m| m.episodic().next_run_id())?;
                    let transferred = source.as_ref().map(|s| s.2.clone()).unwrap_or_default();
                    let started = RunStarted {
                        run,
                        object: name.clone(),
                        space: grasp_space(),
                        budget: args.budget,
                        seed: Rng::derive(args.seed, run).next_u64(),
                        beta: 0.7,
                        infill: InfillKind::Eqi,
                        kernel: KernelKind::Matern32,
                        direction: Direction::Maximize,
                        parallel: 1,
                        transferred,
                    };
                    BoConfig::from_run_started(&started)?;
                    store.append(&Event::RunStarted(started.clone()))?;
                    (started, Vec::new(), source.map(|s| (s.0, s.1)))
                }
            };
            let mut opt = Optimizer::resume(BoConfig::from_run_started(&started)?, &trials)?;
            let bar = runner::progress(&started, opt.next_iteration());
            let run_seed = started.seed;
            let ending =
                runner::drive(store, &started, &mut opt, 1, 5, &stop, &bar, &mut |batch| {
                    batch
                        .iter()
                        .map(|p| {
                            let t = Instant::now();
                            let reply = match GraspParams::from_unit(&p.unit) {
                                Err(e) => Reply::Failed(e.to_string()),
                                Ok(params) => {
                                    let e = evaluate(
                                        part,
                                        &params,
                                        &config,
                                        args.attempts,
                                        Rng::derive(run_seed, u64::from(p.iteration)).next_u64(),
                                    );
                                    Reply::Score {
                                        score: e.score,
                                        attempts: e.attempts.len() as u32,
                                        successes: e.successes,
                                    }
                                }
                            };
                            (reply, t.elapsed())
                        })
                        .collect::<Vec<(Reply, Duration)>>()
                })?;
            bar.finish_and_clear();
            if ending != Ending::Finished {
                eprintln!("life stopped during run {} on {name}; start the same command again to continue", started.run);
                return Ok(std::process::ExitCode::from(130));
            }
            let finished = runner::finish(store, &started, &mut opt)?;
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
            });
            overall.inc(1);
        }
    }
    overall.finish_and_clear();
    summary(store, args, &rows, life_start.elapsed().as_secs_f64())?;
    Ok(std::process::ExitCode::SUCCESS)
}

fn summary(store: &Store, args: &LifeArgs, rows: &[Row], seconds: f64) -> anyhow::Result<()> {
    let procedural = store.with_memories(|m| m.procedural().clone())?;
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
                })
            })
            .collect();
        println!("{}", json!({"runs": list, "seconds": seconds}));
        return Ok(());
    }
    let mut t = Table::new(&[
        "part",
        "runs",
        "best final mean",
        "mean of runs",
        "transfer from (this life)",
    ]);
    for name in &args.parts {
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
    Ok(())
}
