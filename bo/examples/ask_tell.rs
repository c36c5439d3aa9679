//! Engram's optimiser as a line-protocol process, so that a benchmark harness in any
//! language can drive it exactly as it drives the other libraries (`bench/peers.py`).
//!
//! `cargo run --release -p engram-bo --example ask_tell -- DIM SEED [KNOB…]`
//!
//! Without knobs: Engram's defaults (a confidence bound with κ = 3, the kernel selected
//! at each fit, the recommendation over the whole box unless a smooth model's is better
//! supported). Knobs, applied in order, for the ablations:
//! `paper` (the paper's engine, `--paper-compat`), `eqi`, `ei`, `nei`, `cb` (criteria),
//! `kappa=K`, `rec=evaluated|box|boxW|supported|supportedR` (the recommendation: evaluated
//! points, the box minimiser of mean + W sd, or that of mean + 1 sd with a smooth model's
//! taken where its nearest evaluation is closer than R (½) times the first's),
//! `warp=yj|none` (output warping), `variance=unit`
//! (signal variance fixed instead of profiled), `prior=flat|dim|dimlog`
//! (ML or MAP fit), `screen=N` (random candidates screened for the criterion's maximiser's
//! starts), `restarts=N`, `evals=N` (CMA-ES), `theta_max=V`, `kernel=m32|m52|se|select` (default: `select` under the
//! confidence bound, Matérn 3/2 under the other criteria, as `engram optimize`), `beta=B`,
//! `refit=every`, `growth=G`, `refine=N`, `local_max=N` (model schedule),
//! `noise=reported|prior` (whether fits are told the noise of counted success rates;
//! default: reported under the confidence bound). With `paper`,
//! the fit, maximiser and schedule knobs are ignored (it is the paper's engine as
//! `--paper-compat` runs it); the criterion, kernel and β knobs still apply.
//!
//! Protocol (minimisation, points in the unit cube, one line each way):
//! the process prints `x v1 v2 … vd`, the harness answers with the observed value (or
//! `nan` for a failed evaluation), followed by `ATTEMPTS SUCCESSES` where the value is
//! a success rate over counted attempts; once the search phases are spent the process prints
//! `rec v1 … vd`, its recommendation (the point its final evaluations would re-score),
//! and exits.

use std::io::{BufRead, Write};

use engram_bo::cmaes::CmaesSettings;
use engram_bo::gp::{GpSettings, HyperPrior, Variance};
use engram_bo::schedule::ModelSchedule;
use engram_bo::warp::OutputWarp;
use engram_bo::{engine_kernel, BoConfig, Evaluation, Optimizer, Recommend};
use engram_events::{Direction, InfillKind, KernelKind, Phase};

/// The harness's answer: `VALUE`, or `VALUE ATTEMPTS SUCCESSES` for a counted success
/// rate; a non-finite value is a failed evaluation.
fn parse_answer(answer: &str) -> Result<Evaluation, String> {
    let bad = |why: &str| format!("answer {answer:?}: {why} (expected VALUE [ATTEMPTS SUCCESSES])");
    let fields: Vec<&str> = answer.split_whitespace().collect();
    let value: f64 = fields
        .first()
        .ok_or_else(|| bad("empty"))?
        .parse()
        .map_err(|_| bad("the value is not a number"))?;
    if !value.is_finite() {
        return Ok(Evaluation::failed("not finite"));
    }
    let count = |s: &str| {
        s.parse::<u32>()
            .map_err(|_| bad("a count is not a whole number"))
    };
    match fields[1..] {
        [] => Ok(Evaluation::score(value)),
        [attempts, successes] => {
            let (attempts, successes) = (count(attempts)?, count(successes)?);
            if successes > attempts {
                return Err(bad("more successes than attempts"));
            }
            Ok(Evaluation::Score {
                score: value,
                attempts,
                successes,
            })
        }
        _ => Err(bad("wrong number of fields")),
    }
}

