//! Crash test: a writer process is killed with SIGKILL at random moments; every event it
//! acknowledged must survive, and the log must be a gap-free, checksummed prefix.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use engram_events::Event;
use engram_store::Store;

const CHILD_DIR_ENV: &str = "ENGRAM_CRASH_CHILD_DIR";

/// The event the writer appends at `seq`: a pure function of `seq`, so the parent can
/// check every survivor's content.
fn event_at(seq: u64) -> Event {
    let mut rng = common::Rng(seq);
    common::trial(
        &mut rng,
        seq / 80,
        (seq % 80) as u32,
        engram_events::Phase::Infill,
        9,
    )
}

/// Not a test: the child process of `killed_writers_lose_no_acknowledged_event`.
/// Appends forever (singly and in batches), printing each acknowledged seq.
#[test]
#[ignore = "child process of the crash test; run by it"]
fn crash_child_writer() {
    let dir = std::env::var_os(CHILD_DIR_ENV).expect("run by the crash test");
    let store = Store::open(dir).unwrap();
    let mut n = 0u64;
    loop {
        let next = store.next_seq();
        if n % 5 == 4 {
            let batch: Vec<Event> = (next..next + 16).map(event_at).collect();
            let range = store.append_batch(&batch).unwrap();
            println!("ack {}", range.end - 1);
        } else {
            let seq = store.append(&event_at(next)).unwrap();
            println!("ack {seq}");
        }
        n += 1;
    }
}

#[test]
fn killed_writers_lose_no_acknowledged_event() {
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    println!("crash test seed {seed}");
    let mut rng = common::Rng(seed);
    let dir = tempfile::tempdir().unwrap();
    let exe = std::env::current_exe().unwrap();
    let mut acked_max: Option<u64> = None;
    for round in 0..6 {
        let mut child = Command::new(&exe)
            .args([
                "--ignored",
                "--exact",
                "crash_child_writer",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_DIR_ENV, dir.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let acks_wanted = 1 + rng.next_u64() % 200;
        let extra_delay = Duration::from_micros(rng.next_u64() % 3_000);
        let mut acks = 0;
        let started = Instant::now();
        let mut lines = BufReader::new(stdout).lines();
        while acks < acks_wanted && started.elapsed() < Duration::from_secs(60) {
            let Some(Ok(line)) = lines.next() else { break };
            if let Some(seq) = line.strip_prefix("ack ") {
                let seq: u64 = seq.trim().parse().unwrap();
                assert!(acked_max.is_none_or(|m| seq > m), "acks must increase");
                acked_max = Some(seq);
                acks += 1;
            }
        }
        std::thread::sleep(extra_delay);
        child.kill().unwrap(); // SIGKILL on Unix
                               // Acks printed before the kill but not yet read still count as acknowledged.
        for line in lines.map_while(Result::ok) {
            if let Some(seq) = line.strip_prefix("ack ") {
                acked_max = Some(seq.trim().parse().unwrap());
            }
        }
        child.wait().unwrap();
        assert!(
            acks > 0,
            "round {round}: the writer acknowledged nothing (seed {seed})"
        );

        let store = Store::open(dir.path()).unwrap();
        let report = store.verify().unwrap();
        assert!(
            report.is_ok(),
            "round {round} seed {seed}: {:?}",
            report.first_problem
        );
        let acked = acked_max.unwrap();
        assert!(
            store.next_seq() > acked,
            "round {round} seed {seed}: acknowledged {acked} but the log ends at {}",
            store.next_seq()
        );
        for record in store.read_from(0) {
            let record = record.unwrap();
            assert_eq!(
                record.event,
                event_at(record.seq),
                "seq {} (seed {seed})",
                record.seq
            );
        }
        // Memories catch up over whatever the crash left behind.
        let trials = store.with_memories(|m| m.episodic().trial_count()).unwrap();
        assert_eq!(trials as u64, store.next_seq());
    }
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
