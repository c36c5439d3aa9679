//! `engram experiment`: the paper's experiments on the simulated cell.
//!
//! Experiments 1, 2 and the ablation are lives with a plan of steps (part, runs, how
//! learned), counted per arm, so each is resumable and they can share one data
//! directory: experiment 2 builds on experiment 1's runs. Experiment 3 scores the
//! expert's generic parameters and the optimised ones on the same fresh heaps.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::ValueEnum;
use engram_events::{Budget, InfillKind, SpaceDigest};
use engram_rng::Rng;
use engram_sim::eval::{evaluate, SimConfig};
use engram_sim::pipeline::GraspParams;
use engram_store::{EpisodicRun, Store};

use engram_life::{Arm, LifeConfig, RunPlan, SourceChoice, Step};
use engram_similarity::compare::Method;

use super::life::{self, Setup};
use crate::model;
use crate::table::{num, Table};

/// Arguments of `engram experiment`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which experiment.
    which: Which,
    /// Minutes-long versions: fewer runs, budget 6,4,2, 4 grasps per evaluation.
    #[arg(long)]
    quick: bool,
    /// Runs per part and arm (default: 3, or 1 with --quick).
    #[arg(long)]
    runs: Option<u32>,
    /// Seed of the experiment.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where experiment 3 writes its table (markdown; default: DATA/report).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Runs driven at once (each exactly as it would be alone); default: the cores.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Only these arms of the plan (comma-separated names, e.g. `transfer-3,random-3`);
    /// the `cold` runs, the sources of every arm, are always kept. A later call with
    /// more arms continues the same log: a run's seeds do not depend on what ran before.
    #[arg(long, value_name = "NAMES", value_delimiter = ',')]
    arms: Vec<String>,
    /// The engine every arm learns with (`eqi`: the paper's, with which the stored
    /// results were measured; `cb`: `engram optimize`'s default). One log holds one
    /// engine per arm: continuing an arm with another is refused. Not for `expert`
    /// (which scores what memory holds) or the ablation (which compares criteria).
    #[arg(long, value_enum, default_value_t = EngineArg::Eqi)]
    infill: EngineArg,
}

/// The engines an experiment's arms learn with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EngineArg {
    /// The paper's: expected quantile improvement (β = 0.7), Matérn 3/2.
    Eqi,
    /// `engram optimize`'s default: a confidence bound, the kernel selected, told the
    /// grasps' counts, the recommendation searched over the whole box (a smooth model's
    /// where better supported).
    Cb,
}

impl From<EngineArg> for InfillKind {
    fn from(e: EngineArg) -> Self {
        match e {
            EngineArg::Eqi => InfillKind::Eqi,
            EngineArg::Cb => InfillKind::ConfidenceBound,
        }
    }
}

/// The experiments of the paper (and one beyond it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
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
    /// The paired experiment of transfer (issue 14): cold runs of all six parts, then
    /// on A, B, C1, D paired arms — the paper's transfer (3 sets from the most similar
    /// part) and two negative controls (3 sets from the least similar part, 3 random
    /// points) — and on C1 the dose, 1 and 5 sets. Run k of a part has the same seeds
    /// in every arm; `engram report` compares the arms pair by pair.
    Paired,
}

/// The paper's objects in the simulated catalogue: A, B, C1, C2, D, D′.
pub const PAPER_PARTS: [(&str, &str); 6] = [
    ("A", "hex-nut"),
    ("B", "l-bracket"),
    ("C1", "peg"),
    ("C2", "peg-xl"),
    ("D", "bracket"),
    ("D'", "bracket-vhacd"),
];

/// The parts learned again with transfer in experiment 2 (A, B, C1, D).
const TRANSFER_PARTS: [&str; 4] = ["hex-nut", "l-bracket", "peg", "bracket"];

/// A person's generic setting of the pipeline, read off its documentation
/// (`engram sim params`): moderate smoothing, a 2 cm top band, 20° friction cone,
/// fingers 1 cm below the top with 8 mm margin and 15 mm clearance.
pub const EXPERT: [f64; 9] = [0.005, 1.0, 0.02, 40.0, 20.0, 0.01, 0.008, 0.015, 0.5];

