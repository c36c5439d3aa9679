//! The configuration of one BO run: built and validated once, then immutable.

pub use engram_events::engine::{BatchStrategy, Recommend};
use engram_events::engine::{FitSettings, ScheduleSettings, SearchSettings};
use engram_events::{Budget, Direction, EngineSettings, InfillKind, KernelKind, RunStarted};

use super::cmaes::CmaesSettings;
use super::gp::{GpSettings, HyperPrior};
use super::prior::SourcePrior;
use super::schedule::ModelSchedule;
use super::warp::OutputWarp;
use std::sync::Arc;

/// A configuration value that cannot work, with the values involved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The space has no dimension.
    #[error("the parameter space has no dimension")]
    NoDimension,
    /// β outside (0, 1).
    #[error("EQI beta must be in (0, 1), got {0}")]
    Beta(f64),
    /// κ negative or not finite.
    #[error("confidence-bound kappa must be finite and ≥ 0, got {0}")]
    Kappa(f64),
    /// The budget has no evaluation, or too few initial points for a model.
    #[error("budget {init},{infill},{final_evals}: {why}")]
    Budget {
        /// Initial design size.
        init: u32,
        /// Infill evaluations.
        infill: u32,
        /// Final evaluations.
        final_evals: u32,
        /// What is wrong.
        why: &'static str,
    },
    /// More transferred points than initial design.
    #[error("{given} transferred points do not fit an initial design of {init}")]
    TooManyTransferred {
        /// Transferred points given.
        given: usize,
        /// Initial design size.
        init: u32,
    },
    /// A transferred point of the wrong dimension or outside the unit cube.
    #[error("transferred point {index} is not a point of [0, 1]^{dim}")]
    BadTransferred {
        /// Its index.
        index: usize,
        /// The space's dimension.
        dim: usize,
    },
    /// A prior's source trial of the wrong dimension, outside the unit cube, or with a
    /// value that is not finite; or a similarity weight outside [0, 1].
    #[error("transfer prior: {0}")]
    BadPrior(String),
    /// A box (or supported box) recommendation's sd weight negative or not finite.
    #[error("the recommendation's sd weight must be finite and ≥ 0, got {0}")]
    Recommend(f64),
    /// Parallel proposals = 0.
    #[error("parallel proposals must be at least 1")]
    Parallel,
    /// An engine setting outside the range a proposal can run on (the check a
    /// `RunStarted` gets, [`EngineSettings::validate`]).
    #[error("engine settings: {0}")]
    Engine(engram_events::ValidationError),
    /// An anchor growth ≤ 1 or not finite, or a model cap below 2 points.
    #[error("model schedule {0:?}: anchor growth must be finite and > 1, the model cap ≥ 2")]
    Schedule(ModelSchedule),
}

/// Everything that determines a run's proposals. Create with [`BoConfig::builder`].
#[derive(Debug, Clone, PartialEq)]
pub struct BoConfig {
    pub(crate) dim: usize,
    pub(crate) budget: Budget,
    pub(crate) seed: u64,
    pub(crate) infill: InfillKind,
    pub(crate) beta: f64,
    pub(crate) kappa: f64,
    pub(crate) direction: Direction,
    pub(crate) parallel: u32,
    pub(crate) batch: BatchStrategy,
    pub(crate) transferred: Vec<Vec<f64>>,
    pub(crate) transferred_first: bool,
    pub(crate) prior: Option<Arc<SourcePrior>>,
    pub(crate) gp: GpSettings,
    pub(crate) cmaes: CmaesSettings,
    pub(crate) schedule: ModelSchedule,
    pub(crate) warp: OutputWarp,
    pub(crate) recommend: Option<Recommend>,
    pub(crate) reported_noise: Option<bool>,
}

/// Builder of a [`BoConfig`]; defaults are the paper's settings.
#[must_use]
#[derive(Debug, Clone)]
pub struct BoConfigBuilder {
    config: BoConfig,
}

/// The kernel a run of `infill` uses unless told one: Engram's engine (the confidence
/// bound) selects it at each fit, the other criteria keep the paper's Matérn 3/2.
pub fn engine_kernel(infill: InfillKind) -> KernelKind {
    match infill {
        InfillKind::ConfidenceBound => KernelKind::Selected,
        _ => KernelKind::Matern32,
    }
}

