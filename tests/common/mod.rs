//! Helpers shared by the end-to-end tests: run the `engram` binary on a data directory.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU64, Ordering};

/// A bus domain of its own for each call, so tests running side by side never see each
/// other's actors (tests that need two processes on one bus pass `--bus-domain`).
pub fn fresh_domain() -> String {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    format!(
        "test{}x{}",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    )
}

/// `engram` on a data directory, in a fresh bus domain.
pub fn command(data: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_engram"));
    c.env("ENGRAM_BUS_DOMAIN", fresh_domain())
        .arg("--data")
        .arg(data);
    c
}

/// Runs `engram --data DATA ARGS…` and returns its output, whatever the exit status.
pub fn engram(data: &Path, args: &[&str]) -> Output {
    command(data).args(args).output().expect("engram runs")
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
