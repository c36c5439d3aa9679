//! Crash test: a writer process is killed with SIGKILL at random moments; every event it
//! acknowledged must survive, and the log must be a gap-free, checksummed prefix.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use engram_store::Store;

const CHILD_DIR_ENV: &str = "ENGRAM_CRASH_CHILD_DIR";

/// Not a test: the writer process of the fault-injection test.
#[test]
#[ignore = "child process of the crash test; run by it"]
fn crash_child_writer() {
    let dir = std::env::var_os(CHILD_DIR_ENV).expect("run by the crash test");
    common::fault::writer(std::path::Path::new(&dir));
}

/// Kills a writer at random moments; after each kill every acknowledged event is there;
/// a copy with one damaged byte is reported or intact, never silently shorter. A few
/// rounds here (`ENGRAM_FAULT_ROUNDS`, default 4); many in `cargo bench -p engram-store
/// --bench faults`. `ENGRAM_FAULT_SEED` replays a failing seed.
#[test]
fn killed_writers_and_damaged_bytes_lose_no_acknowledged_event_silently() {
    let seed = common::fault::seed();
    let rounds = std::env::var("ENGRAM_FAULT_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let dir = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let store_dir = dir.path().join("store-under-test");
    let stats = common::fault::run(dir.path(), seed, rounds, || {
        let mut c = Command::new(&exe);
        c.args([
            "--ignored",
            "--exact",
            "crash_child_writer",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_DIR_ENV, &store_dir);
        c
    });
    println!("{stats:?}");
    assert_eq!(stats.kills_survived, u64::from(rounds));
}

/// Not a test: holds the store open until killed, for the lock test.
#[test]
#[ignore = "child process of the lock test; run by it"]
fn lock_child_holder() {
    let dir = std::env::var_os(CHILD_DIR_ENV).expect("run by the lock test");
    let _store = Store::open(dir).unwrap();
    println!("open");
    std::thread::sleep(Duration::from_secs(60));
}

#[test]
fn a_second_process_gets_a_clear_error_and_the_lock_dies_with_its_holder() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "lock_child_holder",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_DIR_ENV, dir.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    assert!(
        lines.any(|l| l.is_ok_and(|l| l.contains("open"))),
        "holder did not start"
    );
    let err = Store::open(dir.path()).unwrap_err();
    assert!(
        matches!(err, engram_store::StoreError::Locked { .. }),
        "{err}"
    );
    child.kill().unwrap();
    child.wait().unwrap();
    // The lock is released with the dead process: the store opens and is intact.
    let store = Store::open(dir.path()).unwrap();
    assert!(store.verify().unwrap().is_ok());
}
