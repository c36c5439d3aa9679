//! `engram optimize`: one BO run against an external black box, every trial in the log.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::bail;
use clap::ValueEnum;
use engram_bo::run::{Ending, Limits, Stop};
use engram_bo::{engine_kernel, BoConfig};
use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, RunFinished, RunId, RunStarted,
};
use engram_life::system::LocalEvaluator;
use engram_life::{Actors, SystemConfig};
use engram_optimizer_actor::OptimizerSettings;
use engram_robot_actor::{split_command, Backend};
use engram_store::Store;
use serde_json::json;

use super::args::parse_budget;
use crate::progress;
use crate::table::{num, Table};

/// Arguments of `engram optimize`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Parameter space (TOML: `[[param]] name, low, high, unit`).
    #[arg(long, value_name = "SPACE.toml", required_unless_present = "resume")]
    space: Option<PathBuf>,
    /// Command of the black box, speaking JSON lines on stdin/stdout.
    #[arg(long, value_name = "CMD ARGS…")]
    evaluator: String,
    /// Budget split init,infill,final.
    #[arg(long, default_value = "18,50,12", value_parser = parse_budget)]
    budget: Budget,
    /// EQI quantile level β.
    #[arg(long, default_value_t = 0.7)]
    beta: f64,
    /// Acquisition function. Default: Engram's engine, a confidence bound (κ = 3) with
    /// the recommendation searched over the whole box (or a smooth model's, where better
    /// supported by the evaluations); `eqi` is the paper's criterion
    /// (README: "Optimiser" has the benchmark behind the choice).
    #[arg(long, value_enum)]
    infill: Option<InfillArg>,
    /// The paper's engine, for comparison: mlrMBO's EQI (τ for τ², nugget in s), a plain
    /// maximum-likelihood fit on every point at every proposal, CMA-ES from the best
    /// evaluated point. The default engine adds priors on the GP's hyper-parameters,
    /// screened starts for CMA-ES and warm-started refits (docs/optimiser.md).
    #[arg(long)]
    paper_compat: bool,
    /// Kernel of the surrogate. Default: `select` (chosen at each fit by posterior)
    /// under the confidence bound, Matérn 3/2, the paper's, under the other criteria.
    #[arg(long, value_enum, conflicts_with = "resume")]
    kernel: Option<KernelArg>,
    /// Seed of the run (default: drawn from the clock, recorded in the log).
    #[arg(long)]
    seed: Option<u64>,
    /// Name of the object the run tunes for.
    #[arg(long, default_value = "blackbox", value_name = "NAME")]
    object: String,
    /// Minimise the score instead of maximising it.
    #[arg(long)]
    minimize: bool,
    /// Print the result as one JSON line.
    #[arg(long)]
    json: bool,
    /// Continue an interrupted run.
    #[arg(long, value_name = "RUN", conflicts_with = "space")]
    resume: Option<RunId>,
    /// Proposals evaluated at once, each by its own evaluator process.
    #[arg(long, default_value_t = 1, value_name = "Q")]
    parallel: u32,
    /// Consecutive failed trials that stop the run (resumable).
    #[arg(long, default_value_t = 5)]
    max_failures: u32,
    /// Seconds to wait for the evaluator's answer to one trial.
    #[arg(long, default_value_t = 600.0, value_name = "SECS")]
    trial_timeout: f64,
}

/// The acquisition functions `--infill` offers.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InfillArg {
    /// Expected Quantile Improvement.
    Eqi,
    /// Expected Improvement.
    Ei,
    /// Confidence bound (κ = 3), kernel selected at each fit, recommendation over the
    /// whole box (a smooth model's where better supported): the default.
    Cb,
    /// Noisy Expected Improvement over the incumbent.
    Nei,
}

/// The surrogate kernels `--kernel` offers.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum KernelArg {
    /// Matérn 3/2.
    Matern32,
    /// Matérn 5/2.
    Matern52,
    /// Squared exponential.
    Gauss,
    /// Whichever of the three has the highest posterior, chosen at each fit from scratch.
    Select,
}

impl From<KernelArg> for KernelKind {
    fn from(k: KernelArg) -> Self {
        match k {
            KernelArg::Matern32 => KernelKind::Matern32,
            KernelArg::Matern52 => KernelKind::Matern52,
            KernelArg::Gauss => KernelKind::SquaredExponential,
            KernelArg::Select => KernelKind::Selected,
        }
    }
}

impl Args {
    /// The acquisition function asked for: `--infill`, in mlrMBO's form with
    /// `--paper-compat` (which only EQI has).
    fn infill_kind(&self) -> anyhow::Result<InfillKind> {
        Ok(match (self.infill, self.paper_compat) {
            (None | Some(InfillArg::Eqi), true) => InfillKind::EqiPaperCompat,
            (Some(_), true) => bail!("--paper-compat applies to --infill eqi only"),
            (None | Some(InfillArg::Cb), false) => InfillKind::ConfidenceBound,
            (Some(InfillArg::Eqi), false) => InfillKind::Eqi,
            (Some(InfillArg::Ei), false) => InfillKind::Ei,
            (Some(InfillArg::Nei), false) => InfillKind::NoisyEi,
        })
    }

    /// The kernel asked for, or the engine's own ([`engine_kernel`]; docs/optimiser.md
    /// has the benchmark behind it).
    fn kernel_kind(&self, infill: InfillKind) -> KernelKind {
        self.kernel
            .map_or_else(|| engine_kernel(infill), KernelKind::from)
    }
}

