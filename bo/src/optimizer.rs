//! The ask/tell state machine of one run. Its state is a fold over the run's trials:
//! every proposal is a pure function of the configuration (seed included), the
//! iteration, and the outcomes told before it, so replaying a run's trial events and
//! asking again continues exactly where an interrupted run stopped.

use std::collections::BTreeMap;
use std::sync::Arc;

use engram_events::{Direction, Evaluation, InfillKind, KernelKind, Phase, TrialEvaluated};

use super::acquisition::{Acquisition, Criterion};
use super::cmaes;
use super::config::{BatchStrategy, BoConfig, Recommend};
use super::gp::{Gp, GpError, GpSettings};
use super::lhs::maximin_lhs;
use super::noise::{binomial_variance, Counts};
use super::prior::{data_weight, fit_source, PriorMean};
use super::recommend;
use super::rng::{Purpose, Rng};
use super::schedule::AnchorFit;
use super::warp::{OutputWarp, Warp};

/// What went wrong between the optimiser and its caller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoError {
    /// `tell` for an iteration that was not asked or was told already.
    #[error("trial {0} is not pending")]
    NotPending(u32),
    /// A replayed trial is not the next iteration.
    #[error("replayed trial {got} out of order: expected iteration {expected}")]
    OutOfOrder {
        /// Next iteration.
        expected: u32,
        /// Iteration replayed.
        got: u32,
    },
    /// A replayed trial's phase disagrees with the budget.
    #[error("trial {iteration} has phase {got:?}, the budget says {expected:?}")]
    WrongPhase {
        /// The trial.
        iteration: u32,
        /// Phase from the budget.
        expected: Phase,
        /// Phase recorded.
        got: Phase,
    },
    /// A point of the wrong dimension or outside the unit cube.
    #[error("trial {iteration}: parameters are not a point of [0, 1]^{dim}")]
    BadPoint {
        /// The trial.
        iteration: u32,
        /// The dimension.
        dim: usize,
    },
    /// A score that is NaN or infinite (report a failure instead).
    #[error("trial {iteration}: score {score} is not finite")]
    NotFinite {
        /// The trial.
        iteration: u32,
        /// The score.
        score: f64,
    },
    /// More successes than attempts.
    #[error("trial {iteration}: {successes} successes of {attempts} attempts")]
    BadCounts {
        /// The trial.
        iteration: u32,
        /// Attempts reported.
        attempts: u32,
        /// Successes reported.
        successes: u32,
    },
    /// The surrogate could not be built.
    #[error("surrogate: {0}")]
    Model(#[from] GpError),
}

/// A point to evaluate next.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// Its iteration (0-based position in the run), the id to `tell` with.
    pub iteration: u32,
    /// The phase it belongs to.
    pub phase: Phase,
    /// The point in the unit cube.
    pub unit: Vec<f64>,
}

/// One told trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// Iteration.
    pub iteration: u32,
    /// Phase.
    pub phase: Phase,
    /// Point in the unit cube.
    pub unit: Vec<f64>,
    /// Score, or `None` if the evaluation failed.
    pub score: Option<f64>,
    /// The attempts behind the score, where the evaluator counts them.
    pub counts: Counts,
}

/// The run's successful observations before the final phase, in iteration order: what
/// its models are fitted on.
struct ModelData {
    its: Vec<u32>,
    x: Vec<Vec<f64>>,
    /// Minimisation values.
    y: Vec<f64>,
    counts: Vec<Counts>,
}

/// The run's recommendation: where its [`Recommend`] puts the optimum, with the final
/// model's prediction there.
#[derive(Debug, Clone, PartialEq)]
pub struct Recommendation {
    /// The point.
    pub unit: Vec<f64>,
    /// The model's predicted score there (`None` without a model).
    pub predicted: Option<f64>,
}

/// A fitted model with the points and values it was conditioned on (minimisation values,
/// less the prior mean or warped), and the warp that maps its predictions back.
type ModelOnPoints = (Gp, Vec<Vec<f64>>, Vec<f64>, Warp);

