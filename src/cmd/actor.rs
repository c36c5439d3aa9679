//! `engram actor …`: one actor alone in its process, found by the others through the bus.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Duration;

use actix::prelude::*;
use anyhow::Context;
use clap::Subcommand;
use engram_bus::Topic;
use engram_events::ObjectSource;
use engram_robot_actor::Backend;
use engram_similarity_actor::{CloudLimits, Listen, Observe};
use engram_store::Store;

use engram_life::grasp_space;
use engram_similarity::compare::Comparer;

use super::args::CompareArgs;
use super::similarity::part_cloud;
use crate::progress;

/// The actors that can run alone.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The evaluator and its robot: answers `engram/trial/request` on the bus.
    Evaluator {
        /// Use an external black box (JSON lines, as for `engram optimize`) as the robot
        /// instead of the simulated cell.
        #[arg(long, value_name = "COMMAND")]
        external: Option<String>,
        /// Time limit of one external evaluation.
        #[arg(long, default_value = "10m", value_parser = humantime::parse_duration)]
        trial_timeout: Duration,
        /// Robots (each with its own backend: its own child process for --external):
        /// how many trials this evaluator works on at once (lives with --jobs or
        /// --parallel send several).
        #[arg(long, default_value_t = 1, value_name = "N")]
        robots: usize,
        /// Serve the fleet this data directory joined (`engram fleet join`) instead of
        /// the bus: trials farmed by any cell's `engram life --evaluator fleet`.
        #[arg(long)]
        fleet: bool,
        /// The robot kind served to the fleet (a subject token): cells farm trials to
        /// evaluators of one kind (`sim` is the simulated cell).
        #[arg(long, default_value = "sim", value_name = "KIND")]
        kind: String,
    },
    /// The similarity actor: registers clouds from `engram/vision/cloud` in the semantic
    /// memory of --data (with its memory actor, the log's single writer) and answers
    /// on `engram/similarity/nearest`. The catalogue parts are registered first.
    Similarity {
        #[command(flatten)]
        compare: CompareArgs,
        /// Most points accepted in one cloud.
        #[arg(long, default_value_t = 1_000_000)]
        max_points: usize,
    },
}

/// `engram actor …`: runs the actor asked for (its memory in the log in `data`) until
/// stopped.
pub fn run(data: &Path, command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Evaluator {
            external,
            trial_timeout,
            robots,
            fleet,
            kind,
        } => {
            anyhow::ensure!((1..=64).contains(&robots), "--robots must be 1 to 64");
            let backend = match external {
                Some(command) => Backend::External {
                    argv: engram_robot_actor::split_command(&command)?,
                    timeout: trial_timeout,
                },
                None => Backend::Sim(engram_sim::eval::SimConfig::default()),
            };
            if fleet {
                return fleet_evaluator(data, backend, robots, &kind);
            }
            evaluator(backend, robots)
        }
        Command::Similarity {
            compare,
            max_points,
        } => {
            let comparer = compare.comparer(data)?;
            similarity(super::open(data)?, comparer, max_points)
        }
    }
}

/// Waits until Ctrl-C (or SIGTERM), then stops `arbiters` and waits for them.
fn serve_until_stopped(system: &actix_rt::SystemRunner, arbiters: Vec<Arbiter>) {
    let stop = progress::stop_flag();
    system.block_on(async move {
        while !stop.load(Ordering::SeqCst) {
            actix_rt::time::sleep(Duration::from_millis(50)).await;
        }
    });
    for a in &arbiters {
        a.stop();
    }
    for a in arbiters {
        let _ = a.join();
    }
}