fn clock_seed() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// `engram optimize`: starts (or resumes) the run in the log in `data` and drives it to
/// its end or to a clean stop, through the actors: the optimizer actor publishes each
/// trial on the bus, an in-process evaluator hands it to one of `--parallel` robots,
/// each with its own child process.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let infill = args.infill_kind()?;
    let store = super::open(data)?;
    let argv = split_command(&args.evaluator)?;
    anyhow::ensure!(args.parallel >= 1, "--parallel must be at least 1");
    anyhow::ensure!(
        args.trial_timeout.is_finite()
            && args.trial_timeout > 0.0
            && args.trial_timeout <= engram_optimizer_actor::TRIAL_TIMEOUT_MAX.as_secs_f64(),
        "--trial-timeout must be a positive number of seconds, at most 2 592 000 (30 days)"
    );
    let (started, trials) = match args.resume {
        Some(run) => engram_life::load_run(&store, run, None)?,
        None => (start_run(&store, &args, infill)?, Vec::new()),
    };
    if args.resume.is_some() {
        eprintln!(
            "resuming run {} on {} at iteration {} of {}",
            started.run,
            started.object,
            trials.len(),
            started.budget.total()
        );
    }
    let timeout = Duration::from_secs_f64(args.trial_timeout);
    let system = actix_rt::System::new();
    let config = SystemConfig {
        store,
        similarity: None,
        evaluator: Some(LocalEvaluator {
            backend: Backend::External { argv, timeout },
            robots: started.parallel as usize,
            space: started.space.clone(),
        }),
        optimizer: OptimizerSettings {
            // The robot's own timeout answers first; this one catches a lost answer.
            trial_timeout: timeout + Duration::from_secs(5),
            limits: Limits {
                failures_in_a_row_max: args.max_failures,
            },
            stop: progress::stop_flag(),
        },
        optimizers: 1,
    };
    let actors = system.block_on(async { Actors::start(config) })?;
    let bar = progress::run_bar(&started, trials.len() as u32);
    let shown = bar.clone();
    let span = tracing::info_span!("run", run = started.run, object = started.object.as_str());
    let report = system.block_on(engram_life::drive(
        actors.optimizer(),
        started.clone(),
        trials,
        1, // the external protocol has no attempts to ask for
        span,
        Box::new(move |status| progress::show(&shown, status)),
    ));
    bar.finish_and_clear();
    system.block_on(actors.stop());
    match report?.ending {
        Ending::Finished(finished) => {
            print_finished(&started, &finished, args.json);
            Ok(ExitCode::SUCCESS)
        }
        Ending::Stopped(stop) => {
            if args.json {
                println!(
                    "{}",
                    json!({"run": started.run, "status": "stopped", "reason": stop.to_string()})
                );
            }
            eprintln!(
                "run {} stopped ({stop}); the log is consistent. Continue with:\n  engram optimize --resume {} --evaluator {:?}",
                started.run, started.run, args.evaluator
            );
            Ok(ExitCode::from(match stop {
                Stop::Interrupted => 130,
                Stop::TooManyFailures(_) => 1,
            }))
        }
    }
}

/// Records the start of a new run of `infill`, after validating its whole configuration.
fn start_run(store: &Store, args: &Args, infill: InfillKind) -> anyhow::Result<RunStarted> {
    let Some(path) = &args.space else {
        bail!("--space SPACE.toml is required to start a run (or give --resume RUN)");
    };
    let space = crate::space_file::read(path)?;
    let bus_max = engram_bus::payload::MAX_PARAMS;
    anyhow::ensure!(
        space.dim() <= bus_max,
        "{} has {} parameters; a trial on the bus carries at most {bus_max}",
        path.display(),
        space.dim()
    );
    let seed = args.seed.unwrap_or_else(clock_seed);
    let kernel = args.kernel_kind(infill);
    let direction = if args.minimize {
        Direction::Minimize
    } else {
        Direction::Maximize
    };
    // Validate the whole configuration before anything is recorded.
    let config = BoConfig::builder(space.dim())
        .budget(args.budget)
        .beta(args.beta)
        .infill(infill)
        .kernel(kernel)
        .direction(direction)
        .parallel(args.parallel)
        .seed(seed)
        .build()?;
    let run = store.with_memories(|m| m.episodic().next_run_id())?;
    let started = RunStarted {
        run,
        object: args.object.clone(),
        space,
        budget: args.budget,
        seed,
        beta: args.beta,
        infill,
        kernel,
        direction,
        parallel: args.parallel,
        transferred: Vec::new(),
        arm: String::new(),
        heap_seed: RunStarted::default_heap_seed(seed),
        prior: None,
        transferred_first: false,
        engine: Some(Box::new(config.engine())),
    };
    store.append(&Event::RunStarted(started.clone()))?;
    eprintln!("run {run} on {} started (seed {seed})", started.object);
    Ok(started)
}

fn print_finished(started: &RunStarted, finished: &RunFinished, as_json: bool) {
    if as_json {
        println!(
            "{}",
            json!({
                "run": started.run,
                "object": started.object,
                "best_params": finished.best_params,
                "best_unit_params": finished.best_unit_params,
                "predicted": finished.predicted,
                "final_scores": finished.final_scores,
                "final_mean": finished.final_mean(),
                "final_sd": finished.final_sd(),
            })
        );
    } else {
        println!(
            "run {} on {} finished: final mean {} ± {} over {} evaluations (predicted {})",
            started.run,
            started.object,
            num(finished.final_mean(), 3),
            num(finished.final_sd(), 3),
            finished.final_scores.len(),
            num(finished.predicted, 3)
        );
        let mut table = Table::new(&["parameter", "value", "unit", "low", "high"]);
        for (p, v) in started.space.params.iter().zip(&finished.best_params) {
            table.row(vec![
                p.name.clone(),
                format!("{v:.6}"),
                p.unit.clone(),
                p.low.to_string(),
                p.high.to_string(),
            ]);
        }
        print!("{}", table.render());
    }
}
