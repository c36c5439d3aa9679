//! `engram`: the command line of Engram. The only place that reads arguments, files named
//! by the user and the environment; everything else lives in the library crates.

mod cmd;
mod model;
mod progress;
mod space_file;
mod table;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

/// Lifelong Bayesian optimisation of a robot's grasping pipeline, with memory.
#[derive(Debug, Parser)]
#[command(name = "engram", version, about, long_about = None)]
struct Cli {
    /// Data directory holding the event log and the memories.
    #[arg(
        long,
        global = true,
        default_value = "./engram-data",
        value_name = "DIR"
    )]
    data: PathBuf,

    /// Bus domain: processes see each other on the bus only within one domain.
    #[arg(
        long,
        global = true,
        env = "ENGRAM_BUS_DOMAIN",
        default_value = "engram",
        value_name = "NAME"
    )]
    bus_domain: String,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show one of the robot's memories, projected from the log.
    Memory {
        /// Which memory.
        kind: MemoryKind,
        /// Only this object.
        #[arg(long, value_name = "NAME")]
        object: Option<String>,
        /// Episodic: list the trials of this run instead of one line per run.
        #[arg(long, value_name = "RUN")]
        run: Option<u64>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print the events of the log in order.
    Replay {
        /// First seq to print.
        #[arg(long, default_value_t = 0, value_name = "SEQ")]
        from: u64,
        /// Stop before this seq.
        #[arg(long, value_name = "SEQ")]
        until: Option<u64>,
        /// One JSON object per line, in the export format.
        #[arg(long)]
        json: bool,
    },
    /// Check every record of the log: checksums, sequence, decoding.
    Verify {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write the log as JSON lines (see README, "Export format").
    Export {
        /// Output file.
        #[arg(long, value_name = "FILE.jsonl")]
        out: PathBuf,
        /// First seq to export.
        #[arg(long, default_value_t = 0, value_name = "SEQ")]
        from: u64,
        /// Stop before this seq.
        #[arg(long, value_name = "SEQ")]
        until: Option<u64>,
    },
    /// Append the events of a JSON-lines export to the log (all or nothing).
    Import {
        /// Input file.
        file: PathBuf,
    },
    /// The lifelong loop: part after part on the simulated cell, with transfer.
    Life {
        /// Parts in order (default: hex-nut, l-bracket, peg, peg-xl, bracket, bracket-vhacd).
        #[arg(long, value_delimiter = ',', value_name = "A,B,…")]
        parts: Option<Vec<String>>,
        /// Runs per part.
        #[arg(long, default_value_t = 1)]
        runs: u32,
        /// Transfer from the most similar known part, or not.
        #[arg(long, value_enum, default_value_t = TransferArg::Nearest)]
        transfer: TransferArg,
        /// Parameter sets transferred.
        #[arg(long, default_value_t = 3)]
        transfer_count: usize,
        /// Budget split init,infill,final.
        #[arg(long, value_parser = parse_budget)]
        budget: Option<engram_events::Budget>,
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
        /// Infill criterion of every run.
        #[arg(long, value_enum, default_value_t = LifeInfillArg::Eqi)]
        infill: LifeInfillArg,
        /// Where trials are evaluated: an evaluator in this process, or one started
        /// elsewhere with `engram actor evaluator` (found through the bus).
        #[arg(long, value_enum, default_value_t = EvaluatorArg::Local)]
        evaluator: EvaluatorArg,
        /// How long to wait for an evaluator's answer before the trial counts as failed.
        #[arg(long, default_value = "10m", value_parser = humantime::parse_duration)]
        trial_timeout: std::time::Duration,
        /// Also register clouds that a vision process publishes on `engram/vision/cloud`.
        #[arg(long)]
        vision: bool,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The paper's experiments on the simulated cell (each resumable, like `life`).
    Experiment {
        /// Which experiment.
        which: ExperimentArg,
        /// Minutes-long versions: fewer runs, budget 6,4,2, 4 grasps per evaluation.
        #[arg(long)]
        quick: bool,
        /// Runs per part and arm (default: 3, or 1 with --quick).
        #[arg(long)]
        runs: Option<u32>,
        /// Seed of the experiment.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where experiment 3 writes its table (markdown).
        #[arg(long, value_name = "DIR", default_value = "report")]
        out: PathBuf,
    },
    /// The paper's figures and tables from the log: PNG and SVG figures, markdown tables.
    Report {
        /// Output directory.
        #[arg(long, value_name = "DIR", default_value = "report")]
        out: PathBuf,
    },
    /// Run one actor in its own process; the others find it through the bus.
    #[command(subcommand)]
    Actor(ActorCommand),
    /// Talk to the vision side of the bus.
    #[command(subcommand)]
    Vision(VisionCommand),
    /// Tune any black box: one Bayesian-optimisation run, every trial in the log.
    Optimize(OptimizeCli),
    /// The simulated bin-picking cell.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Visual similarity: PointNet embeddings, nearest known part.
    #[command(subcommand)]
    Similarity(SimilarityCommand),
    /// Write a small synthetic session into the log and read its memories back.
    Demo {
        /// Runs per object.
        #[arg(long, default_value_t = 2)]
        runs: u32,
        /// Seed of the whole session.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// Which part a `sim` command uses.
#[derive(Debug, clap::Args)]
struct PartArgs {
    /// A part of the built-in catalogue (see `engram sim parts`).
    #[arg(long, value_name = "NAME", required_unless_present = "mesh")]
    part: Option<String>,
    /// Your own part, as an OBJ or STL mesh (decomposed by V-HACD).
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// Scale from the mesh file's units to metres (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

#[derive(Debug, Subcommand)]
enum SimCommand {
    /// List the built-in parts.
    Parts {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// List the grasp pipeline's 9 parameters (`--toml`: as a space file for `optimize`).
    Params {
        /// Print a space file.
        #[arg(long)]
        toml: bool,
    },
    /// Score one parameter set: K grasp attempts on a fresh heap.
    Eval {
        #[command(flatten)]
        part: PartArgs,
        /// v1,…,v9 in physical units (or in [0, 1] with --unit).
        #[arg(long, value_name = "V1,…,V9", allow_hyphen_values = true)]
        params: String,
        /// The values are in [0, 1].
        #[arg(long)]
        unit: bool,
        /// Grasp attempts.
        #[arg(long, default_value_t = 15)]
        attempts: usize,
        /// Seed of the heap and the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON line.
        #[arg(long)]
        json: bool,
    },
    /// Write a part's point cloud as a PLY file (for `similarity add`, the vision bus).
    Cloud {
        #[command(flatten)]
        part: PartArgs,
        /// Output file.
        #[arg(long, value_name = "FILE.ply")]
        out: PathBuf,
        /// Points sampled on the surface.
        #[arg(long, default_value_t = 2048)]
        points: usize,
        /// Only what a top-down camera sees of the part in a random pose.
        #[arg(long)]
        partial: bool,
        /// Seed of the sampling (and the pose).
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Draw the heap and the depth image with the chosen grasp to a PNG.
    Render {
        #[command(flatten)]
        part: PartArgs,
        /// Output file.
        #[arg(long, value_name = "FILE.png")]
        out: PathBuf,
        /// Parameters (physical) of the grasp to draw; default: the middle of every range.
        #[arg(long, value_name = "V1,…,V9", allow_hyphen_values = true)]
        params: Option<String>,
        /// The values are in [0, 1].
        #[arg(long)]
        unit: bool,
        /// Seed of the heap.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Serve the cell as a black box on stdin/stdout (JSON lines) for `engram optimize`.
    Evaluator {
        #[command(flatten)]
        part: PartArgs,
        /// Grasp attempts per evaluation.
        #[arg(long, default_value_t = 15)]
        attempts: usize,
        /// Base seed; trial N gets its own heap.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// The actors that can run alone.
#[derive(Debug, Subcommand)]
enum ActorCommand {
    /// The evaluator and its robot: answers `engram/trial/request` on the bus.
    Evaluator {
        /// Use an external black box (JSON lines, as for `engram optimize`) as the robot
        /// instead of the simulated cell.
        #[arg(long, value_name = "COMMAND")]
        external: Option<String>,
        /// Time limit of one external evaluation.
        #[arg(long, default_value = "10m", value_parser = humantime::parse_duration)]
        trial_timeout: std::time::Duration,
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

/// Vision commands.
#[derive(Debug, Subcommand)]
enum VisionCommand {
    /// Publish a cloud on `engram/vision/cloud` and print the similarity actor's answer.
    Send {
        /// The object's name.
        #[arg(long)]
        name: String,
        /// The cloud (PLY, XYZ or CSV).
        #[arg(long, value_name = "FILE")]
        cloud: PathBuf,
        /// How long to wait for the answer.
        #[arg(long, default_value = "20s", value_parser = humantime::parse_duration)]
        timeout: std::time::Duration,
        /// Print the answer as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// The experiments of the paper (and one beyond it).
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ExperimentArg {
    /// Experiment 1: cold start on A, B, C1, C2, D, D′ (hex-nut, l-bracket, peg, peg-xl,
    /// bracket, bracket-vhacd).
    Cold,
    /// Experiment 2: A, B, C1, D again, each with transfer from its most similar part
    /// (runs experiment 1 first if needed).
    Transfer,
    /// Experiment 3: the expert's generic parameters against the optimised ones.
    Expert,
    /// EQI against EI, and transferring 0/1/3/5 sets, on C1 from C2.
    Ablation,
}

/// Where trials are evaluated.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum EvaluatorArg {
    /// In this process.
    Local,
    /// By an `engram actor evaluator` running elsewhere.
    Remote,
}

/// Infill criteria of `life`.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum LifeInfillArg {
    /// Expected quantile improvement (β = 0.7), as the paper.
    Eqi,
    /// Expected improvement.
    Ei,
}

/// Whether a new part starts from a similar part's parameters.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum TransferArg {
    /// Transfer from the most similar known part.
    Nearest,
    /// Cold start.
    Off,
}

/// How clouds are compared.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// PointNet global features, L2.
    Pointnet,
    /// Chamfer distance.
    Chamfer,
    /// D2 shape distribution, L1.
    D2,
}

#[derive(Debug, clap::Args)]
struct CompareArgs {
    /// Comparison method.
    #[arg(long, value_enum, default_value_t = MethodArg::Pointnet)]
    method: MethodArg,
    /// PointNet weights (default: $ENGRAM_MODEL, then pointnet.safetensors next to the
    /// executable, then DATA/models/pointnet.safetensors, then the model built into
    /// this binary).
    #[arg(long, value_name = "FILE.safetensors")]
    model: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum SimilarityCommand {
    /// Pre-train PointNet on the procedural dataset plus the catalogue parts.
    Train {
        /// Output weights (a .json with the run's facts is written beside it).
        #[arg(long, default_value = "models/pointnet.safetensors")]
        out: PathBuf,
        /// Wall-clock limit in minutes.
        #[arg(long, default_value_t = 15.0)]
        minutes: f64,
        /// Step limit.
        #[arg(long, default_value_t = 100_000)]
        steps: usize,
        /// Points per training cloud.
        #[arg(long, default_value_t = 256)]
        points: usize,
        /// Clouds per step.
        #[arg(long, default_value_t = 16)]
        batch: usize,
        /// Seed of the data.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Share of training clouds shown as partial top-down camera views.
        #[arg(long, default_value_t = 0.5)]
        partial: f64,
    },
    /// Re-train the head on the catalogue parts with the early layers frozen.
    Finetune {
        /// Pre-trained weights.
        #[arg(long, value_name = "FILE.safetensors")]
        model: Option<PathBuf>,
        /// Output weights.
        #[arg(long, default_value = "models/pointnet-finetuned.safetensors")]
        out: PathBuf,
        /// Wall-clock limit in minutes.
        #[arg(long, default_value_t = 3.0)]
        minutes: f64,
        /// Step limit.
        #[arg(long, default_value_t = 100_000)]
        steps: usize,
        /// Seed of the data.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Register a part seen as a point cloud (PLY, XYZ, CSV): an event in the log.
    Add {
        /// Its name.
        #[arg(long)]
        name: String,
        /// The cloud file.
        #[arg(long, value_name = "FILE")]
        cloud: PathBuf,
        #[command(flatten)]
        compare: CompareArgs,
    },
    /// The known parts nearest to a part or a cloud.
    Query {
        /// A known part.
        #[arg(long, conflicts_with = "cloud", required_unless_present = "cloud")]
        part: Option<String>,
        /// A cloud file.
        #[arg(long, value_name = "FILE")]
        cloud: Option<PathBuf>,
        /// How many to list.
        #[arg(long, default_value_t = 5)]
        top: usize,
        #[command(flatten)]
        compare: CompareArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The distance table over all known parts.
    Matrix {
        #[command(flatten)]
        compare: CompareArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Arguments of `engram optimize`.
#[derive(Debug, clap::Args)]
struct OptimizeCli {
    /// Parameter space (TOML: `[[param]] name, low, high, unit`).
    #[arg(long, value_name = "SPACE.toml", required_unless_present = "resume")]
    space: Option<PathBuf>,
    /// Command of the black box, speaking JSON lines on stdin/stdout.
    #[arg(long, value_name = "CMD ARGS…")]
    evaluator: String,
    /// Budget split init,infill,final.
    #[arg(long, default_value = "18,50,12", value_parser = parse_budget)]
    budget: engram_events::Budget,
    /// EQI quantile level β.
    #[arg(long, default_value_t = 0.7)]
    beta: f64,
    /// Acquisition function.
    #[arg(long, value_enum, default_value_t = InfillArg::Eqi)]
    infill: InfillArg,
    /// EQI as mlrMBO computes it (τ for τ², nugget in s), for comparison with the paper.
    #[arg(long)]
    paper_compat: bool,
    /// Kernel of the surrogate.
    #[arg(long, value_enum, default_value_t = KernelArg::Matern32)]
    kernel: KernelArg,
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
    resume: Option<u64>,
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

#[derive(Debug, Clone, Copy, ValueEnum)]
enum InfillArg {
    /// Expected Quantile Improvement.
    Eqi,
    /// Expected Improvement.
    Ei,
    /// Confidence bound.
    Cb,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum KernelArg {
    /// Matérn 3/2.
    Matern32,
    /// Matérn 5/2.
    Matern52,
    /// Squared exponential.
    Gauss,
}

fn method_of(m: MethodArg) -> cmd::similarity::Method {
    match m {
        MethodArg::Pointnet => cmd::similarity::Method::PointNet,
        MethodArg::Chamfer => cmd::similarity::Method::Chamfer,
        MethodArg::D2 => cmd::similarity::Method::D2,
    }
}

fn parse_budget(s: &str) -> Result<engram_events::Budget, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [init, infill, final_evals] = parts.as_slice() else {
        return Err(format!(
            "expected init,infill,final (e.g. 18,50,12), got {s:?}"
        ));
    };
    let n = |v: &str| v.parse::<u32>().map_err(|e| format!("{v:?}: {e}"));
    Ok(engram_events::Budget {
        init: n(init)?,
        infill: n(infill)?,
        final_evals: n(final_evals)?,
    })
}

/// The three memories.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum MemoryKind {
    /// Every trial, by object and run.
    Episodic,
    /// The best parameters of every finished run, ranked per object.
    Procedural,
    /// Objects, their point clouds and embeddings.
    Semantic,
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let data = cli.data;
    engram_bus::domain::use_domain(&cli.bus_domain)?;
    match cli.command {
        Command::Memory {
            kind,
            object,
            run,
            json,
        } => {
            let store = cmd::open(&data)?;
            let object = object.as_deref();
            match kind {
                MemoryKind::Episodic => cmd::memory::episodic(&store, object, run, json),
                MemoryKind::Procedural => cmd::memory::procedural(&store, object, json),
                MemoryKind::Semantic => cmd::memory::semantic(&store, object, json),
            }?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Replay { from, until, json } => {
            cmd::log::replay(&cmd::open(&data)?, from..until.unwrap_or(u64::MAX), json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Verify { json } => cmd::log::verify(&data, json),
        Command::Export { out, from, until } => {
            cmd::log::export(&cmd::open(&data)?, &out, from..until.unwrap_or(u64::MAX))?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Import { file } => {
            cmd::log::import(&cmd::open(&data)?, &file)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Optimize(o) => {
            let infill = match (o.infill, o.paper_compat) {
                (InfillArg::Eqi, false) => engram_events::InfillKind::Eqi,
                (InfillArg::Eqi, true) => engram_events::InfillKind::EqiPaperCompat,
                (_, true) => anyhow::bail!("--paper-compat applies to --infill eqi only"),
                (InfillArg::Ei, false) => engram_events::InfillKind::Ei,
                (InfillArg::Cb, false) => engram_events::InfillKind::ConfidenceBound,
            };
            let kernel = match o.kernel {
                KernelArg::Matern32 => engram_events::KernelKind::Matern32,
                KernelArg::Matern52 => engram_events::KernelKind::Matern52,
                KernelArg::Gauss => engram_events::KernelKind::SquaredExponential,
            };
            let args = cmd::optimize::OptimizeArgs {
                space: o.space,
                evaluator: o.evaluator,
                budget: o.budget,
                beta: o.beta,
                infill,
                kernel,
                seed: o.seed,
                object: o.object,
                minimize: o.minimize,
                json: o.json,
                resume: o.resume,
                parallel: o.parallel,
                max_failures: o.max_failures,
                trial_timeout_s: o.trial_timeout,
            };
            cmd::optimize::run(cmd::open(&data)?, &args)
        }
        Command::Sim(sim) => {
            let choice = |p: PartArgs| cmd::sim::PartChoice {
                name: p.part,
                mesh: p.mesh,
                scale: p.scale,
            };
            match sim {
                SimCommand::Parts { json } => cmd::sim::list_parts(json),
                SimCommand::Params { toml } => cmd::sim::list_params(toml),
                SimCommand::Eval {
                    part,
                    params,
                    unit,
                    attempts,
                    seed,
                    json,
                } => {
                    let params = cmd::sim::parse_params(&params, unit)?;
                    cmd::sim::eval(&choice(part), &params, attempts, seed, json)?;
                }
                SimCommand::Render {
                    part,
                    out,
                    params,
                    unit,
                    seed,
                } => {
                    let params = match params {
                        Some(p) => cmd::sim::parse_params(&p, unit)?,
                        None => engram_sim::pipeline::GraspParams::from_unit(&[0.5; 9])?,
                    };
                    cmd::sim::render(&choice(part), &params, seed, &out)?;
                }
                SimCommand::Cloud {
                    part,
                    out,
                    points,
                    partial,
                    seed,
                } => {
                    cmd::sim::cloud(&choice(part), points, partial, seed, &out)?;
                }
                SimCommand::Evaluator {
                    part,
                    attempts,
                    seed,
                } => {
                    cmd::sim::evaluator(&choice(part), attempts, seed)?;
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Life {
            parts,
            runs,
            transfer,
            transfer_count,
            budget,
            attempts,
            quick,
            seed,
            compare,
            infill,
            evaluator,
            trial_timeout,
            vision,
            json,
        } => {
            let default_parts: Vec<String> = if quick {
                vec!["peg".into(), "hex-nut".into(), "peg-xl".into()]
            } else {
                engram_life::DEFAULT_PARTS
                    .iter()
                    .map(|s| s.to_string())
                    .collect()
            };
            let infill = match infill {
                LifeInfillArg::Eqi => engram_events::InfillKind::Eqi,
                LifeInfillArg::Ei => engram_events::InfillKind::Ei,
            };
            let transfer_count = match transfer {
                TransferArg::Nearest => transfer_count,
                TransferArg::Off => 0,
            };
            let arm = engram_life::Arm {
                name: String::new(),
                transfer_count,
                infill,
            };
            let steps = parts
                .unwrap_or(default_parts)
                .into_iter()
                .map(|part| engram_life::Step {
                    part,
                    runs,
                    arm: arm.clone(),
                })
                .collect();
            let budget = budget.unwrap_or(if quick {
                engram_events::Budget {
                    init: 8,
                    infill: 6,
                    final_evals: 3,
                }
            } else {
                engram_events::Budget::PAPER
            });
            let source = model::find(compare.model.as_deref(), &data)?;
            let args = cmd::life::LifeArgs {
                config: engram_life::LifeConfig {
                    steps,
                    by_arm: false,
                    plan: engram_life::RunPlan::paper(engram_life::grasp_space(), budget, seed),
                    attempts: attempts.unwrap_or(if quick { 6 } else { 15 }) as u32,
                },
                comparer: model::comparer(method_of(compare.method), &source)?,
                json,
                local_evaluator: matches!(evaluator, EvaluatorArg::Local),
                listen_vision: vision,
                trial_timeout,
            };
            cmd::life::run(cmd::open(&data)?, args)
        }
        Command::Experiment {
            which,
            quick,
            runs,
            seed,
            out,
        } => {
            let which = match which {
                ExperimentArg::Cold => cmd::experiment::Which::Cold,
                ExperimentArg::Transfer => cmd::experiment::Which::Transfer,
                ExperimentArg::Expert => cmd::experiment::Which::Expert,
                ExperimentArg::Ablation => cmd::experiment::Which::Ablation,
            };
            let comparer = model::comparer(
                engram_similarity::compare::Method::PointNet,
                &model::find(None, &data)?,
            )?;
            cmd::experiment::run(cmd::open(&data)?, which, quick, runs, seed, &out, comparer)
        }
        Command::Report { out } => {
            cmd::report::run(&cmd::open(&data)?, &out)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Actor(ActorCommand::Evaluator {
            external,
            trial_timeout,
        }) => {
            let backend = match external {
                Some(command) => engram_robot_actor::Backend::External {
                    argv: engram_robot_actor::split_command(&command)?,
                    timeout: trial_timeout,
                },
                None => engram_robot_actor::Backend::Sim(engram_sim::eval::SimConfig::default()),
            };
            cmd::actor::evaluator(backend)
        }
        Command::Actor(ActorCommand::Similarity {
            compare,
            max_points,
        }) => {
            let source = model::find(compare.model.as_deref(), &data)?;
            let comparer = model::comparer(method_of(compare.method), &source)?;
            cmd::actor::similarity(cmd::open(&data)?, comparer, max_points)
        }
        Command::Vision(VisionCommand::Send {
            name,
            cloud,
            timeout,
            json,
        }) => cmd::actor::send_cloud(&name, &cloud, timeout, json),
        Command::Similarity(command) => {
            let comparer = |c: &CompareArgs| {
                model::comparer(
                    method_of(c.method),
                    &model::find(c.model.as_deref(), &data)?,
                )
            };
            match command {
                SimilarityCommand::Train {
                    out,
                    minutes,
                    steps,
                    points,
                    batch,
                    seed,
                    partial,
                } => {
                    let line = std::env::args().collect::<Vec<_>>().join(" ");
                    let args = cmd::similarity::TrainArgs {
                        out,
                        minutes,
                        steps,
                        points,
                        batch,
                        seed,
                        partial,
                    };
                    cmd::similarity::train(&args, &line)?;
                }
                SimilarityCommand::Finetune {
                    model,
                    out,
                    minutes,
                    steps,
                    seed,
                } => {
                    let source = model::find(model.as_deref(), &data)?;
                    cmd::similarity::finetune(&source, &out, minutes, steps, seed)?;
                }
                SimilarityCommand::Add {
                    name,
                    cloud,
                    compare,
                } => {
                    let comparer = comparer(&compare)?;
                    cmd::similarity::add(&cmd::open(&data)?, &name, &cloud, &comparer)?;
                }
                SimilarityCommand::Query {
                    part,
                    cloud,
                    top,
                    compare,
                    json,
                } => {
                    let comparer = comparer(&compare)?;
                    let store = cmd::open(&data)?;
                    let raw = match (&part, &cloud) {
                        (_, Some(file)) => engram_similarity::cloud::read(file)?,
                        (Some(name), None) => cmd::similarity::known_clouds(&store)?
                            .into_iter()
                            .find(|(n, _)| n == name)
                            .map(|(_, c)| c)
                            .ok_or_else(|| anyhow::anyhow!("no known part named {name:?}"))?,
                        (None, None) => anyhow::bail!("give --part NAME or --cloud FILE"),
                    };
                    cmd::similarity::query(&store, part.as_deref(), &raw, &comparer, top, json)?;
                }
                SimilarityCommand::Matrix { compare, json } => {
                    let comparer = comparer(&compare)?;
                    cmd::similarity::matrix(&cmd::open(&data)?, &comparer, json)?;
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo { runs, seed } => {
            cmd::demo::run(&data, runs, seed)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Logs (and tracing spans) go to stderr; `RUST_LOG` chooses what is shown.
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

fn main() -> ExitCode {
    init_tracing();
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
