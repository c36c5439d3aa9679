//! Helpers shared by the end-to-end tests: run the `engram` binary on a data directory.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// Runs `engram --data DATA ARGS…` and returns its output, whatever the exit status.
pub fn engram(data: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_engram"))
        .arg("--data")
        .arg(data)
        .args(args)
        .output()
        .expect("engram runs")
}

/// Runs `engram` and returns its stdout, failing the test (with stderr) if it failed.
pub fn ok(data: &Path, args: &[&str]) -> String {
    let out = engram(data, args);
    assert!(
        out.status.success(),
        "engram {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}
