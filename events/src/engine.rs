//! The engine settings a run was started with: everything beyond the run's own fields
//! (criterion, kernel, budget, seed…) that its proposals depend on — the confidence
//! bound's κ, the recommendation, the hyper-parameter fit, the acquisition's search, the
//! refit schedule, the output warp. Recorded in [`RunStarted`](crate::RunStarted) so
//! that a run resumed or replayed by a later build, whose defaults may differ, goes on
//! with the engine it started with. The optimiser (`engram-bo`) owns the meaning of
//! every setting; this crate only records them.

use bincode::{Decode, Encode};
use serde::{Deserialize, Serialize};

use crate::event::InfillKind;

/// Every setting of a run's engine that [`RunStarted`](crate::RunStarted)'s other fields
/// do not name.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct EngineSettings {
    /// The confidence bound's exploration weight κ.
    pub kappa: f64,
    /// How a batch's later points treat the pending ones.
    pub batch: BatchStrategy,
    /// Where the recommendation is looked for.
    pub recommend: Recommend,
    /// Whether fits are told the noise that counted success rates imply.
    pub reported_noise: bool,
    /// The surrogate's hyper-parameter fit.
    pub fit: FitSettings,
    /// The acquisition's maximiser (CMA-ES).
    pub search: SearchSettings,
    /// When hyper-parameters are fitted from scratch, and how many points a model keeps.
    pub schedule: ScheduleSettings,
    /// The transform of the values a surrogate is fitted on.
    pub warp: OutputWarp,
}

/// How a surrogate's hyper-parameters are fitted (the kernel is the run's own field).
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct FitSettings {
    /// Smallest length-scale.
    pub theta_min: f64,
    /// Largest length-scale.
    pub theta_max: f64,
    /// Smallest signal share α = σ²/(σ² + τ²).
    pub alpha_min: f64,
    /// Largest signal share.
    pub alpha_max: f64,
    /// Candidate starts screened by their likelihood.
    pub screened: u32,
    /// L-BFGS runs, from the best screened candidates.
    pub starts: u32,
    /// L-BFGS iterations per start.
    pub iters_max: u32,
    /// Prior on the hyper-parameters (flat: maximum likelihood).
    pub prior: HyperPrior,
    /// Whether the process variance is profiled or the signal variance fixed.
    pub variance: Variance,
}

/// How the acquisition is maximised (CMA-ES with restarts).
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct SearchSettings {
    /// Initial step size as a fraction of each dimension's range.
    pub sigma0: f64,
    /// Objective evaluations over all restarts.
    pub evals_max: u32,
    /// Restarts after the first run.
    pub restarts: u32,
    /// A run stops when every coordinate's step is below this (fraction of range).
    pub tol_x: f64,
    /// A run stops when recent generations' best values differ by less than this.
    pub tol_fun: f64,
    /// Population of the first run (`None`: 4 + ⌊3 ln d⌋).
    pub popsize: Option<u32>,
    /// Random candidates screened to choose the runs' starts (0: the paper's starts).
    pub screen: u32,
}

/// When hyper-parameters are fitted from scratch, and the model's size.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct ScheduleSettings {
    /// Ratio between successive anchor sizes (`None`: a full fit at every proposal).
    pub anchor_growth: Option<f64>,
    /// Warm-start L-BFGS steps between anchors.
    pub refine_iters: u32,
    /// Most points in a model (`None`: every point).
    pub local_max: Option<u32>,
}