/// The arm of `transfer_count` sets and `infill`, named so every experiment that learns
/// a part the same way counts the same runs: `cold`, `transfer-3`, `cold-ei`, ….
fn arm(transfer_count: usize, infill: InfillKind) -> Arm {
    arm_from(transfer_count, SourceChoice::Nearest, infill)
}

/// The arm of `transfer_count` sets from `source`: `farthest-3`, `random-3`, ….
fn arm_from(transfer_count: usize, source: SourceChoice, infill: InfillKind) -> Arm {
    let base = match (transfer_count, source) {
        (0, _) => "cold".to_string(),
        (n, SourceChoice::Nearest) => format!("transfer-{n}"),
        (n, SourceChoice::Farthest) => format!("farthest-{n}"),
        (n, SourceChoice::Random) => format!("random-{n}"),
    };
    let name = match infill {
        InfillKind::Eqi => base,
        InfillKind::EqiPaperCompat => format!("{base}-eqi-paper"),
        InfillKind::Ei => format!("{base}-ei"),
        InfillKind::ConfidenceBound => format!("{base}-cb"),
        InfillKind::NoisyEi => format!("{base}-nei"),
    };
    Arm {
        name,
        transfer_count,
        source,
        infill,
        prior: false,
        transferred_first: false,
        // Every arm learns from the sources' cold runs: an arm run later must not draw
        // on runs an earlier arm added to its source.
        from_arm: Some("cold".into()),
    }
}

/// Engram's transfer (issue 14): `transfer_count` sets of the `source` part tried
/// first, and the trials of the same runs as the prior mean of the model — `prior-3`
/// from the most similar part; `prior-farthest-3`, from the least similar, is its
/// negative control (its similarity weight is 0: only the sets remain).
fn prior_arm(transfer_count: usize, source: SourceChoice) -> Arm {
    let name = match source {
        SourceChoice::Nearest => format!("prior-{transfer_count}"),
        SourceChoice::Farthest => format!("prior-farthest-{transfer_count}"),
        SourceChoice::Random => format!("prior-random-{transfer_count}"),
    };
    Arm {
        name,
        prior: true,
        transferred_first: true,
        ..arm_from(transfer_count, source, InfillKind::Eqi)
    }
}

/// The paper's transfer with the sets tried first (no prior): what the position of the
/// sets alone does — `first-3`.
fn first_arm(transfer_count: usize) -> Arm {
    Arm {
        name: format!("first-{transfer_count}"),
        transferred_first: true,
        ..arm_from(transfer_count, SourceChoice::Nearest, InfillKind::Eqi)
    }
}

fn step(part: &str, runs: u32, transfer_count: usize, infill: InfillKind) -> Step {
    Step {
        part: part.into(),
        runs,
        arm: arm(transfer_count, infill),
    }
}

fn cold(runs: u32) -> Vec<Step> {
    PAPER_PARTS
        .iter()
        .map(|(_, p)| step(p, runs, 0, InfillKind::Eqi))
        .collect()
}

