//! Well-formedness of events, checked before an event is appended and after it is decoded.

use crate::engine::{EngineSettings, Recommend};
use crate::event::{
    EmbeddingComputed, Event, ObjectObserved, RunFinished, RunStarted, TrialEvaluated,
    PRIOR_POINTS_MAX,
};
use crate::space::ParamSpace;

/// Longest object, parameter or model name, bytes.
pub const NAME_BYTES_MAX: usize = 256;
/// Most parameters a space may have.
pub const PARAMS_MAX: usize = 64;
/// Most points an `ObjectObserved` cloud may hold.
pub const CLOUD_POINTS_MAX: usize = 1 << 20;
/// Longest embedding vector.
pub const EMBEDDING_DIM_MAX: usize = 1 << 16;
/// Largest run id: ids are given out counting up from 0, so a larger one can only come
/// from outside (an import), and leaves room for `id + 1` never to overflow.
pub const RUN_ID_MAX: u64 = u64::MAX >> 1;
/// Largest score magnitude a trial or a final evaluation may record: beyond it a black
/// box is not reporting a grasp rate or a cost but garbage, and the surrogate's
/// arithmetic (squares, sums) would leave the finite range.
pub const SCORE_ABS_MAX: f64 = 1e12;
/// Largest magnitude of a parameter's bound: the range `high − low` and every physical
/// value stay finite.
pub const BOUND_ABS_MAX: f64 = 1e15;
/// Longest failure reason or abort message, bytes.
const MESSAGE_BYTES_MAX: usize = 4096;