impl EngineSettings {
    /// The engine a run of `infill` that records no settings goes on with — every run of
    /// [`RunStarted`](crate::RunStarted) schema ≤ 3: the defaults of the last build that
    /// wrote schema v3 (3bc636a). Runs recorded by earlier builds may have run another
    /// engine (before e55c1eb the confidence bound had κ = 2 and recommended an evaluated
    /// point; before 5d7cf63 it ignored counts) and resume with this one. Frozen: never
    /// change these values.
    pub fn schema_v3(infill: InfillKind) -> EngineSettings {
        let paper = infill == InfillKind::EqiPaperCompat;
        let cb = infill == InfillKind::ConfidenceBound;
        EngineSettings {
            kappa: 3.0,
            batch: BatchStrategy::KrigingBeliever,
            recommend: if cb {
                Recommend::Box { sd_weight: 1.0 }
            } else {
                Recommend::Evaluated
            },
            reported_noise: cb,
            fit: FitSettings {
                theta_min: 0.01,
                theta_max: 2.0,
                alpha_min: 0.01,
                alpha_max: 1.0 - 1e-6,
                screened: 12,
                starts: 2,
                iters_max: 60,
                prior: if paper {
                    HyperPrior::Flat
                } else {
                    HyperPrior::DimensionScaled
                },
                variance: Variance::Profiled,
            },
            search: SearchSettings {
                sigma0: 0.25,
                evals_max: if paper { 2_000 } else { 1_000 },
                restarts: 3,
                tol_x: 1e-6,
                tol_fun: 1e-9,
                popsize: None,
                screen: if paper { 0 } else { 512 },
            },
            schedule: if paper {
                ScheduleSettings {
                    anchor_growth: None,
                    refine_iters: 0,
                    local_max: None,
                }
            } else {
                ScheduleSettings {
                    anchor_growth: Some(1.25),
                    refine_iters: 8,
                    local_max: Some(200),
                }
            },
            warp: OutputWarp::None,
        }
    }
}

/// How `ask` chooses the points of a batch while earlier ones are still pending.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BatchStrategy {
    /// Pretend each pending point returned the model's mean there (kriging believer).
    KrigingBeliever,
    /// Pretend each pending point returned the best value so far (constant liar, min).
    ConstantLiar,
}

/// Where the recommendation (the point the final phase re-evaluates) is looked for.
#[derive(Debug, Clone, Copy, PartialEq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recommend {
    /// The evaluated point of best posterior mean (mlrMBO's `best.predicted`, the paper).
    Evaluated,
    /// The minimiser over the whole box of mean + `sd_weight` × sd (minimisation form),
    /// searched from the best evaluated point; that point if nothing better is found.
    Box {
        /// Weight of the posterior sd: 0 for the mean alone, > 0 to avoid uncertain places.
        sd_weight: f64,
    },
    /// The [`Recommend::Box`] point, or that of a smooth second model (squared
    /// exponential, one fit from the first start) where the run's model extrapolates:
    /// the second's nearest evaluated point is closer than `ratio` times the first's.
    /// A rough model's box minimum far from every evaluation is an extrapolation (on
    /// Levy-8, of a bowl it cannot see); a minimum among the evaluations is evidence.
    Supported {
        /// Weight of the posterior sd in both models' box minimum.
        sd_weight: f64,
        /// How much closer to an evaluation the second model's point must be, in [0, 1]
        /// (0: never the second).
        ratio: f64,
    },
}

/// How the total variance v = σ² + τ² of the standardised observations is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variance {
    /// By maximum likelihood given (θ, α), in closed form (DiceKriging, the paper).
    Profiled,
    /// The signal variance σ² = αv is 1, that of the standardised data (BoTorch's
    /// `SingleTaskGP`, which has no output scale): only the noise τ² = (1 − α)/α is
    /// free. A model cannot explain the data by a variance larger than theirs.
    UnitSignal,
}

/// A prior over (θ, α) that turns the likelihood maximisation into a MAP fit.
#[derive(Debug, Clone, Copy, PartialEq, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HyperPrior {
    /// No prior: maximum likelihood.
    Flat,
    /// Log-normal length-scales whose median grows with √d (Hvarfner et al. 2024, the
    /// default of BoTorch since 0.12): θ ~ LogN(√2 + ½ ln d, 3); and a log-normal noise
    /// share 1 − α ~ LogN(−4, 1) (BoTorch puts LogN(−4, 1) on the noise variance of
    /// standardised outputs; with the variance profiled out the share is its analogue).
    /// Keeps high-dimensional models simple unless the data insist.
    DimensionScaled,
    /// [`HyperPrior::DimensionScaled`] with the noise share's log-normal taken as a
    /// density over ln(1 − α) (no 1/(1 − α) factor): the MAP fit is then not rewarded
    /// for a vanishing noise share, the way out that lets short length-scales explain
    /// noise (measured on Ackley-5, docs/optimiser.md). Not the default.
    DimensionScaledLogShare,
}

/// Whether and how the values a surrogate is fitted on are warped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Encode, Decode, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputWarp {
    /// Values as observed (the paper).
    #[default]
    None,
    /// Standardise, then a Yeo–Johnson transform with λ by maximum likelihood.
    YeoJohnson,
}
