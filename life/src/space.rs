//! The parameter space of the simulated cell's grasp pipeline.

use engram_events::{ParamSpace, ParamSpec};
use engram_sim::pipeline::PARAMS;

/// The grasp pipeline's 9 parameters, in the pipeline's order.
pub fn grasp_space() -> ParamSpace {
    ParamSpace {
        params: PARAMS
            .iter()
            .map(|p| ParamSpec {
                name: p.name.into(),
                low: p.low,
                high: p.high,
                unit: p.unit.into(),
            })
            .collect(),
    }
}