/// The plan of an experiment that is a life.
pub fn plan(which: Which, runs: u32) -> Vec<Step> {
    match which {
        Which::Cold => cold(runs),
        Which::Transfer => {
            let mut s = cold(runs);
            // Three sets, or as many as the sources have runs.
            let count = 3.min(runs as usize);
            s.extend(
                TRANSFER_PARTS
                    .iter()
                    .map(|p| step(p, runs, count, InfillKind::Eqi)),
            );
            s
        }
        Which::Ablation => {
            // C2 first, with enough runs for 5 transferred sets; then C1 every way.
            let mut s = vec![step("peg-xl", runs.max(5), 0, InfillKind::Eqi)];
            for count in [0, 1, 3, 5] {
                s.push(step("peg", runs, count, InfillKind::Eqi));
            }
            s.push(step("peg", runs, 0, InfillKind::Ei));
            s
        }
        Which::Paired => {
            // The sources need as many finished runs as sets are transferred: five for
            // the dose on C1 (from C2), three elsewhere.
            let mut s: Vec<Step> = PAPER_PARTS
                .iter()
                .map(|(_, p)| {
                    step(
                        p,
                        if *p == "peg-xl" {
                            runs.max(5)
                        } else {
                            runs.max(3)
                        },
                        0,
                        InfillKind::Eqi,
                    )
                })
                .collect();
            for p in TRANSFER_PARTS {
                for source in [
                    SourceChoice::Nearest,
                    SourceChoice::Farthest,
                    SourceChoice::Random,
                ] {
                    s.push(Step {
                        part: p.into(),
                        runs,
                        arm: arm_from(3, source, InfillKind::Eqi),
                    });
                }
                s.push(Step {
                    part: p.into(),
                    runs,
                    arm: prior_arm(3, SourceChoice::Nearest),
                });
            }
            for count in [1, 5] {
                s.push(step("peg", runs, count, InfillKind::Eqi));
            }
            // Controls of Engram's transfer, after the rest so that a log of the earlier
            // plan continues unchanged: the sets first without the prior, and the prior
            // arm on the least similar part.
            for p in TRANSFER_PARTS {
                s.push(Step {
                    part: p.into(),
                    runs,
                    arm: first_arm(3),
                });
                s.push(Step {
                    part: p.into(),
                    runs,
                    arm: prior_arm(3, SourceChoice::Farthest),
                });
            }
            s
        }
        Which::Expert => Vec::new(),
    }
}

/// The steps of `steps` whose arm is named in `arms`, and the `cold` steps (the sources);
/// all of them when `arms` is empty. A name no step has is an error naming the known ones.
pub fn select(steps: Vec<Step>, arms: &[String]) -> anyhow::Result<Vec<Step>> {
    if arms.is_empty() {
        return Ok(steps);
    }
    let mut known: Vec<&str> = steps.iter().map(|s| s.arm.name.as_str()).collect();
    let mut seen = std::collections::BTreeSet::new();
    known.retain(|n| seen.insert(*n));
    if let Some(bad) = arms.iter().find(|a| !known.contains(&a.as_str())) {
        anyhow::bail!(
            "--arms: this experiment has no arm {bad:?}; its arms are {}",
            known.join(", ")
        );
    }
    Ok(steps
        .into_iter()
        .filter(|s| s.arm.name == "cold" || arms.contains(&s.arm.name))
        .collect())
}

/// `steps`, every one learned with `infill` instead of the plan's EQI. A plan that sets
/// another criterion itself (the ablation's EI arm, when selected) is refused unless
/// `infill` is EQI: it compares the two.
pub fn with_engine(mut steps: Vec<Step>, infill: InfillKind) -> anyhow::Result<Vec<Step>> {
    if infill == InfillKind::Eqi {
        return Ok(steps);
    }
    anyhow::ensure!(
        steps.iter().all(|s| s.arm.infill == InfillKind::Eqi),
        "--infill: this experiment compares criteria (its arms set their own); run it with --infill eqi"
    );
    for s in &mut steps {
        s.arm.infill = infill;
    }
    Ok(steps)
}

/// A run of an experiment arm as its `RunStarted` records it.
#[derive(Debug, Clone, PartialEq)]
struct ArmRun {
    /// The fleet cell that made it (`None`: this one).
    cell: Option<String>,
    run: u64,
    part: String,
    arm: String,
    /// The criterion it learned with.
    infill: InfillKind,
}

/// Whether step `s` continues run `r` or may draw sets from it: an arm's runs of a part
/// are compared as one (this cell's runs are continued by the step of their arm and
/// part), and a transfer arm draws its sets from its source arm's runs of the other
/// parts, this cell's and the fleet's ([`Arm::draws_on`]).
fn touches(s: &Step, r: &ArmRun) -> bool {
    let continues = r.cell.is_none() && s.arm.name == r.arm && s.part == r.part;
    continues || s.arm.draws_on(&s.part, &r.part, &r.arm)
}

/// The criterion of the first step of `steps` that touches `r` ([`touches`]) but learns
/// with another criterion than `r` did: both must share one engine.
fn clash(steps: &[Step], r: &ArmRun) -> Option<InfillKind> {
    steps
        .iter()
        .find(|s| s.arm.infill != r.infill && touches(s, r))
        .map(|s| s.arm.infill)
}