/// The engine settings a new run of `infill` records: the builder's defaults for it.
pub fn default_engine(infill: InfillKind) -> EngineSettings {
    BoConfig::builder(1).infill(infill).config.engine()
}

/// Most trials one run may hold: far beyond any budget a robot can spend, and far from
/// the `u32` arithmetic of iterations.
pub const TRIALS_MAX: u32 = 100_000;

impl BoConfig {
    /// A builder for a `dim`-dimensional run with the paper's defaults: budget
    /// 18/50/12, EQI with β = 0.7, Matérn 3/2, maximisation, seed 0.
    pub fn builder(dim: usize) -> BoConfigBuilder {
        BoConfigBuilder {
            config: BoConfig {
                dim,
                budget: Budget::PAPER,
                seed: 0,
                infill: InfillKind::Eqi,
                beta: 0.7,
                kappa: 3.0,
                direction: Direction::Maximize,
                parallel: 1,
                batch: BatchStrategy::KrigingBeliever,
                transferred: Vec::new(),
                transferred_first: false,
                prior: None,
                gp: GpSettings::default(),
                cmaes: CmaesSettings::default(),
                schedule: ModelSchedule::default(),
                warp: OutputWarp::None,
                recommend: None,
                reported_noise: None,
            },
        }
    }

    /// Where the recommendation is looked for: as set, or by default over the whole box
    /// (mean + 1 sd) for the confidence bound — Engram's engine, whose exploration leaves
    /// the evaluated points sparse near the optimum — unless a smooth model's point is
    /// more than twice as close to an evaluation ([`Recommend::Supported`], ratio ½);
    /// and among the evaluated points (the paper's `best.predicted`) for the other
    /// criteria.
    pub fn recommend(&self) -> Recommend {
        self.recommend.unwrap_or(match self.infill {
            InfillKind::ConfidenceBound => Recommend::Supported {
                sd_weight: 1.0,
                ratio: 0.5,
            },
            _ => Recommend::Evaluated,
        })
    }

    /// Whether a fit is told the noise the evaluator's counts imply (scores that are
    /// success rates over counted attempts, [`crate::noise`]): as set, or by default for
    /// the confidence bound — Engram's engine — and not for the paper's criteria, whose
    /// runs (and `engram life`'s transfer results) were measured without it.
    pub fn reported_noise(&self) -> bool {
        self.reported_noise
            .unwrap_or(self.infill == InfillKind::ConfidenceBound)
    }

    /// The settings of this engine a `RunStarted` records (beyond the event's own
    /// fields), defaults resolved. A count beyond `u32` is recorded as `u32::MAX`, which
    /// validation refuses.
    pub fn engine(&self) -> EngineSettings {
        EngineSettings {
            kappa: self.kappa,
            batch: self.batch,
            recommend: self.recommend(),
            reported_noise: self.reported_noise(),
            fit: fit_record(&self.gp),
            search: search_record(&self.cmaes),
            schedule: schedule_record(&self.schedule),
            warp: self.warp,
        }
    }

    /// The configuration a `RunStarted` event records: its engine settings, or where it
    /// records none (every run of schema ≤ 3), [`EngineSettings::schema_v3`].
    pub fn from_run_started(e: &RunStarted) -> Result<BoConfig, ConfigError> {
        let engine = e
            .engine
            .as_deref()
            .cloned()
            .unwrap_or_else(|| EngineSettings::schema_v3(e.infill));
        BoConfig::builder(e.space.dim())
            .budget(e.budget)
            .seed(e.seed)
            .infill(e.infill)
            .beta(e.beta)
            .kernel(e.kernel)
            .direction(e.direction)
            .parallel(e.parallel)
            .transferred(
                e.transferred
                    .iter()
                    .map(|t| t.unit_params.clone())
                    .collect(),
            )
            .transferred_first(e.transferred_first)
            .prior(e.prior.as_ref().map(|p| {
                SourcePrior {
                    points: p.points.iter().map(|t| t.unit_params.clone()).collect(),
                    values: p
                        .points
                        .iter()
                        .map(|t| match e.direction {
                            Direction::Maximize => -t.score,
                            Direction::Minimize => t.score,
                        })
                        .collect(),
                    similarity_weight: p.similarity_weight,
                }
            }))
            .engine(&engine)
            .build()
    }

