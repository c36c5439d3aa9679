//! `engram life`: the lifelong loop on the simulated cell — arguments in, the
//! `engram-life` library does the living, a progress display and a summary out.

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use engram_life::system::LocalEvaluator;
use engram_life::{Actors, LifeConfig, LifeReport, SystemConfig, TimeSplit};
use engram_optimizer_actor::OptimizerSettings;
use engram_robot_actor::Backend;
use engram_sim::eval::SimConfig;
use engram_similarity::compare::Comparer;
use engram_similarity_actor::{CloudLimits, Listen};
use engram_store::{ProceduralMemory, Store};
use serde_json::json;

use super::similarity::part_cloud;
use crate::progress;
use crate::table::{num, Table};

/// What `engram life` was asked to do, beyond the life's own configuration.
pub struct LifeArgs {
    /// The life.
    pub config: LifeConfig,
    /// How parts are compared.
    pub comparer: Comparer,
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

/// The catalogue cloud of a part of the simulated cell, if it has one.
pub fn catalogue_cloud(name: &str) -> Option<Vec<[f32; 3]>> {
    engram_sim::parts::part(name).map(part_cloud)
}

/// Runs the life to its end (or to a clean stop on Ctrl-C).
pub fn run(store: Store, args: LifeArgs) -> anyhow::Result<ExitCode> {
    let system = actix_rt::System::new();
    let listen = if args.listen_vision {
        Listen::Bus(CloudLimits::default())
    } else {
        Listen::Messages
    };
    let config = SystemConfig {
        store,
        similarity: Some((args.comparer, listen)),
        evaluator: args.local_evaluator.then(|| LocalEvaluator {
            backend: Backend::Sim(SimConfig::default()),
            robots: args.config.plan.parallel as usize,
            space: args.config.plan.space.clone(),
        }),
        optimizer: OptimizerSettings {
            trial_timeout: args.trial_timeout,
            limits: Default::default(),
            stop: progress::stop_flag(),
        },
    };
    let actors = system.block_on(async { Actors::start(config) })?;
    let total: u64 = args.config.steps.iter().map(|s| u64::from(s.runs)).sum();
    let observer = progress::life_observer(total);
    let report = system.block_on(engram_life::live(
        &actors,
        &args.config,
        catalogue_cloud,
        Arc::clone(&observer.0),
    ));
    observer.1.finish_and_clear();
    let procedural = system.block_on(actors.read(|s| s.with_memories(|m| m.procedural().clone())));
    actors.stop();
    let report = report?;
    if let Some((run, part, stop)) = &report.stopped {
        return match stop {
            engram_bo::run::Stop::Interrupted => {
                eprintln!("life stopped during run {run} on {part}; start the same command again to continue");
                Ok(ExitCode::from(130))
            }
            engram_bo::run::Stop::TooManyFailures(n) => anyhow::bail!(
                "run {run} on {part} stopped after {n} failed trials in a row (the last reason is in `engram memory episodic --run {run}`); start the same command again to retry"
            ),
        };
    }
    summary(&procedural?, &args.config, &report, args.json);
    Ok(ExitCode::SUCCESS)
}

/// Prints how each part fared, as a table or JSON.
fn summary(procedural: &ProceduralMemory, config: &LifeConfig, report: &LifeReport, as_json: bool) {
    let t = TimeSplit::of(&report.rows);
    if as_json {
        let list: Vec<_> = report
            .rows
            .iter()
            .map(|r| {
                json!({
                    "part": r.part, "run": r.run,
                    "transfer_from": r.from.as_ref().map(|f| &f.0),
                    "distance": r.from.as_ref().map(|f| f.1).filter(|d| d.is_finite()),
                    "final_scores": r.final_scores,
                    "final_mean": r.final_mean(),
                    "seconds": r.seconds,
                    "robot_seconds": r.timing.robot_us.iter().sum::<u64>() as f64 / 1e6,
                })
            })
            .collect();
        let time = json!({
            "trials": t.trials,
            "robot_s_median": t.robot_s_median,
            "model_ms_median": t.model_ms_median,
            "orchestration_us_median": t.orchestration_us_median,
            "durable_write_us_median": t.durable_write_us_median,
            "robot_seconds": t.robot_seconds,
            "robot_share_percent": t.robot_share_percent,
        });
        println!(
            "{}",
            json!({"runs": list, "seconds": report.seconds, "time": time})
        );
        return;
    }
    let mut table = Table::new(&[
        "part",
        "runs",
        "best final mean",
        "mean of runs",
        "transfer from (this life)",
    ]);
    let mut parts: Vec<&String> = Vec::new();
    for s in &config.steps {
        if !parts.contains(&&s.part) {
            parts.push(&s.part);
        }
    }
    let space = config.plan.space.digest();
    for name in parts {
        let entries: Vec<_> = procedural.ranked_in(name, space).collect();
        let mean = (!entries.is_empty())
            .then(|| entries.iter().map(|e| e.final_mean).sum::<f64>() / entries.len() as f64);
        let from: Vec<String> = report
            .rows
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
        table.row(vec![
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
    print!("{}", table.render());
    println!(
        "{} runs in {:.0} s this time; every trial is in the log (`engram memory episodic`).",
        report.rows.len(),
        report.seconds
    );
    if t.trials > 0 {
        println!(
            "time per trial: robot {} s, model {} ms, orchestration {} µs of which the durable write {} µs (medians); robot share of all run time {} %",
            num(t.robot_s_median, 3),
            num(t.model_ms_median, 2),
            num(t.orchestration_us_median, 0),
            num(t.durable_write_us_median, 0),
            num(t.robot_share_percent, 1),
        );
    }
}

/// The line printed when a run of a life ends.
pub fn describe_end(row: &engram_life::RunRow) -> String {
    format!(
        "run {} on {}: final mean {} % ± {}{}",
        row.run,
        row.part,
        num(Some(row.final_mean()), 1),
        num(sd(&row.final_scores), 1),
        row.from
            .as_ref()
            .map(|(f, _)| format!(" (transfer from {f})"))
            .unwrap_or_default()
    )
}

fn sd(v: &[f64]) -> Option<f64> {
    let n = v.len();
    if n < 2 {
        return None;
    }
    let m = v.iter().sum::<f64>() / n as f64;
    Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt())
}
