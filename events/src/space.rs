//! The parameter space of a run and its evaluation budget.

use bincode::{Decode, Encode};
use serde::{Deserialize, Serialize};

/// One continuous parameter of the black box: its name, physical range and unit.
///
/// The optimiser works in the unit cube; `low`/`high` map a unit value `u` to the
/// physical value `low + u * (high - low)` that the robot receives.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct ParamSpec {
    /// Name, unique within its space (e.g. `grasp_depth`).
    pub name: String,
    /// Physical value at unit 0.
    pub low: f64,
    /// Physical value at unit 1; strictly greater than `low`.
    pub high: f64,
    /// Unit of the physical value (e.g. `m`, `deg`, or empty).
    #[serde(default)]
    pub unit: String,
}

/// An ordered list of parameters: the coordinates of every parameter vector of a run.
#[derive(Debug, Clone, PartialEq, Encode, Decode, Serialize, Deserialize)]
pub struct ParamSpace {
    /// The parameters, in the order of every parameter vector.
    pub params: Vec<ParamSpec>,
}

impl ParamSpace {
    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.params.len()
    }

    /// Maps a unit-cube point to physical values (no clamping: validate first).
    pub fn to_physical(&self, unit: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(unit)
            .map(|(p, u)| p.low + u * (p.high - p.low))
            .collect()
    }

    /// A 64-bit FNV-1a digest of the names and bounds, in order (units are labels and
    /// do not enter): two runs can share parameters, by transfer or resumption, exactly
    /// when their spaces have the same digest.
    pub fn digest(&self) -> SpaceDigest {
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for b in bytes {
                hash ^= u64::from(*b);
                hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(&(self.params.len() as u64).to_le_bytes());
        for p in &self.params {
            eat(&(p.name.len() as u64).to_le_bytes());
            eat(p.name.as_bytes());
            eat(&p.low.to_bits().to_le_bytes());
            eat(&p.high.to_bits().to_le_bytes());
        }
        SpaceDigest(hash)
    }

    /// Maps physical values back to the unit cube.
    pub fn to_unit(&self, physical: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(physical)
            .map(|(p, x)| (x - p.low) / (p.high - p.low))
            .collect()
    }
}

/// The identity of a parameter space ([`ParamSpace::digest`]): what the memories match
/// runs on when one run's parameters are to be used by another.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Encode, Decode, Serialize, Deserialize,
)]
pub struct SpaceDigest(pub u64);

impl std::fmt::Display for SpaceDigest {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}

/// How the evaluations of one run are split between its phases.
///
/// The paper's simulated runs use 18 / 50 / 12: an 18-point initial design, 50 infill
/// evaluations chosen by the acquisition function, then 12 evaluations of the best
/// predicted point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Encode, Decode, Serialize, Deserialize)]
pub struct Budget {
    /// Size of the initial design, transferred points included.
    pub init: u32,
    /// Number of infill evaluations.
    pub infill: u32,
    /// Number of final evaluations of the best predicted point.
    #[serde(rename = "final")]
    pub final_evals: u32,
}

impl Budget {
    /// The paper's budget: 18 / 50 / 12.
    pub const PAPER: Budget = Budget {
        init: 18,
        infill: 50,
        final_evals: 12,
    };

    /// Total number of evaluations.
    pub fn total(&self) -> u32 {
        self.init
            .saturating_add(self.infill)
            .saturating_add(self.final_evals)
    }
}