    /// Dimension of the space.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Budget split.
    pub fn budget(&self) -> Budget {
        self.budget
    }
    /// Seed of every random choice.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// Infill criterion.
    pub fn infill(&self) -> InfillKind {
        self.infill
    }
    /// EQI quantile level.
    pub fn beta(&self) -> f64 {
        self.beta
    }
    /// Surrogate kernel.
    pub fn kernel(&self) -> KernelKind {
        self.gp.kernel
    }
    /// Optimisation direction.
    pub fn direction(&self) -> Direction {
        self.direction
    }
    /// Proposals evaluated at once.
    pub fn parallel(&self) -> u32 {
        self.parallel
    }
    /// Transferred initial points (unit cube).
    pub fn transferred(&self) -> &[Vec<f64>] {
        &self.transferred
    }
    /// Whether the transferred points open the initial design.
    pub fn transferred_first(&self) -> bool {
        self.transferred_first
    }
    /// The source trials whose model is the prior mean, if any.
    pub fn prior(&self) -> Option<&SourcePrior> {
        self.prior.as_deref()
    }
}

impl BoConfigBuilder {
    /// Budget split (`init` includes transferred points).
    pub fn budget(mut self, budget: Budget) -> Self {
        self.config.budget = budget;
        self
    }
    /// Seed of every random choice (design, likelihood starts, CMA-ES).
    pub fn seed(mut self, seed: u64) -> Self {
        self.config.seed = seed;
        self
    }
    /// Infill criterion. [`InfillKind::EqiPaperCompat`] selects the paper's whole engine
    /// (mlrMBO's EQI, a maximum-likelihood fit at every proposal on every point, CMA-ES
    /// from the best evaluated point); later calls can still change its parts. Engram's
    /// engine, as `engram optimize` runs it, is [`InfillKind::ConfidenceBound`] with
    /// [`KernelKind::Selected`] (the kernel stays the builder's Matérn 3/2 otherwise).
    pub fn infill(mut self, infill: InfillKind) -> Self {
        self.config.infill = infill;
        if infill == InfillKind::EqiPaperCompat {
            self.config.gp.prior = HyperPrior::Flat;
            self.config.cmaes = CmaesSettings::paper();
            self.config.schedule = ModelSchedule::every_proposal();
        }
        self
    }
    /// EQI quantile level β ∈ (0, 1).
    pub fn beta(mut self, beta: f64) -> Self {
        self.config.beta = beta;
        self
    }
    /// Confidence-bound exploration weight κ ≥ 0 (default 3: better than 1 and 2 and
    /// level with 4 on the paired benchmark, docs/optimiser.md).
    pub fn kappa(mut self, kappa: f64) -> Self {
        self.config.kappa = kappa;
        self
    }
    /// Surrogate kernel (default Matérn 3/2, the paper's); [`KernelKind::Selected`] chooses
    /// one at every fit from scratch, by posterior.
    pub fn kernel(mut self, kernel: KernelKind) -> Self {
        self.config.gp.kernel = kernel;
        self
    }
    /// Whether scores are maximised or minimised.
    pub fn direction(mut self, direction: Direction) -> Self {
        self.config.direction = direction;
        self
    }
    /// Proposals evaluated at once (≥ 1).
    pub fn parallel(mut self, parallel: u32) -> Self {
        self.config.parallel = parallel;
        self
    }
    /// How batch points are chosen while others are pending.
    pub fn batch(mut self, batch: BatchStrategy) -> Self {
        self.config.batch = batch;
        self
    }
    /// Points carried over from similar objects; they replace the last LHS points.
    pub fn transferred(mut self, points: Vec<Vec<f64>>) -> Self {
        self.config.transferred = points;
        self
    }
    /// Whether the transferred points open the initial design (tried first) instead of
    /// replacing its last LHS points (the paper).
    pub fn transferred_first(mut self, first: bool) -> Self {
        self.config.transferred_first = first;
        self
    }
    /// A similar object's trials, modelled once, as the prior mean of every model of
    /// the run (see [`crate::prior`]); `None`: no prior.
    pub fn prior(mut self, prior: Option<SourcePrior>) -> Self {
        self.config.prior = prior.map(Arc::new);
        self
    }
    /// Likelihood-maximisation settings (the kernel is set by [`Self::kernel`]).
    pub fn gp(mut self, gp: GpSettings) -> Self {
        let kernel = self.config.gp.kernel;
        self.config.gp = GpSettings { kernel, ..gp };
        self
    }
    /// Infill-maximisation settings.
    pub fn cmaes(mut self, cmaes: CmaesSettings) -> Self {
        self.config.cmaes = cmaes;
        self
    }
    /// When hyper-parameters are refitted and how many points the model keeps.
    pub fn schedule(mut self, schedule: ModelSchedule) -> Self {
        self.config.schedule = schedule;
        self
    }
    /// The transform of the observed values before a model without a transfer prior is
    /// fitted (see [`crate::warp`]).
    pub fn warp(mut self, warp: OutputWarp) -> Self {
        self.config.warp = warp;
        self
    }
    /// Where the recommendation is looked for (default: [`BoConfig::recommend`]).
    pub fn recommend(mut self, recommend: Recommend) -> Self {
        self.config.recommend = Some(recommend);
        self
    }
    /// Whether fits are told the noise the evaluator's counts imply (default:
    /// [`BoConfig::reported_noise`]).
    pub fn reported_noise(mut self, reported: bool) -> Self {
        self.config.reported_noise = Some(reported);
        self
    }