/// What is wrong with an event. Each variant names the offending field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValidationError {
    /// A name is empty or too long.
    #[error("{field}: name must be 1..={NAME_BYTES_MAX} bytes, got {len}")]
    BadName {
        /// The field.
        field: &'static str,
        /// Its length in bytes.
        len: usize,
    },
    /// A number is beyond the magnitude its field allows.
    #[error("{field}: {value:e} is beyond ±{max:e}")]
    OutOfBounds {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// The largest magnitude allowed.
        max: f64,
    },
    /// A name holds a control character (an escape sequence, a newline).
    #[error("{field}: a name may not hold control characters")]
    ControlCharacter {
        /// The field.
        field: &'static str,
    },
    /// A number is NaN or infinite.
    #[error("{field}: value {value} is not finite")]
    NotFinite {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A unit-cube coordinate is outside [0, 1].
    #[error("{field}[{index}] = {value} is outside [0, 1]")]
    OutOfUnitRange {
        /// The field.
        field: &'static str,
        /// The coordinate.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Two vectors that must have the same length do not.
    #[error("{field}: expected {expected} values, got {actual}")]
    WrongLength {
        /// The field.
        field: &'static str,
        /// The required length.
        expected: usize,
        /// The actual length.
        actual: usize,
    },
    /// A collection exceeds its limit.
    #[error("{field}: {len} exceeds the limit of {max}")]
    TooMany {
        /// The field.
        field: &'static str,
        /// Its size.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// A parameter's range is empty or reversed.
    #[error("parameter {name:?}: low {low} must be < high {high}")]
    EmptyRange {
        /// The parameter.
        name: String,
        /// Its low bound.
        low: f64,
        /// Its high bound.
        high: f64,
    },
    /// A setting is outside the range its field allows.
    #[error("{field}: {value} is outside [{low}, {high}]")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// The smallest value allowed.
        low: f64,
        /// The largest value allowed.
        high: f64,
    },
    /// Two parameters share a name.
    #[error("parameter name {0:?} appears twice")]
    DuplicateParam(String),
    /// Score and failure are both set or both missing, or counts are inconsistent.
    #[error("{0}")]
    Inconsistent(&'static str),
}

type Result = std::result::Result<(), ValidationError>;

fn name(field: &'static str, s: &str) -> Result {
    if s.is_empty() || s.len() > NAME_BYTES_MAX {
        return Err(ValidationError::BadName {
            field,
            len: s.len(),
        });
    }
    // Names are printed in tables and used in file names: no escape sequences.
    if s.chars().any(char::is_control) {
        return Err(ValidationError::ControlCharacter { field });
    }
    Ok(())
}

/// Finite and at most `max` in magnitude.
fn bounded(field: &'static str, value: f64, max: f64) -> Result {
    finite(field, value)?;
    if value.abs() > max {
        return Err(ValidationError::OutOfBounds { field, value, max });
    }
    Ok(())
}

fn finite(field: &'static str, value: f64) -> Result {
    if !value.is_finite() {
        return Err(ValidationError::NotFinite { field, value });
    }
    Ok(())
}

fn unit_vector(field: &'static str, values: &[f64], dim: Option<usize>) -> Result {
    if let Some(dim) = dim {
        same_len(field, dim, values.len())?;
    }
    limit(field, values.len(), PARAMS_MAX)?;
    for (index, &value) in values.iter().enumerate() {
        finite(field, value)?;
        if !(0.0..=1.0).contains(&value) {
            return Err(ValidationError::OutOfUnitRange {
                field,
                index,
                value,
            });
        }
    }
    Ok(())
}

fn finite_vector(field: &'static str, values: &[f64], dim: usize) -> Result {
    same_len(field, dim, values.len())?;
    values.iter().try_for_each(|&v| finite(field, v))
}

fn same_len(field: &'static str, expected: usize, actual: usize) -> Result {
    if expected != actual {
        return Err(ValidationError::WrongLength {
            field,
            expected,
            actual,
        });
    }
    Ok(())
}

fn limit(field: &'static str, len: usize, max: usize) -> Result {
    if len > max {
        return Err(ValidationError::TooMany { field, len, max });
    }
    Ok(())
}

/// Finite and within `[low, high]`.
fn within(field: &'static str, value: f64, low: f64, high: f64) -> Result {
    finite(field, value)?;
    if !(low..=high).contains(&value) {
        return Err(ValidationError::OutOfRange {
            field,
            value,
            low,
            high,
        });
    }
    Ok(())
}

/// A count within `[low, high]`.
fn count_within(field: &'static str, value: u32, low: u32, high: u32) -> Result {
    within(field, f64::from(value), f64::from(low), f64::from(high))
}

fn message(field: &'static str, s: &str) -> Result {
    limit(field, s.len(), MESSAGE_BYTES_MAX)
}

impl ParamSpace {
    /// Checks names, ranges and uniqueness of the parameters.
    pub fn validate(&self) -> Result {
        if self.params.is_empty() {
            return Err(ValidationError::Inconsistent("parameter space is empty"));
        }
        limit("space.params", self.params.len(), PARAMS_MAX)?;
        for (i, p) in self.params.iter().enumerate() {
            name("space.params.name", &p.name)?;
            bounded("space.params.low", p.low, BOUND_ABS_MAX)?;
            bounded("space.params.high", p.high, BOUND_ABS_MAX)?;
            if p.low >= p.high {
                return Err(ValidationError::EmptyRange {
                    name: p.name.clone(),
                    low: p.low,
                    high: p.high,
                });
            }
            if self.params[..i].iter().any(|q| q.name == p.name) {
                return Err(ValidationError::DuplicateParam(p.name.clone()));
            }
        }
        Ok(())
    }
}

/// Largest part size an `ObjectObserved` may state, m (far beyond any graspable part).
pub const SIZE_M_MAX: f64 = 1000.0;

impl ObjectObserved {
    fn validate(&self) -> Result {
        name("object", &self.object)?;
        limit("cloud", self.cloud.len(), CLOUD_POINTS_MAX)?;
        for point in &self.cloud {
            for &c in point {
                finite("cloud", f64::from(c))?;
            }
        }
        if let Some(size) = self.size_m {
            finite("size_m", f64::from(size))?;
            if !(size > 0.0 && f64::from(size) <= SIZE_M_MAX) {
                return Err(ValidationError::Inconsistent(
                    "size_m must be positive and at most 1000 m",
                ));
            }
        }
        Ok(())
    }
}

impl RunStarted {
    fn validate(&self) -> Result {
        name("object", &self.object)?;
        self.space.validate()?;
        finite("beta", self.beta)?;
        if !(self.beta > 0.0 && self.beta < 1.0) {
            return Err(ValidationError::Inconsistent("beta must be in (0, 1)"));
        }
        if self.budget.total() == 0 {
            return Err(ValidationError::Inconsistent("budget is empty"));
        }
        if self.parallel == 0 {
            return Err(ValidationError::Inconsistent("parallel must be at least 1"));
        }
        if !self.arm.is_empty() {
            name("arm", &self.arm)?;
        }
        limit(
            "transferred",
            self.transferred.len(),
            self.budget.init as usize,
        )?;
        for t in &self.transferred {
            name("transferred.from_object", &t.from_object)?;
            unit_vector(
                "transferred.unit_params",
                &t.unit_params,
                Some(self.space.dim()),
            )?;
            bounded("transferred.final_mean", t.final_mean, SCORE_ABS_MAX)?;
        }
        if let Some(prior) = &self.prior {
            name("prior.from_object", &prior.from_object)?;
            finite("prior.similarity_weight", prior.similarity_weight)?;
            if !(0.0..=1.0).contains(&prior.similarity_weight) {
                return Err(ValidationError::Inconsistent(
                    "prior.similarity_weight must be in [0, 1]",
                ));
            }
            limit("prior.points", prior.points.len(), PRIOR_POINTS_MAX)?;
            for p in &prior.points {
                unit_vector("prior.unit_params", &p.unit_params, Some(self.space.dim()))?;
                bounded("prior.score", p.score, SCORE_ABS_MAX)?;
            }
        }
        if let Some(engine) = &self.engine {
            engine.validate()?;
        }
        Ok(())
    }
}

impl EngineSettings {
    /// Checks every setting is within the range that keeps a proposal finite and
    /// affordable — at most about 100× the defaults' work — so that a record from
    /// outside, or a corrupt one, is refused by the name of the setting, never run.
    pub fn validate(&self) -> Result {
        within("engine.kappa", self.kappa, 0.0, 100.0)?;
        match self.recommend {
            Recommend::Evaluated => {}
            Recommend::Box { sd_weight } => {
                within("engine.recommend.sd_weight", sd_weight, 0.0, 100.0)?;
            }
            Recommend::Supported { sd_weight, ratio } => {
                within("engine.recommend.sd_weight", sd_weight, 0.0, 100.0)?;
                within("engine.recommend.ratio", ratio, 0.0, 1.0)?;
            }
        }
        let fit = &self.fit;
        within("engine.fit.theta_min", fit.theta_min, 1e-6, 1e3)?;
        // Strictly wider than a point: the fit works on ln θ between the bounds.
        within(
            "engine.fit.theta_max",
            fit.theta_max,
            fit.theta_min * 1.001,
            1e3,
        )?;
        within("engine.fit.alpha_min", fit.alpha_min, 1e-9, 1.0 - 1e-6)?;
        within(
            "engine.fit.alpha_max",
            fit.alpha_max,
            fit.alpha_min + 1e-7,
            1.0 - 1e-12,
        )?;
        count_within("engine.fit.screened", fit.screened, 1, 1_000)?;
        count_within("engine.fit.starts", fit.starts, 1, 64)?;
        count_within("engine.fit.iters_max", fit.iters_max, 0, 1_000)?;
        let search = &self.search;
        within("engine.search.sigma0", search.sigma0, 1e-6, 1.0)?;
        count_within("engine.search.evals_max", search.evals_max, 1, 100_000)?;
        count_within("engine.search.restarts", search.restarts, 0, 20)?;
        within("engine.search.tol_x", search.tol_x, 0.0, 1.0)?;
        within("engine.search.tol_fun", search.tol_fun, 0.0, SCORE_ABS_MAX)?;
        if let Some(popsize) = search.popsize {
            count_within("engine.search.popsize", popsize, 2, 1_000)?;
        }
        count_within("engine.search.screen", search.screen, 0, 65_536)?;
        let schedule = &self.schedule;
        if let Some(growth) = schedule.anchor_growth {
            within("engine.schedule.anchor_growth", growth, 1.0 + 1e-9, 1e3)?;
        }
        count_within(
            "engine.schedule.refine_iters",
            schedule.refine_iters,
            0,
            1_000,
        )?;
        if let Some(local_max) = schedule.local_max {
            count_within("engine.schedule.local_max", local_max, 2, 100_000)?;
        }
        Ok(())
    }
}

impl TrialEvaluated {
    fn validate(&self) -> Result {
        unit_vector("unit_params", &self.unit_params, None)?;
        finite_vector("params", &self.params, self.unit_params.len())?;
        match (&self.score, &self.failure) {
            (Some(score), None) => bounded("score", *score, SCORE_ABS_MAX)?,
            (None, Some(reason)) => message("failure", reason)?,
            _ => {
                return Err(ValidationError::Inconsistent(
                    "a trial has exactly one of score and failure",
                ))
            }
        }
        if self.successes > self.attempts {
            return Err(ValidationError::Inconsistent("successes exceed attempts"));
        }
        Ok(())
    }
}

impl RunFinished {
    fn validate(&self) -> Result {
        name("object", &self.object)?;
        unit_vector("best_unit_params", &self.best_unit_params, None)?;
        finite_vector(
            "best_params",
            &self.best_params,
            self.best_unit_params.len(),
        )?;
        if let Some(p) = self.predicted {
            bounded("predicted", p, SCORE_ABS_MAX)?;
        }
        self.final_scores
            .iter()
            .try_for_each(|&s| bounded("final_scores", s, SCORE_ABS_MAX))?;
        if let crate::Termination::Aborted { reason } = &self.termination {
            message("termination.reason", reason)?;
        }
        Ok(())
    }
}

impl EmbeddingComputed {
    fn validate(&self) -> Result {
        name("object", &self.object)?;
        name("model_id", &self.model_id)?;
        if self.vector.is_empty() {
            return Err(ValidationError::Inconsistent("embedding vector is empty"));
        }
        limit("vector", self.vector.len(), EMBEDDING_DIM_MAX)?;
        self.vector
            .iter()
            .try_for_each(|&v| finite("vector", f64::from(v)))
    }
}

impl Event {
    /// Checks that the event is well-formed: names, finiteness, ranges, lengths, limits.
    ///
    /// The store calls this before appending and the envelope after decoding, so an
    /// ill-formed event never enters or leaves the log.
    pub fn validate(&self) -> Result {
        if let Some(run) = self.run() {
            if run > RUN_ID_MAX {
                return Err(ValidationError::Inconsistent(
                    "run id beyond RUN_ID_MAX (2^63 - 1)",
                ));
            }
        }
        match self {
            Event::ObjectObserved(e) => e.validate(),
            Event::RunStarted(e) => e.validate(),
            Event::TrialEvaluated(e) => e.validate(),
            Event::RunFinished(e) => e.validate(),
            Event::EmbeddingComputed(e) => e.validate(),
        }
    }
}