/// The recommendation's model, the points it holds, and its warp.
type FinalModel = (Gp, Vec<Vec<f64>>, Warp);

/// One BO run as an ask/tell state machine.
#[derive(Debug, Clone)]
pub struct Optimizer {
    config: BoConfig,
    design: Vec<Vec<f64>>,
    observations: Vec<Observation>,
    pending: BTreeMap<u32, Vec<f64>>,
    next_iteration: u32,
    recommendation: Option<Recommendation>,
    /// Display only: the best posterior mean of the model behind the latest proposal.
    latest_best_mean: Option<f64>,
    /// Cache of the latest anchor fit (derived from the observations, never state).
    anchor: Option<AnchorFit>,
    /// Cache of the latest proposal model, with the number of observations it was built
    /// from (derived from them, never state): the later proposals of a batch, asked with
    /// nothing told in between, share their first one's model.
    proposal: Option<(usize, ModelOnPoints)>,
    /// The model of the transfer prior's source trials (derived from the configuration).
    source: Option<Arc<Gp>>,
}

impl Optimizer {
    /// A new run: draws the maximin LHS and appends the transferred points to it (or
    /// puts them first), and models the transfer prior's source trials, if any.
    pub fn new(config: BoConfig) -> Optimizer {
        // The builder refused this already; checked again where the arithmetic is.
        assert!(
            config.transferred.len() <= config.budget.init as usize,
            "more transferred points than the initial design holds"
        );
        let n_lhs = config.budget.init as usize - config.transferred.len();
        let mut rng = Rng::stream(config.seed, Purpose::Design, 0);
        let lhs = maximin_lhs(n_lhs, config.dim, &mut rng);
        let mut design = Vec::with_capacity(config.budget.init as usize);
        if config.transferred_first {
            design.extend(config.transferred.iter().cloned());
            design.extend(lhs);
        } else {
            design.extend(lhs);
            design.extend(config.transferred.iter().cloned());
        }
        // A source that cannot be modelled (too few or degenerate trials) lends nothing:
        // the run learns as a cold start does.
        let source = config.prior.as_ref().and_then(|p| {
            let mut rng = Rng::stream(config.seed, Purpose::SourcePrior, 0);
            // The source's values are another run's: not this run's known noise.
            let settings = GpSettings {
                noise_variance: None,
                ..config.gp.clone()
            };
            fit_source(p, &settings, &mut rng).ok().flatten()
        });
        assert_eq!(
            design.len(),
            config.budget.init as usize,
            "design size != budget.init"
        );
        Optimizer {
            config,
            design,
            observations: Vec::new(),
            pending: BTreeMap::new(),
            next_iteration: 0,
            recommendation: None,
            latest_best_mean: None,
            anchor: None,
            proposal: None,
            source,
        }
    }

