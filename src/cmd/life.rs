//! `engram life`: the lifelong loop on the simulated cell — arguments in, the
//! `engram-life` library does the living, a progress display and a summary out.

use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use clap::ValueEnum;
use engram_events::{Budget, InfillKind};
use engram_life::system::LocalEvaluator;
use engram_life::{Actors, Arm, LifeConfig, LifeReport, RunPlan, Step, SystemConfig, TimeSplit};
use engram_optimizer_actor::OptimizerSettings;
use engram_robot_actor::Backend;
use engram_sim::eval::SimConfig;
use engram_similarity::compare::Comparer;
use engram_similarity_actor::{CloudLimits, Listen};
use engram_store::{ProceduralMemory, Store};
use serde_json::json;

use super::args::{parse_budget, CompareArgs};
use super::similarity::part_cloud;
use crate::progress;
use crate::table::{num, Table};

/// Arguments of `engram life`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Parts in order (default: hex-nut, l-bracket, peg, peg-xl, bracket, bracket-vhacd).
    #[arg(long, value_delimiter = ',', value_name = "A,B,…")]
    parts: Option<Vec<String>>,
    /// Runs per part.
    #[arg(long, default_value_t = 1)]
    runs: u32,
    /// How a new part learns from the most similar known part (default: Engram's,
    /// `prior`, ahead of the paper's `nearest` in the paired experiment; in whole lives of
    /// one run per part, no significant difference from it: README "Results").
    #[arg(long, value_enum, default_value_t = TransferArg::Prior)]
    transfer: TransferArg,
    /// Parameter sets transferred.
    #[arg(long, default_value_t = 3)]
    transfer_count: usize,
    /// Budget split init,infill,final.
    #[arg(long, value_parser = parse_budget)]
    budget: Option<Budget>,
    /// Grasp attempts per evaluation.
    #[arg(long)]
    attempts: Option<usize>,
    /// A short demo: 3 parts, budget 8,6,3, 6 attempts per evaluation.
    #[arg(long)]
    quick: bool,
    /// Seed of the whole life.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    compare: CompareArgs,
    /// Engine of every run (default: `cb`, `engram optimize`'s; `eqi` is the paper's, with
    /// which the paper-engine transfer experiment in the README was measured).
    #[arg(long, value_enum, default_value_t = InfillArg::Cb)]
    infill: InfillArg,
    /// Where trials are evaluated: an evaluator in this process, or one started
    /// elsewhere with `engram actor evaluator` (found through the bus).
    #[arg(long, value_enum, default_value_t = EvaluatorArg::Local)]
    evaluator: EvaluatorArg,
    /// How long to wait for an evaluator's answer before the trial counts as failed.
    #[arg(long, default_value = "10m", value_parser = humantime::parse_duration)]
    trial_timeout: Duration,
    /// Also register clouds that a vision process publishes on `engram/vision/cloud`.
    #[arg(long)]
    vision: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Runs of one part driven at once (each exactly as it would be alone).
    #[arg(long, default_value_t = 1, value_name = "N")]
    jobs: usize,
    /// Take part in the fleet this data directory joined (`engram fleet join`): publish
    /// every record, learn from the other cells' (their parts and runs are known here).
    #[arg(long)]
    fleet: bool,
}

/// Whether a new part starts from a similar part's parameters.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum TransferArg {
    /// The paper's: the most similar part's best sets as the last of the initial design.
    Nearest,
    /// Cold start.
    Off,
    /// Beyond the paper: the most similar part's sets tried first, and its runs' trials
    /// as the prior mean of the model (weighted by similarity and by the new part's own
    /// trials).
    Prior,
}

/// Infill criteria of `life`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InfillArg {
    /// Expected quantile improvement (β = 0.7), as the paper.
    Eqi,
    /// Expected improvement.
    Ei,
    /// Engram's engine (`engram optimize`'s default): a confidence bound, κ = 3, the
    /// recommendation searched over the whole box (a smooth model's where better
    /// supported).
    Cb,
}