    /// Every engine setting at once, as a `RunStarted` records them (after
    /// [`Self::infill`], which this overrides).
    pub fn engine(mut self, engine: &EngineSettings) -> Self {
        let c = &mut self.config;
        c.kappa = engine.kappa;
        c.batch = engine.batch;
        c.recommend = Some(engine.recommend);
        c.reported_noise = Some(engine.reported_noise);
        c.gp = fit_settings(&engine.fit, c.gp.kernel);
        c.cmaes = search_settings(&engine.search);
        c.schedule = schedule_settings(&engine.schedule);
        c.warp = engine.warp;
        self
    }

    /// Validates and returns the configuration.
    pub fn build(self) -> Result<BoConfig, ConfigError> {
        let c = self.config;
        if c.dim == 0 {
            return Err(ConfigError::NoDimension);
        }
        if !(c.beta > 0.0 && c.beta < 1.0) {
            return Err(ConfigError::Beta(c.beta));
        }
        if let Some(Recommend::Box { sd_weight } | Recommend::Supported { sd_weight, .. }) =
            c.recommend
        {
            if !(sd_weight.is_finite() && sd_weight >= 0.0) {
                return Err(ConfigError::Recommend(sd_weight));
            }
        }
        if !(c.kappa.is_finite() && c.kappa >= 0.0) {
            return Err(ConfigError::Kappa(c.kappa));
        }
        let Budget {
            init,
            infill,
            final_evals,
        } = c.budget;
        let bad = |why| ConfigError::Budget {
            init,
            infill,
            final_evals,
            why,
        };
        if u64::from(init) + u64::from(infill) + u64::from(final_evals) > u64::from(TRIALS_MAX) {
            return Err(bad("a run holds at most TRIALS_MAX (100 000) trials"));
        }
        if c.budget.total() == 0 {
            return Err(bad("the budget is empty"));
        }
        if infill > 0 && init < 2 {
            return Err(bad("infill needs an initial design of at least 2 points"));
        }
        if c.transferred.len() > init as usize {
            return Err(ConfigError::TooManyTransferred {
                given: c.transferred.len(),
                init,
            });
        }
        for (index, p) in c.transferred.iter().enumerate() {
            if p.len() != c.dim || p.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(ConfigError::BadTransferred { index, dim: c.dim });
            }
        }
        if let Some(p) = &c.prior {
            if !(0.0..=1.0).contains(&p.similarity_weight) {
                return Err(ConfigError::BadPrior(format!(
                    "similarity weight {} is not in [0, 1]",
                    p.similarity_weight
                )));
            }
            if p.points.len() != p.values.len() {
                return Err(ConfigError::BadPrior(format!(
                    "{} points but {} values",
                    p.points.len(),
                    p.values.len()
                )));
            }
            for (index, (x, v)) in p.points.iter().zip(&p.values).enumerate() {
                if x.len() != c.dim || x.iter().any(|u| !(0.0..=1.0).contains(u)) {
                    return Err(ConfigError::BadPrior(format!(
                        "source trial {index} is not a point of [0, 1]^{}",
                        c.dim
                    )));
                }
                if !v.is_finite() {
                    return Err(ConfigError::BadPrior(format!(
                        "source trial {index} has the value {v}"
                    )));
                }
            }
        }
        if c.parallel == 0 {
            return Err(ConfigError::Parallel);
        }
        let s = c.schedule;
        if s.anchor_growth.is_some_and(|g| !(g.is_finite() && g > 1.0))
            || s.local_max.is_some_and(|m| m < 2)
        {
            return Err(ConfigError::Schedule(s));
        }
        // The rest of what a run records, by the event's ranges.
        c.engine().validate().map_err(ConfigError::Engine)?;
        Ok(c)
    }
}

