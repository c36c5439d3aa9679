//! Fault injection at length: `cargo bench -p engram-store --bench faults`.
//!
//! Kills a writer process at random moments, damages a byte of a copy of the store after
//! each kill, and checks everything against what was acknowledged (see
//! `tests/common/fault.rs`). `ENGRAM_FAULT_ROUNDS` (default 100) rounds;
//! `ENGRAM_FAULT_SEED` replays a seed. Prints what it saw.

#[path = "../tests/common/mod.rs"]
mod common;

use std::process::Command;

const CHILD_DIR_ENV: &str = "ENGRAM_FAULT_CHILD_DIR";

fn main() {
    if let Some(dir) = std::env::var_os(CHILD_DIR_ENV) {
        common::fault::writer(std::path::Path::new(&dir));
    }
    let rounds = std::env::var("ENGRAM_FAULT_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100);
    let seed = common::fault::seed();
    let dir = tempfile::tempdir().expect("a temporary folder");
    let exe = std::env::current_exe().expect("this bench's path");
    let store_dir = dir.path().join("store-under-test");
    let t = std::time::Instant::now();
    let stats = common::fault::run(dir.path(), seed, rounds, || {
        let mut c = Command::new(&exe);
        c.env(CHILD_DIR_ENV, &store_dir);
        c
    });
    println!(
        "{rounds} rounds in {:.0} s (seed {seed}): {} kills survived with every acknowledged event; \
         {} damaged bytes detected ({} of them salvaged whole), {} harmless; 0 acknowledged events lost silently",
        t.elapsed().as_secs_f64(),
        stats.kills_survived,
        stats.damage_detected,
        stats.salvaged_whole,
        stats.damage_harmless
    );
}