    /// A run rebuilt from its recorded trials, in log order: the fold that resumes it.
    pub fn resume<'a>(
        config: BoConfig,
        trials: impl IntoIterator<Item = &'a TrialEvaluated>,
    ) -> Result<Optimizer, BoError> {
        let mut opt = Optimizer::new(config);
        for t in trials {
            opt.replay(t)?;
        }
        Ok(opt)
    }

    /// The configuration.
    pub fn config(&self) -> &BoConfig {
        &self.config
    }

    /// The initial design (LHS points, then transferred points; or the reverse).
    pub fn design(&self) -> &[Vec<f64>] {
        &self.design
    }

    /// Every told trial, in the order told.
    pub fn observations(&self) -> &[Observation] {
        &self.observations
    }

    /// The iteration the next `ask` will get.
    pub fn next_iteration(&self) -> u32 {
        self.next_iteration
    }

    /// Proposals asked but not yet told.
    pub fn pending(&self) -> impl Iterator<Item = (u32, &[f64])> {
        self.pending.iter().map(|(i, x)| (*i, x.as_slice()))
    }

    /// The best predicted score of the latest model (for progress displays; not part of
    /// the run's state, so `None` right after a resume until the next model is fitted).
    pub fn best_predicted(&self) -> Option<f64> {
        self.latest_best_mean
    }

    /// Whether every trial of the budget has been told.
    pub fn is_finished(&self) -> bool {
        self.next_iteration >= self.config.budget.total() && self.pending.is_empty()
    }

    /// The phase of iteration `it` under this run's budget.
    pub fn phase_of(&self, it: u32) -> Phase {
        let b = self.config.budget;
        let n_transferred = self.config.transferred.len() as u32;
        if it < b.init && self.config.transferred_first {
            if it < n_transferred {
                Phase::Transfer
            } else {
                Phase::Init
            }
        } else if it < b.init - n_transferred {
            Phase::Init
        } else if it < b.init {
            Phase::Transfer
        } else if it < b.init + b.infill {
            Phase::Infill
        } else {
            Phase::Final
        }
    }

    /// Scores of the final evaluations told so far.
    pub fn final_scores(&self) -> Vec<f64> {
        self.observations
            .iter()
            .filter(|o| o.phase == Phase::Final)
            .filter_map(|o| o.score)
            .collect()
    }

    fn to_min(&self, score: f64) -> f64 {
        match self.config.direction {
            Direction::Maximize => -score,
            Direction::Minimize => score,
        }
    }

    /// Successful observations before the final phase, in iteration order.
    fn model_data(&self) -> ModelData {
        let mut told: Vec<&Observation> = self
            .observations
            .iter()
            .filter(|o| o.phase != Phase::Final && o.score.is_some())
            .collect();
        told.sort_by_key(|o| o.iteration);
        let mut out = ModelData {
            its: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
            counts: Vec::new(),
        };
        for o in told {
            out.its.push(o.iteration);
            out.x.push(o.unit.clone());
            out.y.push(self.to_min(o.score.unwrap_or_default()));
            out.counts.push(o.counts);
        }
        out
    }

    /// What a fit to points `x` with minimisation values `y` (`counts` behind them) and
    /// model values `r` (residuals or warped) works on: the points and model values the
    /// schedule keeps, and the run's GP settings told the noise the kept points' counts
    /// imply where the run uses it (the values unwarped, every one a counted success rate).
    fn kept_fit(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        counts: &[Counts],
        r: &[f64],
    ) -> (Vec<Vec<f64>>, Vec<f64>, GpSettings) {
        let kept = self.config.schedule.keep(x, r);
        let known = self.config.reported_noise() && self.config.warp == OutputWarp::None;
        let noise_variance = known
            .then(|| {
                let (y, counts): (Vec<f64>, Vec<Counts>) =
                    kept.iter().map(|&i| (y[i], counts[i])).unzip();
                binomial_variance(&y, &counts)
            })
            .flatten();
        let settings = GpSettings {
            noise_variance,
            ..self.config.gp.clone()
        };
        let (kx, kr) = kept.iter().map(|&i| (x[i].clone(), r[i])).unzip();
        (kx, kr, settings)
    }

    /// The values a model of data `x`, `y` is fitted on: with a transfer prior (its
    /// weight: similarity × what the data say), the residuals `y − prior(x)`; without
    /// one (no source, or weight 0), `y` through the run's output warp fitted to `y`.
    fn residuals(&self, x: &[Vec<f64>], y: &[f64]) -> (Option<Arc<PriorMean>>, Vec<f64>, Warp) {
        let unwarped = || {
            let warp = Warp::fit(self.config.warp, y);
            (None, y.iter().map(|v| warp.forward(*v)).collect(), warp)
        };
        let (Some(source), Some(config)) = (&self.source, &self.config.prior) else {
            return unwarped();
        };
        let at: Vec<f64> = x.iter().map(|p| source.mean_at(p)).collect();
        let weight = config.similarity_weight * data_weight(&at, y);
        if weight <= 0.0 {
            return unwarped();
        }
        let residuals = y.iter().zip(&at).map(|(v, m)| v - weight * m).collect();
        (
            Some(Arc::new(PriorMean::new(source.clone(), weight))),
            residuals,
            Warp::IDENTITY,
        )
    }

    /// The model of the proposals on the run's `data`, by the run's schedule: a full
    /// fit, or a few steps from the anchor's fit; on the kept points, with the transfer
    /// prior (if any) as its mean. Returns the model, the points it holds and their
    /// residuals from the prior, and whether it was built without drawing from `rng`
    /// (so that asking again on the same data would build the same model, draws
    /// included, and may reuse it).
    fn proposal_model(
        &mut self,
        data: &ModelData,
        rng: &mut Rng,
    ) -> Result<(ModelOnPoints, bool), GpError> {
        let (its, x, y) = (&data.its, &data.x, &data.y);
        let schedule = self.config.schedule;
        let (prior, r, warp) = self.residuals(x, y);
        let (kx, ky, settings) = self.kept_fit(x, y, &data.counts, &r);
        let Some(a) = schedule.anchor(x.len()) else {
            let gp = Gp::fit(&kx, &ky, &settings, rng)?;
            return Ok(((gp.with_prior_mean(prior.clone()), kx, ky, warp), false));
        };
        let cached = self
            .anchor
            .as_ref()
            .filter(|c| c.iterations == its[..a])
            .map(|c| (c.hyper.clone(), c.kernel));
        let (hyper, kernel) = match cached {
            Some(h) => h,
            None => {
                // The anchor's residuals use the prior weight its own prefix gives, so
                // that its fit depends on the prefix alone (a resume refits it the same).
                let (_, pr, _) = self.residuals(&x[..a], &y[..a]);
                let (px, py, prefix) = self.kept_fit(&x[..a], &y[..a], &data.counts[..a], &pr);
                let mut anchor_rng = Rng::stream(self.config.seed, Purpose::AnchorFit, a as u64);
                match Gp::fit(&px, &py, &prefix, &mut anchor_rng) {
                    Ok(gp) => {
                        self.anchor = Some(AnchorFit {
                            iterations: its[..a].to_vec(),
                            hyper: gp.hyper().clone(),
                            kernel: gp.kernel(),
                        });
                        (gp.hyper().clone(), gp.kernel())
                    }
                    // A degenerate prefix (constant scores, say): fit the data in full
                    // rather than fall back to random points until the next anchor.
                    Err(_) => {
                        let gp = Gp::fit(&kx, &ky, &settings, rng)?;
                        return Ok(((gp.with_prior_mean(prior.clone()), kx, ky, warp), false));
                    }
                }
            }
        };
        let settings = settings.with_kernel(kernel.into());
        let gp = Gp::refine(&kx, &ky, &settings, &hyper, schedule.refine_iters)?;
        Ok(((gp.with_prior_mean(prior.clone()), kx, ky, warp), true))
    }

    /// [`Optimizer::proposal_model`], reused while nothing has been told since it was
    /// built without drawing from `rng` (the same model, and the same draws, as building
    /// it again).
    fn proposal_model_cached(
        &mut self,
        data: &ModelData,
        rng: &mut Rng,
    ) -> Result<ModelOnPoints, GpError> {
        let told = self.observations.len();
        if let Some((_, model)) = self.proposal.as_ref().filter(|(n, _)| *n == told) {
            return Ok(model.clone());
        }
        let (model, reusable) = self.proposal_model(data, rng)?;
        self.proposal = reusable.then(|| (told, model.clone()));
        Ok(model)
    }

    /// The next point to evaluate, or `None` once the whole budget has been asked.
    pub fn ask(&mut self) -> Result<Option<Proposal>, BoError> {
        let it = self.next_iteration;
        if it >= self.config.budget.total() {
            return Ok(None);
        }
        let phase = self.phase_of(it);
        let unit = match phase {
            Phase::Init | Phase::Transfer => self.design[it as usize].clone(),
            Phase::Infill => {
                let (unit, best_mean) = self.infill_point(it)?;
                self.latest_best_mean = best_mean.or(self.latest_best_mean);
                unit
            }
            Phase::Final => {
                let rec = self.recommendation()?;
                self.latest_best_mean = rec.predicted.or(self.latest_best_mean);
                rec.unit
            }
        };
        self.pending.insert(it, unit.clone());
        self.next_iteration += 1;
        Ok(Some(Proposal {
            iteration: it,
            phase,
            unit,
        }))
    }

    /// Up to `q` proposals to evaluate at once (fewer at the end of the budget). Infill
    /// points after the first treat the earlier pending ones by the batch strategy.
    pub fn ask_batch(&mut self, q: usize) -> Result<Vec<Proposal>, BoError> {
        let mut out = Vec::with_capacity(q);
        for _ in 0..q {
            match self.ask()? {
                Some(p) => out.push(p),
                None => break,
            }
        }
        Ok(out)
    }

    /// Reports the evaluation of a pending proposal (a failure consumes the iteration
    /// but never reaches the model).
    pub fn tell(&mut self, iteration: u32, evaluation: &Evaluation) -> Result<(), BoError> {
        let counts = match *evaluation {
            Evaluation::Score { score, .. } if !score.is_finite() => {
                return Err(BoError::NotFinite { iteration, score });
            }
            Evaluation::Score {
                attempts,
                successes,
                ..
            } if successes > attempts => {
                return Err(BoError::BadCounts {
                    iteration,
                    attempts,
                    successes,
                });
            }
            Evaluation::Score {
                attempts,
                successes,
                ..
            } => Counts {
                attempts,
                successes,
            },
            Evaluation::Failed(_) => Counts::default(),
        };
        let unit = self
            .pending
            .remove(&iteration)
            .ok_or(BoError::NotPending(iteration))?;
        self.observations.push(Observation {
            iteration,
            phase: self.phase_of(iteration),
            unit,
            score: evaluation.value(),
            counts,
        });
        Ok(())
    }

    /// Folds one recorded trial into the state, as if it had been asked and told.
    pub fn replay(&mut self, trial: &TrialEvaluated) -> Result<(), BoError> {
        let expected = self.next_iteration;
        if trial.iteration != expected || !self.pending.is_empty() {
            return Err(BoError::OutOfOrder {
                expected,
                got: trial.iteration,
            });
        }
        let phase = self.phase_of(expected);
        if trial.phase != phase {
            return Err(BoError::WrongPhase {
                iteration: expected,
                expected: phase,
                got: trial.phase,
            });
        }
        if trial.unit_params.len() != self.config.dim
            || trial.unit_params.iter().any(|v| !(0.0..=1.0).contains(v))
        {
            return Err(BoError::BadPoint {
                iteration: expected,
                dim: self.config.dim,
            });
        }
        if phase == Phase::Final && self.recommendation.is_none() {
            // The recorded final point is authoritative; its prediction comes from the
            // final model, refitted here once per resumed run.
            let predicted = self.predict_at(&trial.unit_params)?;
            self.recommendation = Some(Recommendation {
                unit: trial.unit_params.clone(),
                predicted,
            });
        }
        self.pending.insert(expected, trial.unit_params.clone());
        self.next_iteration += 1;
        self.tell(expected, &trial.evaluation())
    }

    /// The model of the recommendation and the points it holds (all of them up to the
    /// schedule's cap); `None` with fewer than two scored points.
    fn final_model(&self) -> Result<Option<FinalModel>, BoError> {
        self.final_model_on(&self.model_data())
    }

    /// [`Optimizer::final_model`] on the run's `data`.
    fn final_model_on(&self, data: &ModelData) -> Result<Option<FinalModel>, BoError> {
        self.final_fit(data, |_| {})
    }

    /// The second model of [`Recommend::Supported`]: the final model's data fitted with
    /// a squared-exponential kernel by one L-BFGS run from the fit's first start (the
    /// prior's long length-scales under a MAP fit) — the smoothest account of the data,
    /// BoTorch's way of fitting.
    fn smooth_model_on(&self, data: &ModelData) -> Result<Option<FinalModel>, BoError> {
        self.final_fit(data, |s| {
            s.kernel = KernelKind::SquaredExponential;
            s.starts = 1;
            s.screened = 1;
        })
    }

    /// The smooth model's box point, the second opinion of [`Recommend::Supported`]:
    /// `None` at ratio 0 (it could never be taken) or where the smooth fit finds no
    /// factorable model; any other failure is a bug, and surfaces.
    fn smooth_point(
        &self,
        data: &ModelData,
        sd_weight: f64,
        ratio: f64,
    ) -> Result<Option<Vec<f64>>, BoError> {
        if ratio <= 0.0 {
            return Ok(None);
        }
        let smooth = match self.smooth_model_on(data) {
            Err(BoError::Model(GpError::Singular)) => return Ok(None),
            other => other?,
        };
        Ok(smooth.map(|(gp, x, _)| {
            let mut rng = Rng::stream(self.config.seed, Purpose::FinalModel, 1);
            recommend::box_minimum(&gp, &x, sd_weight, &mut rng).0
        }))
    }

    /// A model of the recommendation, its settings the run's changed by `adjust`.
    fn final_fit(
        &self,
        data: &ModelData,
        adjust: impl FnOnce(&mut GpSettings),
    ) -> Result<Option<FinalModel>, BoError> {
        let (x, y) = (&data.x, &data.y);
        if x.len() < 2 {
            return Ok(None);
        }
        let (prior, r, warp) = self.residuals(x, y);
        let (kx, ky, mut settings) = self.kept_fit(x, y, &data.counts, &r);
        adjust(&mut settings);
        let mut rng = Rng::stream(self.config.seed, Purpose::FinalModel, 0);
        let gp = Gp::fit(&kx, &ky, &settings, &mut rng)?;
        Ok(Some((gp.with_prior_mean(prior.clone()), kx, warp)))
    }

    fn predict_at(&self, unit: &[f64]) -> Result<Option<f64>, BoError> {
        Ok(self.final_model()?.map(|(gp, _, warp)| {
            let m = warp.inverse(gp.predict(unit).mean);
            self.to_min(m) // to_min is its own inverse
        }))
    }

    /// The recommended point, fixed once the final phase begins: by the configuration's
    /// [`Recommend`], the evaluated point of best posterior mean (mlrMBO's
    /// `best.predicted`), or the point of the box minimising mean + `sd_weight` · sd that
    /// a local search from there finds (kept only if it beats that point), or that
    /// point unless a smooth model's lies much nearer an evaluation; without a model, the
    /// best observed point. Its prediction is always the run's final model's.
    pub fn recommendation(&mut self) -> Result<Recommendation, BoError> {
        if let Some(r) = &self.recommendation {
            return Ok(r.clone());
        }
        let data = self.model_data();
        let rec = match self.final_model_on(&data)? {
            Some((gp, x, warp)) => {
                let search = || Rng::stream(self.config.seed, Purpose::FinalModel, 1);
                let (unit, m) = match self.config.recommend() {
                    Recommend::Evaluated => recommend::best_evaluated(&gp, &x),
                    Recommend::Box { sd_weight } => {
                        recommend::box_minimum(&gp, &x, sd_weight, &mut search())
                    }
                    Recommend::Supported { sd_weight, ratio } => {
                        let own = recommend::box_minimum(&gp, &x, sd_weight, &mut search());
                        match self.smooth_point(&data, sd_weight, ratio)? {
                            Some(other)
                                if recommend::better_supported(&other, &own.0, &data.x, ratio) =>
                            {
                                // Predicted by the run's model, as on a resume.
                                let m = gp.predict(&other).mean;
                                (other, m)
                            }
                            _ => own,
                        }
                    }
                };
                Recommendation {
                    unit,
                    predicted: Some(self.to_min(warp.inverse(m))),
                }
            }
            None => Recommendation {
                // Without a model: the best observed point, or the design's first.
                unit: data
                    .y
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1.total_cmp(b.1))
                    .map_or_else(
                        || {
                            self.design
                                .first()
                                .cloned()
                                .unwrap_or_else(|| vec![0.5; self.config.dim])
                        },
                        |(i, _)| data.x[i].clone(),
                    ),
                predicted: None,
            },
        };
        if self.next_iteration >= self.config.budget.init + self.config.budget.infill {
            self.recommendation = Some(rec.clone());
        }
        Ok(rec)
    }

    fn criterion(&self) -> Criterion {
        match self.config.infill {
            InfillKind::Eqi => Criterion::Eqi {
                beta: self.config.beta,
                paper_compat: false,
            },
            InfillKind::EqiPaperCompat => Criterion::Eqi {
                beta: self.config.beta,
                paper_compat: true,
            },
            InfillKind::Ei => Criterion::Ei,
            InfillKind::NoisyEi => Criterion::NoisyEi,
            InfillKind::ConfidenceBound => Criterion::ConfidenceBound {
                kappa: self.config.kappa,
            },
        }
    }

    /// Where the criterion's maximiser starts its runs: the best evaluated point alone
    /// (the paper), or the best of `screen` uniform candidates and the evaluated points
    /// ranked by the criterion, one per run.
    fn acquisition_starts(
        &self,
        acquisition: &Acquisition,
        best: Vec<f64>,
        rng: &mut Rng,
    ) -> Vec<Vec<f64>> {
        let screen = self.config.cmaes.screen;
        if screen == 0 {
            return vec![best];
        }
        let d = self.config.dim;
        let mut candidates: Vec<Vec<f64>> = (0..screen)
            .map(|_| (0..d).map(|_| rng.uniform()).collect())
            .collect();
        candidates.push(best);
        let values = acquisition.rank_many(&candidates);
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
        order
            .into_iter()
            .take(self.config.cmaes.restarts + 1)
            .map(|i| candidates[i].clone())
            .collect()
    }

    /// Fits the model, adds pending points by the batch strategy, maximises the
    /// criterion by CMA-ES starting from the best point so far.
    fn infill_point(&mut self, it: u32) -> Result<(Vec<f64>, Option<f64>), BoError> {
        let mut rng = Rng::stream(self.config.seed, Purpose::Proposal, u64::from(it));
        let data = self.model_data();
        let d = self.config.dim;
        if data.x.len() < 2 {
            return Ok(((0..d).map(|_| rng.uniform()).collect(), None));
        }
        let best = data
            .y
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, _)| data.x[i].clone())
            .unwrap_or_else(|| vec![0.5; d]);
        let (mut gp, mut x, mut y, warp) = match self.proposal_model_cached(&data, &mut rng) {
            Ok(model) => model,
            // No usable model (degenerate data): explore at random rather than stop.
            Err(_) => return Ok(((0..d).map(|_| rng.uniform()).collect(), None)),
        };
        let best_mean = gp
            .predict_many(&x)
            .iter()
            .map(|p| p.mean)
            .fold(f64::INFINITY, f64::min);
        if !self.pending.is_empty() {
            // `y` holds residuals from the prior mean: so do the lies.
            let prior = gp.prior_mean().cloned();
            let offset = |p: &[f64]| prior.as_ref().map_or(0.0, |m| m.at(p));
            let y_min = y.iter().copied().fold(f64::INFINITY, f64::min);
            for p in self.pending.values() {
                let lie = match self.config.batch {
                    BatchStrategy::KrigingBeliever => gp.predict(p).mean - offset(p),
                    BatchStrategy::ConstantLiar => y_min,
                };
                x.push(p.clone());
                y.push(lie);
            }
            let settings = self.config.gp.with_kernel(gp.kernel().into());
            gp = Gp::conditioned(&x, &y, &settings, gp.hyper().clone())?;
            gp = gp.with_prior_mean(prior.clone());
        }
        let acquisition = Acquisition::new(&gp, self.criterion(), &x);
        let mut objective = |pop: &[Vec<f64>]| -> Vec<f64> {
            acquisition.rank_many(pop).into_iter().map(|v| -v).collect()
        };
        let lower = vec![0.0; d];
        let upper = vec![1.0; d];
        let starts = self.acquisition_starts(&acquisition, best, &mut rng);
        let result = cmaes::minimize_from(
            &mut objective,
            &starts,
            &lower,
            &upper,
            &self.config.cmaes,
            &mut rng,
        );
        let unit = result.x.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        Ok((unit, Some(self.to_min(warp.inverse(best_mean)))))
    }
}