/// The first run in `recorded` that clashes with `steps` ([`clash`]), with the criterion
/// the step asks.
fn mismatched_engine<'a>(
    steps: &[Step],
    recorded: &'a [ArmRun],
) -> Option<(&'a ArmRun, InfillKind)> {
    recorded
        .iter()
        .find_map(|r| clash(steps, r).map(|asked| (r, asked)))
}

/// The criteria that the runs of `recorded` that `steps` would continue or draw on
/// learned with, in order: more than one, and no `--infill` continues the log.
fn engines_met(steps: &[Step], recorded: &[ArmRun]) -> Vec<InfillKind> {
    let mut met: Vec<InfillKind> = Vec::new();
    for r in recorded {
        if steps.iter().any(|s| touches(s, r)) && !met.contains(&r.infill) {
            met.push(r.infill);
        }
    }
    met
}

/// Refuses to continue an arm of `steps` whose runs in `store` learned with another
/// criterion than the step asks (a log of `--infill eqi` continued with `--infill cb`),
/// or to let a transfer arm draw on source runs that did, this cell's or replicated
/// from the fleet's other cells; only runs on the plan's parameter space count, as only
/// they are continued or lend.
fn check_engines(store: &Store, steps: &[Step], space: SpaceDigest) -> anyhow::Result<()> {
    let labelled: Vec<(Option<String>, u64)> = store.with_memories(|m| {
        let episodic = m.episodic();
        let here = |r: &&EpisodicRun| !r.arm.is_empty() && r.space == Some(space);
        let own = episodic
            .runs()
            .values()
            .filter(here)
            .filter_map(|r| r.started_seq.map(|seq| (None, seq)));
        let replicated = episodic
            .foreign_runs()
            .iter()
            .filter(|(_, r)| here(r))
            .filter_map(|((cell, _), r)| r.started_seq.map(|seq| (Some(cell.clone()), seq)));
        own.chain(replicated).collect()
    })?;
    let mut recorded = Vec::with_capacity(labelled.len());
    for (cell, seq) in labelled {
        if let Some(s) = store.run_started_at(seq)? {
            recorded.push(ArmRun {
                cell,
                run: s.run,
                part: s.object,
                arm: s.arm,
                infill: s.infill,
            });
        }
    }
    if let Some((r, asked)) = mismatched_engine(steps, &recorded) {
        let met = engines_met(steps, &recorded);
        let how = match infill_flag(r.infill) {
            _ if met.len() > 1 => format!(
                "the runs these arms continue or draw on learned with {met:?}, so no --infill \
                 continues this log"
            ),
            Some(flag) => format!("pass --infill {flag} to continue this log"),
            None => "no --infill continues this log".to_string(),
        };
        let whose = match &r.cell {
            None => String::new(),
            Some(cell) => format!(" (replicated from cell {cell:?})"),
        };
        anyhow::bail!(
            "run {}{whose} of arm {:?} on {} learned with {:?}; this call asks {:?}: {how}; \
             or start another log with --data",
            r.run,
            r.arm,
            r.part,
            r.infill,
            asked,
        );
    }
    Ok(())
}

/// The `--infill` value that learns with `infill`, if one does.
fn infill_flag(infill: InfillKind) -> Option<&'static str> {
    match infill {
        InfillKind::Eqi => Some("eqi"),
        InfillKind::ConfidenceBound => Some("cb"),
        _ => None,
    }
}

