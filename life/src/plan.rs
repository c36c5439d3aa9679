//! The plan of a life: its steps, and the configuration of every run it starts.

use engram_events::{
    Budget, Direction, InfillKind, ParamSpace, RunId, RunStarted, TransferPrior, TransferredPoint,
};
use engram_rng::Rng;

/// The built-in sequence: like the paper's A, B, C1, C2, D, D′.
pub const DEFAULT_PARTS: [&str; 6] = [
    "hex-nut",
    "l-bracket",
    "peg",
    "peg-xl",
    "bracket",
    "bracket-vhacd",
];

/// Where an arm's transferred parameter sets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SourceChoice {
    /// The best runs of the most similar known part (the paper's transfer).
    #[default]
    Nearest,
    /// The best runs of the least similar known part: a negative control.
    Farthest,
    /// Random points of the unit cube, seeded by the run: a negative control.
    Random,
}

/// How one group of runs learns: its name in the log and what it does differently.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    /// The label recorded in each run's `RunStarted` (empty: a plain life).
    pub name: String,
    /// Parameter sets placed at the end of the initial design (0: cold start).
    pub transfer_count: usize,
    /// Where they come from.
    pub source: SourceChoice,
    /// Infill criterion.
    pub infill: InfillKind,
    /// Whether the source runs' trials become the prior mean of the run's model
    /// (beyond the paper).
    pub prior: bool,
    /// Whether the transferred sets open the design instead of closing it.
    pub transferred_first: bool,
    /// Only runs of this arm lend (experiments: `cold`, so that every arm draws on the
    /// same source runs whatever ran before it); `None`: every finished run.
    pub from_arm: Option<String>,
}

impl Arm {
    /// The arm of a plain life: no label, transfer of `transfer_count` sets from the
    /// nearest part, EQI.
    pub fn plain(transfer_count: usize) -> Arm {
        Arm {
            name: String::new(),
            transfer_count,
            source: SourceChoice::Nearest,
            infill: InfillKind::Eqi,
            prior: false,
            transferred_first: false,
            from_arm: None,
        }
    }
}

/// One step of a life: this many runs of one part, learned by one arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The part.
    pub part: String,
    /// Runs wanted.
    pub runs: u32,
    /// How they learn.
    pub arm: Arm,
}

/// The configuration every run of a life shares.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// The parameter space.
    pub space: ParamSpace,
    /// Budget split.
    pub budget: Budget,
    /// EQI quantile level β.
    pub beta: f64,
    /// Trials out at once.
    pub parallel: u32,
    /// Seed of the whole life.
    pub seed: u64,
}

impl RunPlan {
    /// The paper's settings on `space`: β = 0.7, one trial at a time (each arm's criterion
    /// brings its kernel: Matérn 3/2 for the paper's EQI).
    pub fn paper(space: ParamSpace, budget: Budget, seed: u64) -> RunPlan {
        RunPlan {
            space,
            budget,
            beta: 0.7,
            parallel: 1,
            seed,
        }
    }

    /// The seed of run `k` of `part`: the same in every arm, so that arm A's run `k`
    /// of a part shares its design and heap seeds with arm B's run `k` (paired runs).
    pub fn run_seed(&self, part: &str, k: u32) -> u64 {
        let name = part.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        Rng::derive(Rng::derive(self.seed, name).next_u64(), u64::from(k)).next_u64()
    }

    /// The first event of run `run`, the `k`-th of `part` in `arm`, with what it took
    /// from a similar part.
    pub fn started(
        &self,
        run: RunId,
        part: &str,
        k: u32,
        arm: &Arm,
        transferred: Vec<TransferredPoint>,
        prior: Option<TransferPrior>,
    ) -> RunStarted {
        let seed = self.run_seed(part, k);
        RunStarted {
            run,
            object: part.to_string(),
            space: self.space.clone(),
            budget: self.budget,
            seed,
            beta: self.beta,
            infill: arm.infill,
            // The kernel `engram optimize` gives the same criterion, as the engine.
            kernel: engram_bo::engine_kernel(arm.infill),
            direction: Direction::Maximize,
            parallel: self.parallel,
            arm: arm.name.clone(),
            heap_seed: RunStarted::default_heap_seed(seed),
            transferred_first: arm.transferred_first && !transferred.is_empty(),
            transferred,
            prior,
            engine: Some(Box::new(engram_bo::default_engine(arm.infill))),
        }
    }
}

/// What a life was asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct LifeConfig {
    /// The steps, in the order the robot meets them.
    pub steps: Vec<Step>,
    /// Count a step's runs by its arm (label), not by part alone: what experiments that
    /// learn one part several ways need.
    pub by_arm: bool,
    /// Every run's configuration.
    pub plan: RunPlan,
    /// Grasp attempts per evaluation.
    pub attempts: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_k_of_a_part_has_the_same_seeds_in_every_arm() {
        let plan = RunPlan::paper(crate::grasp_space(), Budget::PAPER, 9);
        let cold = Arm {
            name: "cold".into(),
            ..Arm::plain(0)
        };
        let warm = Arm {
            name: "transfer".into(),
            ..Arm::plain(3)
        };
        let a = plan.started(4, "peg", 2, &cold, vec![], None);
        let b = plan.started(9, "peg", 2, &warm, vec![], None);
        assert_eq!((a.seed, a.heap_seed), (b.seed, b.heap_seed));
        assert_ne!(a.seed, plan.started(5, "peg", 3, &cold, vec![], None).seed);
        assert_ne!(
            a.seed,
            plan.started(5, "hex-nut", 2, &cold, vec![], None).seed
        );
        assert_eq!((a.arm.as_str(), b.arm.as_str()), ("cold", "transfer"));
    }
}
