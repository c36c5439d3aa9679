//! Procedural memory: what worked, per object — the best parameters of each finished run.

use std::collections::BTreeMap;

use bincode::{Decode, Encode};
use engram_events::{Event, Record, RunId, SpaceDigest};

use crate::projection::Projection;

/// The outcome of one finished run: its recommended parameters and how they scored.
#[derive(Debug, Clone, PartialEq, Encode, Decode)]
pub struct ProceduralEntry {
    /// The cell whose run it was, if another cell of the fleet (`None`: this cell).
    pub cell: Option<String>,
    /// The run (its id in that cell).
    pub run: RunId,
    /// Seq of its `RunFinished` event.
    pub seq: u64,
    /// The digest of the run's parameter space: its parameters mean something only to a
    /// run on the same space.
    pub space: Option<SpaceDigest>,
    /// The run's experiment arm (empty: none).
    pub arm: String,
    /// Recommended parameters, unit cube.
    pub best_unit_params: Vec<f64>,
    /// Recommended parameters, physical units.
    pub best_params: Vec<f64>,
    /// The surrogate's prediction at that point.
    pub predicted: Option<f64>,
    /// Mean of the final evaluations.
    pub final_mean: f64,
    /// Sample sd of the final evaluations (`None` with fewer than two).
    pub final_sd: Option<f64>,
    /// Number of final evaluations.
    pub final_count: usize,
}

/// Per object, the entries of its finished runs, best final mean first.
///
/// Runs that ended without final evaluations have no score to rank and are left out.
#[derive(Debug, Clone, PartialEq, Default, Encode, Decode)]
pub struct ProceduralMemory {
    by_object: BTreeMap<String, Vec<ProceduralEntry>>,
    /// Space and arm of every started run, by (cell, run), for its `RunFinished`.
    started: BTreeMap<(Option<String>, RunId), (SpaceDigest, String)>,
}

impl ProceduralMemory {
    /// Objects with at least one ranked run, with their entries.
    pub fn objects(&self) -> &BTreeMap<String, Vec<ProceduralEntry>> {
        &self.by_object
    }

    /// The ranked entries of `object` (best first); empty if it has none.
    pub fn ranked(&self, object: &str) -> &[ProceduralEntry] {
        self.by_object.get(object).map_or(&[], Vec::as_slice)
    }

    /// The ranked entries of `object` from runs on the parameter space `space`.
    pub fn ranked_in(
        &self,
        object: &str,
        space: SpaceDigest,
    ) -> impl Iterator<Item = &ProceduralEntry> {
        self.ranked(object)
            .iter()
            .filter(move |e| e.space == Some(space))
    }
}

impl Projection for ProceduralMemory {
    const NAME: &'static str = "procedural";
    const VERSION: u32 = 3;

    fn apply(&mut self, record: &Record) {
        let (seq, cell) = (record.seq, record.origin.as_ref().map(|o| o.cell.clone()));
        if let Event::RunStarted(e) = &record.event {
            self.started
                .insert((cell, e.run), (e.space.digest(), e.arm.clone()));
            return;
        }
        let Event::RunFinished(e) = &record.event else {
            return;
        };
        let (space, arm) = match self.started.get(&(cell.clone(), e.run)) {
            Some((space, arm)) => (Some(*space), arm.clone()),
            None => (None, String::new()),
        };
        let Some(final_mean) = e.final_mean() else {
            return;
        };
        let entries = self.by_object.entry(e.object.clone()).or_default();
        entries.retain(|x| !(x.run == e.run && x.cell == cell));
        entries.push(ProceduralEntry {
            cell,
            run: e.run,
            seq,
            space,
            arm,
            best_unit_params: e.best_unit_params.clone(),
            best_params: e.best_params.clone(),
            predicted: e.predicted,
            final_mean,
            final_sd: e.final_sd(),
            final_count: e.final_scores.len(),
        });
        entries.sort_by(|a, b| {
            b.final_mean
                .total_cmp(&a.final_mean)
                .then(a.cell.cmp(&b.cell))
                .then(a.run.cmp(&b.run))
        });
    }
}