/// `engram actor evaluator`: the evaluator and its robot, until stopped.
fn evaluator(backend: Backend, robots: usize) -> anyhow::Result<ExitCode> {
    let system = actix_rt::System::new();
    let arbiter = Arbiter::new();
    let handle = arbiter.handle();
    let robots = engram_robot_actor::start(backend, robots);
    let robot = robots.addr.clone();
    let addr = system.block_on(async move {
        engram_evaluator_actor::start(robot, grasp_space(), "engram-evaluator", &handle)
    })?;
    println!(
        "evaluator ready: answering {} on {} (Ctrl-C to stop)",
        Topic::TrialRequest.service(),
        Topic::TrialResult.service()
    );
    serve_until_stopped(&system, vec![arbiter]);
    drop(addr);
    system.block_on(robots.stop(engram_robot_actor::STOP_TIMEOUT));
    Ok(ExitCode::SUCCESS)
}

/// `engram actor evaluator --fleet`: answers the fleet's trials of one robot kind with
/// this host's robots, until stopped.
fn fleet_evaluator(
    data: &Path,
    backend: Backend,
    robots: usize,
    kind: &str,
) -> anyhow::Result<ExitCode> {
    let config = super::fleet::joined(data)?;
    let system = actix_rt::System::new();
    let workers = robots;
    let robots = engram_robot_actor::start(backend, robots);
    let addr = robots.addr.clone();
    let space = grasp_space();
    let dim = space.params.len();
    println!(
        "evaluator ready: answering {} for fleet {} as cell {} (Ctrl-C to stop)",
        engram_fleet::trials::trial_subject(&config.fleet, kind),
        config.fleet,
        config.cell
    );
    let evaluate = move |job: engram_fleet::trials::TrialJob| {
        let (addr, space) = (addr.clone(), space.clone());
        async move {
            let grasp = engram_robot_actor::Grasp {
                params: space.to_physical(&job.unit_params),
                object: job.object,
                run: job.run,
                trial: job.iteration,
                unit_params: job.unit_params,
                attempts: job.attempts,
                seed: job.seed,
            };
            match addr.send(grasp).await {
                Ok(g) => g.evaluation,
                Err(e) => engram_events::Evaluation::failed(format!("the robot is gone: {e}")),
            }
        }
    };
    let served = system.block_on(engram_fleet::trials::serve(
        &config,
        kind,
        dim,
        workers,
        evaluate,
        progress::stop_flag(),
    ))?;
    system.block_on(robots.stop(engram_robot_actor::STOP_TIMEOUT));
    eprintln!("served {served} trials");
    Ok(ExitCode::SUCCESS)
}

/// `engram actor similarity`: registers the catalogue, then every cloud from the bus.
fn similarity(store: Store, comparer: Comparer, max_points: usize) -> anyhow::Result<ExitCode> {
    let system = actix_rt::System::new();
    let arbiters: Vec<Arbiter> = (0..2).map(|_| Arbiter::new()).collect();
    let (h0, h1) = (arbiters[0].handle(), arbiters[1].handle());
    let limits = CloudLimits {
        max_points,
        ..CloudLimits::default()
    };
    system.block_on(async move {
        let memory = engram_memory_actor::start(store, true, &h0);
        let similarity = engram_similarity_actor::start(comparer, memory, Listen::Bus(limits), &h1)
            .context("starting the similarity actor")?;
        for part in engram_sim::parts::catalogue() {
            similarity
                .send({
                    let cloud = part_cloud(part);
                    Observe {
                        object: part.name.clone(),
                        size_m: engram_similarity::cloud::size(&cloud),
                        cloud,
                        source: ObjectSource::Catalogue,
                    }
                })
                .await
                .map_err(|_| anyhow::anyhow!("the similarity actor stopped"))?
                .map_err(|e| anyhow::anyhow!("registering {}: {e}", part.name))?;
        }
        anyhow::Ok(())
    })?;
    println!(
        "similarity ready: registering clouds from {}, answering on {} (Ctrl-C to stop)",
        Topic::VisionCloud.service(),
        Topic::SimilarityNearest.service()
    );
    serve_until_stopped(&system, arbiters);
    Ok(ExitCode::SUCCESS)
}