/// `engram experiment`: runs (or resumes) an experiment on the log in `data`, comparing
/// parts with PointNet and the model found for `data`.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let comparer = model::comparer(Method::PointNet, &model::find(None, data)?)?;
    let store = super::open(data)?;
    let Args {
        which,
        quick,
        runs,
        seed,
        out,
        jobs,
        arms,
        infill,
    } = args;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!((1..=64).contains(&jobs), "--jobs must be 1 to 64");
    let runs = runs.unwrap_or(if quick { 1 } else { 3 });
    let (budget, attempts) = if quick {
        (
            Budget {
                init: 6,
                infill: 4,
                final_evals: 2,
            },
            4,
        )
    } else {
        (Budget::PAPER, 15)
    };
    if which == Which::Expert {
        anyhow::ensure!(
            infill == EngineArg::Eqi,
            "--infill: the expert experiment learns nothing (it scores the best sets memory \
             holds, whatever engine found them)"
        );
        let out = out.unwrap_or_else(|| data.join("report"));
        return expert(&store, if quick { 3 } else { 12 }, attempts, &out);
    }
    let infill = InfillKind::from(infill);
    let steps = with_engine(select(plan(which, runs), &arms)?, infill)?;
    let space = engram_life::grasp_space();
    check_engines(&store, &steps, space.digest())?;
    let setup = Setup {
        config: LifeConfig {
            steps,
            by_arm: true,
            plan: RunPlan::paper(space, budget, seed),
            attempts: attempts as u32,
        },
        comparer,
        json: false,
        local_evaluator: true,
        farm: None,
        listen_vision: false,
        trial_timeout: Duration::from_secs(600),
        jobs,
    };
    life::live(store, setup)
}

fn scores(
    part: &engram_sim::parts::Part,
    params: &GraspParams,
    heaps: usize,
    attempts: usize,
) -> Vec<f64> {
    let config = SimConfig::default();
    (0..heaps)
        .map(|h| {
            evaluate(
                part,
                params,
                &config,
                attempts,
                Rng::derive(0xE4, h as u64).next_u64(),
            )
            .score
        })
        .collect()
}

