//! The TOML file that describes a black box's parameter space.
//!
//! ```toml
//! [[param]]
//! name = "grasp_depth"
//! low = 0.0
//! high = 0.03
//! unit = "m"        # optional
//! ```

use std::path::Path;

use anyhow::Context;
use engram_events::{ParamSpace, ParamSpec};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpaceFile {
    param: Vec<ParamEntry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamEntry {
    name: String,
    low: f64,
    high: f64,
    #[serde(default)]
    unit: String,
}

/// Reads and validates a space file; errors name the file and the offending parameter.
pub fn read(path: &Path) -> anyhow::Result<ParamSpace> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading space file {}", path.display()))?;
    parse(&text).with_context(|| format!("space file {}", path.display()))
}

/// Parses and validates the text of a space file.
pub fn parse(text: &str) -> anyhow::Result<ParamSpace> {
    let file: SpaceFile = toml::from_str(text)?;
    let space = ParamSpace {
        params: file
            .param
            .into_iter()
            .map(|p| ParamSpec {
                name: p.name,
                low: p.low,
                high: p.high,
                unit: p.unit,
            })
            .collect(),
    };
    space.validate()?;
    Ok(space)
}

#[cfg(test)]
mod tests {
    use super::parse;

    fn check_err(text: &str, needle: &str) {
        let err = format!("{:#}", parse(text).unwrap_err());
        assert!(err.contains(needle), "expected {needle:?} in {err:?}");
    }

    #[test]
    fn a_good_file_parses_in_order() {
        let space = parse(
            "[[param]]\nname = \"a\"\nlow = 0\nhigh = 1.5\n[[param]]\nname = \"b\"\nlow = -1.0\nhigh = 1.0\nunit = \"m\"\n",
        );
        let space = space.unwrap();
        assert_eq!(space.dim(), 2);
        assert_eq!(space.params[1].unit, "m");
        assert_eq!(space.params[0].high, 1.5);
    }

    #[test]
    fn bad_files_name_the_problem() {
        check_err(
            "[[param]]\nname = \"a\"\nlow = 2.0\nhigh = 1.0\n",
            "low 2 must be < high 1",
        );
        check_err(
            "[[param]]\nname = \"a\"\nlow = nan\nhigh = 1.0\n",
            "not finite",
        );
        check_err(
            "[[param]]\nname = \"a\"\nlow = 0.0\nhigh = 1.0\n[[param]]\nname = \"a\"\nlow = 0.0\nhigh = 1.0\n",
            "appears twice",
        );
        check_err("[[param]]\nname = \"a\"\nlow = 0.0\n", "high");
        check_err(
            "[[param]]\nname = \"a\"\nlow = 0.0\nhigh = 1.0\nstep = 2\n",
            "step",
        );
        check_err("param = []\n", "empty");
    }
}