impl From<InfillArg> for InfillKind {
    fn from(i: InfillArg) -> Self {
        match i {
            InfillArg::Eqi => InfillKind::Eqi,
            InfillArg::Ei => InfillKind::Ei,
            InfillArg::Cb => InfillKind::ConfidenceBound,
        }
    }
}

/// Where trials are evaluated.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum EvaluatorArg {
    /// In this process.
    Local,
    /// By an `engram actor evaluator` running elsewhere.
    Remote,
    /// By the fleet's evaluators (`engram actor evaluator --fleet` on any host):
    /// needs `--fleet`.
    Fleet,
}

/// What a life does when `--parts`, `--budget` and `--attempts` are not given.
#[derive(Debug, Clone, Copy)]
struct Defaults {
    /// Parts in order.
    parts: &'static [&'static str],
    /// Budget of every run.
    budget: Budget,
    /// Grasp attempts per evaluation.
    attempts: usize,
}

/// A whole life: the paper's parts and budget, 15 grasps per evaluation.
const FULL: Defaults = Defaults {
    parts: &engram_life::DEFAULT_PARTS,
    budget: Budget::PAPER,
    attempts: 15,
};

/// `--quick`: a short demo of 3 parts, budget 8,6,3, 6 grasps per evaluation (the
/// `--quick` help text says so too).
const QUICK: Defaults = Defaults {
    parts: &["peg", "hex-nut", "peg-xl"],
    budget: Budget {
        init: 8,
        infill: 6,
        final_evals: 3,
    },
    attempts: 6,
};

/// A life ready to run, built from the arguments of `life` or `experiment`.
pub struct Setup {
    /// The life.
    pub config: LifeConfig,
    /// How parts are compared.
    pub comparer: Comparer,
    /// Print the summary as JSON.
    pub json: bool,
    /// Run an evaluator (and the simulated robot) in this process; otherwise one must
    /// be running elsewhere (`engram actor evaluator`).
    pub local_evaluator: bool,
    /// With a local evaluator: its robots send every trial to the fleet's evaluators.
    pub farm: Option<Arc<engram_fleet::trials::FarmClient>>,
    /// Register clouds published on `engram/vision/cloud` while the life runs.
    pub listen_vision: bool,
    /// How long to wait for an evaluator's answer.
    pub trial_timeout: Duration,
    /// Runs driven at once.
    pub jobs: usize,
}

