//! Arguments shared by several commands: how clouds are compared, and budgets.

use std::path::{Path, PathBuf};

use clap::ValueEnum;
use engram_events::Budget;
use engram_similarity::compare::{Comparer, Method};

use crate::model;

/// How clouds are compared.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// PointNet global features, L2.
    Pointnet,
    /// Chamfer distance.
    Chamfer,
    /// D2 shape distribution, L1.
    D2,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Pointnet => Method::PointNet,
            MethodArg::Chamfer => Method::Chamfer,
            MethodArg::D2 => Method::D2,
        }
    }
}

/// The comparison method and the PointNet weights, for every command that compares parts.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Comparison method.
    #[arg(long, value_enum, default_value_t = MethodArg::Pointnet)]
    pub method: MethodArg,
    /// PointNet weights (default: $ENGRAM_MODEL, then pointnet.safetensors next to the
    /// executable, then DATA/models/pointnet.safetensors, then the model built into
    /// this binary).
    #[arg(long, value_name = "FILE.safetensors")]
    pub model: Option<PathBuf>,
}

impl CompareArgs {
    /// The comparer these arguments ask for, with the model found for the data
    /// directory `data` (see [`model::find`]).
    pub fn comparer(&self, data: &Path) -> anyhow::Result<Comparer> {
        let source = model::find(self.model.as_deref(), data)?;
        model::comparer(self.method.into(), &source)
    }
}

/// Parses a budget split `init,infill,final` (e.g. `18,50,12`), for clap's `value_parser`.
pub fn parse_budget(s: &str) -> Result<Budget, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [init, infill, final_evals] = parts.as_slice() else {
        return Err(format!(
            "expected init,infill,final (e.g. 18,50,12), got {s:?}"
        ));
    };
    let n = |v: &str| v.parse::<u32>().map_err(|e| format!("{v:?}: {e}"));
    Ok(Budget {
        init: n(init)?,
        infill: n(infill)?,
        final_evals: n(final_evals)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_budget_is_three_counts() {
        let b = parse_budget("18, 50,12").expect("a valid budget");
        assert_eq!((b.init, b.infill, b.final_evals), (18, 50, 12));
        assert!(parse_budget("1,2").is_err());
        assert!(parse_budget("1,x,3").is_err());
    }
}