/// Experiment 3 (the paper's Table IV): per part with finished runs, the expert's
/// parameters and the best optimised ones, each scored on the same `heaps` fresh heaps.
fn expert(store: &Store, heaps: usize, attempts: usize, out: &Path) -> anyhow::Result<ExitCode> {
    let procedural = store.with_memories(|m| m.procedural().clone())?;
    let expert = GraspParams::from_physical(&EXPERT).context("the expert set is out of range")?;
    let mut t = Table::new(&[
        "part",
        "expert (mean ± sd)",
        "optimised (mean ± sd)",
        "from run",
    ]);
    let mut md = format!(
        "| part | expert, % success (mean ± sd over {heaps} heaps × {attempts} grasps) | optimised, % success | from run |\n|---|---|---|---|\n"
    );
    let mut any = false;
    for (_, name) in PAPER_PARTS {
        let Some(best) = procedural.ranked(name).first().cloned() else {
            continue;
        };
        let part = engram_sim::parts::part(name).context("a paper part is missing")?;
        let optimised = GraspParams::from_unit(&best.best_unit_params)?;
        let e = scores(part, &expert, heaps, attempts);
        let o = scores(part, &optimised, heaps, attempts);
        let ms = |v: &[f64]| {
            engram_report::analysis::summary(v).map_or("-".to_string(), |s| {
                format!("{} ± {}", num(Some(s.mean), 1), num(Some(s.sd), 1))
            })
        };
        t.row(vec![name.into(), ms(&e), ms(&o), best.run.to_string()]);
        md.push_str(&format!(
            "| {name} | {} | {} | {} |\n",
            ms(&e),
            ms(&o),
            best.run
        ));
        any = true;
    }
    anyhow::ensure!(
        any,
        "no part of the paper has a finished run yet: run `engram experiment cold` first"
    );
    print!("{}", t.render());
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let file = out.join("table_iv_expert.md");
    std::fs::write(&file, md).with_context(|| format!("writing {}", file.display()))?;
    println!("wrote {}", file.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_experiment_has_its_arms_and_controls_on_every_paper_pair() {
        let p = plan(Which::Paired, 12);
        // Sources first: every part cold, peg-xl with enough runs for 5 sets.
        assert!(p[..6].iter().all(|s| s.arm.name == "cold" && s.runs >= 12));
        for part in TRANSFER_PARTS {
            let arms: Vec<&str> = p
                .iter()
                .filter(|s| s.part == part)
                .map(|s| s.arm.name.as_str())
                .collect();
            for want in [
                "cold",
                "transfer-3",
                "farthest-3",
                "random-3",
                "prior-3",
                "first-3",
                "prior-farthest-3",
            ] {
                assert!(arms.contains(&want), "{part}: {arms:?}");
            }
        }
        let dose: Vec<usize> = p
            .iter()
            .filter(|s| s.part == "peg" && s.arm.source == SourceChoice::Nearest)
            .map(|s| s.arm.transfer_count)
            .collect();
        assert_eq!(dose, vec![0, 3, 3, 1, 5, 3]);
        let prior: Vec<&Step> = p.iter().filter(|s| s.arm.prior).collect();
        assert_eq!(prior.len(), 2 * TRANSFER_PARTS.len());
        assert!(prior
            .iter()
            .all(|s| s.arm.transfer_count == 3 && s.arm.transferred_first));
        assert!(p.iter().all(|s| s.arm.from_arm.as_deref() == Some("cold")));
        let first = p.iter().filter(|s| s.arm.name == "first-3");
        assert!(first
            .clone()
            .all(|s| s.arm.transferred_first && !s.arm.prior));
        assert_eq!(first.count(), TRANSFER_PARTS.len());
        assert_eq!(plan(Which::Paired, 1)[3].runs, 5, "peg-xl can lend 5 sets");
    }

    #[test]
    fn arms_select_steps_and_keep_the_sources_and_an_unknown_arm_is_named() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let all = plan(Which::Paired, 2);
        assert_eq!(select(all.clone(), &[]).unwrap().len(), all.len());
        let some = select(all.clone(), &names(&["random-3", "transfer-1"])).unwrap();
        assert_eq!(some.iter().filter(|s| s.arm.name == "cold").count(), 6);
        assert_eq!(some.iter().filter(|s| s.arm.name == "random-3").count(), 4);
        assert_eq!(
            some.iter().filter(|s| s.arm.name == "transfer-1").count(),
            1
        );
        assert_eq!(some.len(), 11);
        let err = select(all, &names(&["transfer-3", "prior-9"]))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("\"prior-9\"") && err.contains("first-3"),
            "{err}"
        );
    }

    #[test]
    fn experiment_two_learns_after_experiment_one_and_transfers_what_the_sources_have() {
        let p = plan(Which::Transfer, 3);
        assert_eq!(p.len(), 10);
        assert!(p[..6].iter().all(|s| s.arm.transfer_count == 0));
        assert_eq!(p[6].part, "hex-nut");
        assert!(p[6..].iter().all(|s| s.arm.transfer_count == 3));
        let quick = plan(Which::Transfer, 1);
        assert!(quick[6..].iter().all(|s| s.arm.transfer_count == 1));
        let ablation = plan(Which::Ablation, 2);
        assert_eq!((ablation[0].part.as_str(), ablation[0].runs), ("peg-xl", 5));
        let counts: Vec<usize> = ablation[1..5]
            .iter()
            .map(|s| s.arm.transfer_count)
            .collect();
        assert_eq!(counts, [0, 1, 3, 5]);
        assert_eq!(ablation[5].arm.infill, InfillKind::Ei);
        assert!(GraspParams::from_physical(&EXPERT).is_ok());
    }

    #[test]
    fn another_engine_changes_every_arm_but_not_its_name_and_not_the_ablation() {
        let eqi = plan(Which::Paired, 12);
        let cb = with_engine(plan(Which::Paired, 12), InfillKind::ConfidenceBound).unwrap();
        assert_eq!(eqi.len(), cb.len());
        for (a, b) in eqi.iter().zip(&cb) {
            assert_eq!(
                (&a.part, &a.arm.name, a.runs),
                (&b.part, &b.arm.name, b.runs)
            );
            assert_eq!(a.arm.infill, InfillKind::Eqi);
            assert_eq!(b.arm.infill, InfillKind::ConfidenceBound);
        }
        let err = with_engine(plan(Which::Ablation, 2), InfillKind::ConfidenceBound).unwrap_err();
        assert!(err.to_string().contains("--infill eqi"), "{err}");
        assert_eq!(
            with_engine(plan(Which::Ablation, 2), InfillKind::Eqi)
                .unwrap()
                .len(),
            6
        );
    }

    #[test]
    fn an_arm_continued_or_drawn_on_with_another_engine_is_found_and_other_runs_are_not() {
        let steps = with_engine(plan(Which::Paired, 3), InfillKind::ConfidenceBound).unwrap();
        let run = |run: u64, cell: Option<&str>, part: &str, arm: &str, infill| ArmRun {
            cell: cell.map(str::to_string),
            run,
            part: part.into(),
            arm: arm.into(),
            infill,
        };
        let (cb, eqi) = (InfillKind::ConfidenceBound, InfillKind::Eqi);
        let fine = [
            run(0, None, "peg", "cold", cb),
            run(1, None, "hex-nut", "transfer-3", cb),
            run(0, Some("b"), "washer", "cold", cb),
            // Neither continued nor drawn on, whatever its engine: an arm this plan does
            // not have; another cell's transfer arm (never continued here, lends nothing).
            run(3, None, "peg", "another-arm", eqi),
            run(1, Some("b"), "peg", "prior-3", eqi),
        ];
        assert!(mismatched_engine(&steps, &fine).is_none());
        assert_eq!(engines_met(&steps, &fine), [cb]);
        let refused = |extra: ArmRun| {
            let mut mixed = fine.to_vec();
            mixed.push(extra);
            mismatched_engine(&steps, &mixed).map(|(r, asked)| (r.clone(), asked))
        };
        // Continued: this cell's run of a step's arm and part.
        let own = run(4, None, "peg", "prior-3", eqi);
        assert_eq!(refused(own.clone()), Some((own, cb)));
        // Drawn on: cold runs of any part, here or replicated, lend to the transfer arms.
        let lender = run(5, None, "washer", "cold", eqi);
        assert_eq!(refused(lender.clone()), Some((lender, cb)));
        let replicated = run(2, Some("b"), "hex-nut", "cold", eqi);
        assert_eq!(refused(replicated.clone()), Some((replicated.clone(), cb)));
        let mut both = fine.to_vec();
        both.push(replicated);
        assert_eq!(engines_met(&steps, &both), [cb, eqi]);
    }

    #[test]
    fn a_log_whose_arm_learned_with_another_engine_here_or_in_the_fleet_is_refused() {
        use engram_events::{Event, Origin};
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let eqi = plan(Which::Paired, 1);
        let cb = with_engine(plan(Which::Paired, 1), InfillKind::ConfidenceBound).unwrap();
        let cold = |infill| Arm {
            name: "cold".into(),
            infill,
            ..Arm::plain(0)
        };
        let runs = RunPlan::paper(engram_life::grasp_space(), Budget::PAPER, 1);
        let space = runs.space.digest();
        let own = runs.started(
            0,
            "peg",
            0,
            &cold(InfillKind::ConfidenceBound),
            vec![],
            None,
        );
        store.append(&Event::RunStarted(own)).unwrap();
        check_engines(&store, &cb, space).unwrap();
        let err = check_engines(&store, &eqi, space).unwrap_err().to_string();
        assert!(
            err.contains("run 0 of arm \"cold\" on peg") && err.contains("--infill cb"),
            "{err}"
        );
        // Another cell's cold runs lend their sets to this cell's transfer arms too.
        let theirs = runs.started(3, "hex-nut", 0, &cold(InfillKind::Eqi), vec![], None);
        store
            .append_replicated(&[engram_store::Replicated {
                origin: Origin {
                    cell: "cell-b".into(),
                    seq: 0,
                    recorded_at_us: 1,
                },
                prev: None,
                event: Event::RunStarted(theirs),
            }])
            .unwrap();
        let err = check_engines(&store, &cb, space).unwrap_err().to_string();
        assert!(
            err.contains("run 3 (replicated from cell \"cell-b\") of arm \"cold\" on hex-nut")
                && err.contains("learned with [ConfidenceBound, Eqi], so no --infill"),
            "{err}"
        );
        // Runs on another parameter space are neither continued nor drawn on.
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let mut elsewhere = runs.clone();
        elsewhere.space.params[0].high += 1.0;
        let other = elsewhere.started(0, "peg", 0, &cold(InfillKind::Eqi), vec![], None);
        store.append(&Event::RunStarted(other)).unwrap();
        check_engines(&store, &cb, space).unwrap();
    }
}
