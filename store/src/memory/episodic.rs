//! Episodic memory: every trial, grouped by object and run.

use std::collections::BTreeMap;

use bincode::{Decode, Encode};
use engram_events::{Event, Record, RunId, SpaceDigest};

use crate::projection::Projection;

/// One run's place in the log: where it started, its trials, where it finished.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct EpisodicRun {
    /// The object, once the run's `RunStarted` has been seen.
    pub object: Option<String>,
    /// Seq of the `RunStarted` event.
    pub started_seq: Option<u64>,
    /// The digest of the run's parameter space (from `RunStarted`): only a run on the
    /// same space may be resumed by, or lend parameters to, another driver.
    pub space: Option<SpaceDigest>,
    /// The run's experiment arm (from `RunStarted`; empty: none).
    pub arm: String,
    /// Seqs of the run's `TrialEvaluated` events, in log order.
    pub trial_seqs: Vec<u64>,
    /// Seq of the `RunFinished` event, once the run has ended.
    pub finished_seq: Option<u64>,
}

/// Every trial of every run, indexed by run and by object.
///
/// The memory holds sequence numbers, not copies: the trial events themselves stay in
/// the log, which is the only truth (`Store::trials` resolves them). This cell's own
/// runs are keyed by their id; runs replicated from other cells of the fleet by
/// (cell, id), since every cell numbers its runs from 0 — they are never resumed here.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct EpisodicMemory {
    runs: BTreeMap<RunId, EpisodicRun>,
    foreign: BTreeMap<(String, RunId), EpisodicRun>,
}

impl EpisodicMemory {
    /// This cell's own runs, by id.
    pub fn runs(&self) -> &BTreeMap<RunId, EpisodicRun> {
        &self.runs
    }

    /// The runs replicated from other cells, by (cell, run id there).
    pub fn foreign_runs(&self) -> &BTreeMap<(String, RunId), EpisodicRun> {
        &self.foreign
    }

    /// One run.
    pub fn run(&self, run: RunId) -> Option<&EpisodicRun> {
        self.runs.get(&run)
    }

    /// The runs made on `object`, in id order.
    pub fn runs_of<'a>(
        &'a self,
        object: &'a str,
    ) -> impl Iterator<Item = (RunId, &'a EpisodicRun)> {
        self.runs
            .iter()
            .filter(move |(_, r)| r.object.as_deref() == Some(object))
            .map(|(id, r)| (*id, r))
    }

    /// The runs made on `object` in the parameter space `space`, in id order.
    pub fn runs_in<'a>(
        &'a self,
        object: &'a str,
        space: SpaceDigest,
    ) -> impl Iterator<Item = (RunId, &'a EpisodicRun)> {
        self.runs_of(object)
            .filter(move |(_, r)| r.space == Some(space))
    }

    /// The smallest run id not yet used.
    pub fn next_run_id(&self) -> RunId {
        self.runs.keys().next_back().map_or(0, |last| last + 1)
    }

    /// Total number of trials, this cell's and the fleet's.
    pub fn trial_count(&self) -> usize {
        self.runs
            .values()
            .chain(self.foreign.values())
            .map(|r| r.trial_seqs.len())
            .sum()
    }
}

impl Projection for EpisodicMemory {
    const NAME: &'static str = "episodic";
    const VERSION: u32 = 3;

    fn apply(&mut self, record: &Record) {
        let seq = record.seq;
        let Some(id) = record.event.run() else { return };
        let run = match &record.origin {
            None => self.runs.entry(id).or_default(),
            Some(origin) => self.foreign.entry((origin.cell.clone(), id)).or_default(),
        };
        match &record.event {
            Event::RunStarted(e) => {
                run.object = Some(e.object.clone());
                run.started_seq = Some(seq);
                run.space = Some(e.space.digest());
                run.arm = e.arm.clone();
            }
            Event::TrialEvaluated(_) => run.trial_seqs.push(seq),
            Event::RunFinished(e) => {
                run.finished_seq = Some(seq);
                run.object.get_or_insert_with(|| e.object.clone());
            }
            Event::ObjectObserved(_) | Event::EmbeddingComputed(_) => {}
        }
    }
}