/// `engram life`: builds the life asked for and lives it on the log in `data`.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let defaults = if args.quick { QUICK } else { FULL };
    anyhow::ensure!((1..=64).contains(&args.jobs), "--jobs must be 1 to 64");
    let max = engram_optimizer_actor::TRIAL_TIMEOUT_MAX;
    anyhow::ensure!(
        !args.trial_timeout.is_zero() && args.trial_timeout <= max,
        "--trial-timeout must be more than 0 and at most {}",
        humantime::format_duration(max)
    );
    let arm = Arm {
        name: String::new(),
        source: engram_life::SourceChoice::Nearest,
        transfer_count: match args.transfer {
            TransferArg::Nearest | TransferArg::Prior => args.transfer_count,
            TransferArg::Off => 0,
        },
        infill: args.infill.into(),
        prior: matches!(args.transfer, TransferArg::Prior),
        transferred_first: matches!(args.transfer, TransferArg::Prior),
        from_arm: None,
    };
    let parts = args
        .parts
        .unwrap_or_else(|| defaults.parts.iter().map(|p| p.to_string()).collect());
    let steps = parts
        .into_iter()
        .map(|part| Step {
            part,
            runs: args.runs,
            arm: arm.clone(),
        })
        .collect();
    let budget = args.budget.unwrap_or(defaults.budget);
    let farm = match args.evaluator {
        EvaluatorArg::Fleet => {
            anyhow::ensure!(
                args.fleet,
                "--evaluator fleet takes part in the fleet: add --fleet"
            );
            let config = super::fleet::joined(data)?;
            // Three tries within the trial timeout: a vanished evaluator's trial goes
            // to another in time.
            let client = engram_fleet::trials::FarmClient::connect(
                &config,
                "sim",
                args.trial_timeout / 3,
                3,
            )?;
            Some(Arc::new(client))
        }
        _ => None,
    };
    let setup = Setup {
        config: LifeConfig {
            steps,
            by_arm: false,
            plan: RunPlan::paper(engram_life::grasp_space(), budget, args.seed),
            attempts: args.attempts.unwrap_or(defaults.attempts) as u32,
        },
        comparer: args.compare.comparer(data)?,
        json: args.json,
        local_evaluator: !matches!(args.evaluator, EvaluatorArg::Remote),
        farm,
        listen_vision: args.vision,
        trial_timeout: args.trial_timeout,
        jobs: args.jobs,
    };
    let store = super::open(data)?;
    let replicator = match args.fleet {
        true => Some(super::fleet::start_for(data, &store)?),
        false => None,
    };
    if let Some(r) = &replicator {
        // Learn what the fleet knows before the first step plans its sources.
        if !r.wait_in_sync(&store, Duration::from_secs(10)) {
            tracing::warn!("fleet: not in sync after 10 s; the life starts with what it has");
        }
    }
    let code = live(store.clone(), setup);
    if let Some(replicator) = replicator {
        // Publish what the life recorded before leaving, if the servers are there.
        let in_sync = replicator.wait_in_sync(&store, Duration::from_secs(10));
        match replicator.stop() {
            Ok(stats) => eprintln!(
                "fleet: published {}, received {}{}",
                stats.published,
                stats.received,
                if in_sync {
                    ""
                } else {
                    " (not in sync: `engram fleet sync` later)"
                }
            ),
            // The life's own outcome stands; the fleet's failure is reported beside it.
            Err(e) => eprintln!("fleet: replication stopped: {e}"),
        }
    }
    code
}

/// The catalogue cloud of a part of the simulated cell, if it has one.
pub fn catalogue_cloud(name: &str) -> Option<Vec<[f32; 3]>> {
    engram_sim::parts::part(name).map(part_cloud)
}

/// Runs the life to its end (or to a clean stop on Ctrl-C).
pub fn live(store: Store, args: Setup) -> anyhow::Result<ExitCode> {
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
            backend: match args.farm.clone() {
                None => Backend::Sim(SimConfig::default()),
                Some(farm) => Backend::Function(Arc::new(move |g: &engram_robot_actor::Grasp| {
                    farm.evaluate(engram_fleet::trials::TrialJob {
                        cell: String::new(),
                        object: g.object.clone(),
                        run: g.run,
                        iteration: g.trial,
                        unit_params: g.unit_params.clone(),
                        attempts: g.attempts,
                        seed: g.seed,
                    })
                })),
            },
            robots: args.jobs.max(1) * args.config.plan.parallel as usize,
            space: args.config.plan.space.clone(),
        }),
        optimizer: OptimizerSettings {
            trial_timeout: args.trial_timeout,
            limits: Default::default(),
            stop: progress::stop_flag(),
        },
        optimizers: args.jobs.max(1),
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
    system.block_on(actors.stop());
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
        // This cell's runs (a fleet's other cells report their own).
        let entries: Vec<_> = procedural
            .ranked_in(name, space)
            .filter(|e| e.cell.is_none())
            .collect();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The help text of the argument `id` of `engram life`.
    fn help(id: &str) -> String {
        let command = <Args as clap::Args>::augment_args(clap::Command::new("life"));
        let text = command
            .get_arguments()
            .find(|a| a.get_id() == id)
            .and_then(|a| a.get_help())
            .map(ToString::to_string);
        text.unwrap_or_default()
    }

    #[test]
    fn the_help_texts_tell_the_defaults() {
        assert!(help("parts").contains(&FULL.parts.join(", ")));
        let b = QUICK.budget;
        assert!(help("quick").contains(&format!(
            "{} parts, budget {},{},{}, {} attempts",
            QUICK.parts.len(),
            b.init,
            b.infill,
            b.final_evals,
            QUICK.attempts
        )));
    }
}