/// A count as the event records it (beyond `u32`: `u32::MAX`, which validation refuses).
fn count(n: usize) -> u32 {
    u32::try_from(n).unwrap_or(u32::MAX)
}

/// The fit settings a `RunStarted` records (the kernel is the event's own field, the
/// known noise is data set per fit).
fn fit_record(gp: &GpSettings) -> FitSettings {
    let GpSettings {
        kernel: _,
        theta_min,
        theta_max,
        alpha_min,
        alpha_max,
        screened,
        starts,
        iters_max,
        prior,
        variance,
        noise_variance: _,
    } = *gp;
    FitSettings {
        theta_min,
        theta_max,
        alpha_min,
        alpha_max,
        screened: count(screened),
        starts: count(starts),
        iters_max: count(iters_max),
        prior,
        variance,
    }
}

/// The GP settings of recorded fit settings, with `kernel`.
fn fit_settings(fit: &FitSettings, kernel: KernelKind) -> GpSettings {
    GpSettings {
        kernel,
        theta_min: fit.theta_min,
        theta_max: fit.theta_max,
        alpha_min: fit.alpha_min,
        alpha_max: fit.alpha_max,
        screened: fit.screened as usize,
        starts: fit.starts as usize,
        iters_max: fit.iters_max as usize,
        prior: fit.prior,
        variance: fit.variance,
        noise_variance: None,
    }
}

/// The acquisition search settings a `RunStarted` records.
fn search_record(cmaes: &CmaesSettings) -> SearchSettings {
    let CmaesSettings {
        sigma0,
        evals_max,
        restarts,
        tol_x,
        tol_fun,
        popsize,
        screen,
    } = *cmaes;
    SearchSettings {
        sigma0,
        evals_max: count(evals_max),
        restarts: count(restarts),
        tol_x,
        tol_fun,
        popsize: popsize.map(count),
        screen: count(screen),
    }
}

/// The CMA-ES settings of recorded search settings.
fn search_settings(search: &SearchSettings) -> CmaesSettings {
    CmaesSettings {
        sigma0: search.sigma0,
        evals_max: search.evals_max as usize,
        restarts: search.restarts as usize,
        tol_x: search.tol_x,
        tol_fun: search.tol_fun,
        popsize: search.popsize.map(|p| p as usize),
        screen: search.screen as usize,
    }
}

/// The refit schedule a `RunStarted` records.
fn schedule_record(schedule: &ModelSchedule) -> ScheduleSettings {
    let ModelSchedule {
        anchor_growth,
        refine_iters,
        local_max,
    } = *schedule;
    ScheduleSettings {
        anchor_growth,
        refine_iters: count(refine_iters),
        local_max: local_max.map(count),
    }
}

/// The model schedule of a recorded one.
fn schedule_settings(schedule: &ScheduleSettings) -> ModelSchedule {
    ModelSchedule {
        anchor_growth: schedule.anchor_growth,
        refine_iters: schedule.refine_iters as usize,
        local_max: schedule.local_max.map(|m| m as usize),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_compat_selects_the_papers_whole_engine_and_the_default_engrams() {
        let paper = BoConfig::builder(9)
            .infill(InfillKind::EqiPaperCompat)
            .build()
            .unwrap();
        assert_eq!(paper.gp.prior, HyperPrior::Flat);
        assert_eq!(paper.cmaes, CmaesSettings::paper());
        assert_eq!(paper.schedule, ModelSchedule::every_proposal());
        let engram = BoConfig::builder(9).build().unwrap();
        assert_eq!(engram.gp.prior, HyperPrior::DimensionScaled);
        assert_eq!(engram.cmaes.screen, 512);
        assert_eq!(engram.schedule, ModelSchedule::default());
        let bad = BoConfig::builder(9)
            .schedule(ModelSchedule {
                anchor_growth: Some(1.0),
                ..ModelSchedule::default()
            })
            .build();
        assert!(matches!(bad, Err(ConfigError::Schedule(_))));
    }
}