fn line(tag: &str, x: &[f64]) -> String {
    let v: Vec<String> = x.iter().map(|v| format!("{v:.17}")).collect();
    format!("{tag} {}", v.join(" "))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: ask_tell DIM SEED [KNOB…]";
    let dim: usize = args.get(1).ok_or(usage)?.parse()?;
    let seed: u64 = args.get(2).ok_or(usage)?.parse()?;
    // Engram's engine, as `engram optimize` runs it by default (the library's builder
    // defaults to the paper's EQI).
    let mut builder = BoConfig::builder(dim)
        .seed(seed)
        .direction(Direction::Minimize);
    let mut paper = false;
    let mut infill = None;
    let mut kernel = None;
    let mut gp = GpSettings::default();
    let mut cmaes = CmaesSettings::default();
    let mut schedule = ModelSchedule::default();
    for knob in args.iter().skip(3).flat_map(|a| a.split(',')) {
        let (key, value) = knob.split_once('=').unwrap_or((knob, ""));
        match key {
            "" | "default" => {}
            "paper" => {
                paper = true;
                infill = Some(InfillKind::EqiPaperCompat);
            }
            "ei" => infill = Some(InfillKind::Ei),
            "eqi" => infill = Some(InfillKind::Eqi),
            "nei" => infill = Some(InfillKind::NoisyEi),
            "rec" if value == "evaluated" => builder = builder.recommend(Recommend::Evaluated),
            "rec" if value.starts_with("supported") => {
                let ratio = value.strip_prefix("supported").unwrap_or_default();
                let ratio = if ratio.is_empty() {
                    0.5
                } else {
                    ratio
                        .parse()
                        .map_err(|e| format!("rec={value}: the ratio: {e}"))?
                };
                builder = builder.recommend(Recommend::Supported {
                    sd_weight: 1.0,
                    ratio,
                });
            }
            "rec" => {
                let sd_weight = value.strip_prefix("box").ok_or(usage)?;
                let sd_weight = if sd_weight.is_empty() {
                    0.0
                } else {
                    sd_weight.parse()?
                };
                builder = builder.recommend(Recommend::Box { sd_weight });
            }
            "cb" => infill = Some(InfillKind::ConfidenceBound),
            "prior" if value == "flat" => gp.prior = HyperPrior::Flat,
            "prior" if value == "dim" => gp.prior = HyperPrior::DimensionScaled,
            "prior" if value == "dimlog" => gp.prior = HyperPrior::DimensionScaledLogShare,
            "variance" if value == "unit" => gp.variance = Variance::UnitSignal,
            "screen" => cmaes.screen = value.parse()?,
            "restarts" => cmaes.restarts = value.parse()?,
            "evals" => cmaes.evals_max = value.parse()?,
            "theta_max" => gp.theta_max = value.parse()?,
            "theta_min" => gp.theta_min = value.parse()?,
            "fit_starts" => {
                gp.starts = value.parse()?;
                gp.screened = gp.starts;
            }
            "kernel" if value == "m32" => kernel = Some(KernelKind::Matern32),
            "kernel" if value == "m52" => kernel = Some(KernelKind::Matern52),
            "kernel" if value == "se" => kernel = Some(KernelKind::SquaredExponential),
            "kernel" if value == "select" => kernel = Some(KernelKind::Selected),
            "beta" => builder = builder.beta(value.parse()?),
            "kappa" => builder = builder.kappa(value.parse()?),
            "refit" if value == "every" => schedule = ModelSchedule::every_proposal(),
            "growth" => schedule.anchor_growth = Some(value.parse()?),
            "refine" => schedule.refine_iters = value.parse()?,
            "local_max" => schedule.local_max = Some(value.parse()?),
            "warp" if value == "yj" => builder = builder.warp(OutputWarp::YeoJohnson),
            "warp" if value == "none" => builder = builder.warp(OutputWarp::None),
            "noise" if value == "reported" => builder = builder.reported_noise(true),
            "noise" if value == "prior" => builder = builder.reported_noise(false),
            _ => return Err(format!("unknown knob {knob:?}; {usage}").into()),
        }
    }
    // `paper` installs the paper's engine; a criterion knob after it changes only the
    // criterion. Engram's engine selects its kernel, the paper's is Matérn 3/2.
    if paper {
        builder = builder.infill(InfillKind::EqiPaperCompat);
    }
    let infill = infill.unwrap_or(InfillKind::ConfidenceBound);
    let kernel = kernel.unwrap_or(if paper {
        KernelKind::Matern32
    } else {
        engine_kernel(infill)
    });
    builder = builder.infill(infill).kernel(kernel);
    if !paper {
        builder = builder.gp(gp).cmaes(cmaes).schedule(schedule);
    }
    let mut opt = Optimizer::new(builder.build()?);
    let stdin = std::io::stdin();
    let mut input = stdin.lock().lines();
    let mut out = std::io::stdout().lock();
    while let Some(p) = opt.ask()? {
        if p.phase == Phase::Final {
            writeln!(out, "{}", line("rec", &p.unit))?;
            return Ok(());
        }
        writeln!(out, "{}", line("x", &p.unit))?;
        out.flush()?;
        let answer = input.next().ok_or("the harness closed the pipe")??;
        let evaluation = parse_answer(&answer)?;
        opt.tell(p.iteration, &evaluation)?;
    }
    Err("the budget has no final phase".into())
}
