//! Where the PointNet weights come from. The shipped model travels inside the binary,
//! so a release binary copied anywhere works; a user's model is found by a documented
//! search, and a named model that is missing is an error naming where it looked.

use std::path::{Path, PathBuf};

use anyhow::Context;
use engram_similarity::compare::{Comparer, Method};

/// The weights shipped with Engram (`models/pointnet.safetensors`), built into the binary.
pub const SHIPPED: &[u8] = include_bytes!("../models/pointnet.safetensors");

/// The file name looked for next to the executable and in the data directory.
pub const FILE_NAME: &str = "pointnet.safetensors";

/// Where a model was found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelSource {
    /// A file.
    File(PathBuf),
    /// The weights built into this binary.
    Shipped,
}

/// The model to use: `--model FILE`, else `$ENGRAM_MODEL`, else `pointnet.safetensors`
/// next to the executable, else `DATA/models/pointnet.safetensors`, else the shipped
/// weights. A file named by `--model` or `ENGRAM_MODEL` must exist.
pub fn find(explicit: Option<&Path>, data: &Path) -> anyhow::Result<ModelSource> {
    if let Some(p) = explicit {
        anyhow::ensure!(
            p.is_file(),
            "the PointNet model {} (--model) does not exist",
            p.display()
        );
        return Ok(ModelSource::File(p.to_path_buf()));
    }
    if let Some(p) = std::env::var_os("ENGRAM_MODEL") {
        let p = PathBuf::from(p);
        anyhow::ensure!(
            p.is_file(),
            "the PointNet model {} (ENGRAM_MODEL) does not exist",
            p.display()
        );
        return Ok(ModelSource::File(p));
    }
    let beside_exe = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(|d| d.join(FILE_NAME)));
    let in_data = data.join("models").join(FILE_NAME);
    for candidate in beside_exe.into_iter().chain([in_data]) {
        if candidate.is_file() {
            return Ok(ModelSource::File(candidate));
        }
    }
    Ok(ModelSource::Shipped)
}

/// The path a command that writes a model starts from: the explicit one, or the model
/// found by [`find`] when it is a file.
pub fn path_of(source: &ModelSource) -> Option<&Path> {
    match source {
        ModelSource::File(p) => Some(p),
        ModelSource::Shipped => None,
    }
}

/// A comparer by `method` with the model from `source`.
pub fn comparer(method: Method, source: &ModelSource) -> anyhow::Result<Comparer> {
    match source {
        ModelSource::File(p) => Comparer::new(method, p)
            .with_context(|| format!("loading the PointNet model {}", p.display())),
        ModelSource::Shipped => Comparer::from_bytes(method, SHIPPED, "the shipped model")
            .context("loading the shipped PointNet model"),
    }
}
