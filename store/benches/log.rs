//! Store benchmark: append throughput, replay, projection rebuild, bytes on disk.
//!
//! `cargo bench -p engram-store --bench log` (release). Prints medians over repetitions.
//! Set `ENGRAM_BENCH_EVENTS` to change the size of the replay log (default 1 000 000).

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use engram_events::{envelope, Event, Phase};
use engram_store::Store;

fn median(mut samples: Vec<Duration>) -> Duration {
    samples.sort();
    samples[samples.len() / 2]
}

fn trials(n: u64, seed: u64) -> Vec<Event> {
    let mut rng = common::Rng(seed);
    (0..n)
        .map(|i| common::trial(&mut rng, i / 80, (i % 80) as u32, Phase::Infill, 9))
        .collect()
}

/// (apparent bytes, allocated bytes) of the files under `path`.
fn dir_bytes(path: &std::path::Path) -> (u64, u64) {
    use std::os::unix::fs::MetadataExt;
    let mut total = (0, 0);
    let mut stack = vec![path.to_path_buf()];
    while let Some(p) = stack.pop() {
        for entry in std::fs::read_dir(&p).into_iter().flatten().flatten() {
            let meta = entry.metadata().unwrap();
            if meta.is_dir() {
                stack.push(entry.path());
            } else {
                total.0 += meta.len();
                total.1 += meta.blocks() * 512;
            }
        }
    }
    total
}

fn main() {
    let big: u64 = std::env::var("ENGRAM_BENCH_EVENTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let sample = trials(1, 0);
    let record_bytes = envelope::encode(0, 0, &sample[0]).unwrap().len();
    println!("trial event record: {record_bytes} bytes (9 parameters, unit + physical)");

    // Batched appends: 200 000 events in batches of 1 000, one flush per batch.
    let events = trials(200_000, 1);
    let mut runs = Vec::new();
    for _ in 0..5 {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let t = Instant::now();
        for chunk in events.chunks(1_000) {
            store.append_batch(chunk).unwrap();
        }
        runs.push(t.elapsed());
    }
    let m = median(runs);
    println!(
        "append_batch (1 000/flush): median {:.0} events/s ({:.2} µs/event, 5 runs of 200 000)",
        events.len() as f64 / m.as_secs_f64(),
        m.as_secs_f64() * 1e6 / events.len() as f64
    );

    // One flush per event.
    let single = &events[..2_000];
    let mut runs = Vec::new();
    for _ in 0..5 {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let t = Instant::now();
        for e in single {
            store.append(e).unwrap();
        }
        runs.push(t.elapsed());
    }
    let m = median(runs);
    println!(
        "append (flush per event):   median {:.0} events/s ({:.1} µs/event, 5 runs of 2 000)",
        single.len() as f64 / m.as_secs_f64(),
        m.as_secs_f64() * 1e6 / single.len() as f64
    );

    // A big log: replay and rebuild.
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let mut runs_started = common::lifelong_log(7, 0, 0);
    store.append_batch(&runs_started).unwrap();
    runs_started.clear();
    let events = trials(big, 2);
    for chunk in events.chunks(10_000) {
        store.append_batch(chunk).unwrap();
    }
    drop(events);
    store.flush().unwrap();
    let n = store.next_seq();
    let (apparent, allocated) = dir_bytes(dir.path());
    println!(
        "bytes on disk: {:.0} per event allocated, {:.0} apparent ({} events, {:.1} MiB allocated)",
        allocated as f64 / n as f64,
        apparent as f64 / n as f64,
        n,
        allocated as f64 / (1 << 20) as f64
    );
    let mut runs = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let mut count = 0u64;
        for record in store.read_from(0) {
            std::hint::black_box(record.unwrap());
            count += 1;
        }
        assert_eq!(count, n);
        runs.push(t.elapsed());
    }
    println!(
        "replay + decode + validate {n} events: median {:.3} s (3 runs)",
        median(runs).as_secs_f64()
    );
    let mut runs = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        store.rebuild_memories().unwrap();
        runs.push(t.elapsed());
    }
    println!(
        "rebuild all three memories from {n} events: median {:.3} s (3 runs)",
        median(runs).as_secs_f64()
    );
    let t = Instant::now();
    let report = store.verify().unwrap();
    assert!(report.is_ok());
    println!("verify {n} events: {:.3} s", t.elapsed().as_secs_f64());
    drop(store);
    let t = Instant::now();
    let store = Store::open(dir.path()).unwrap();
    println!(
        "reopen with caught-up memories: {:.3} s ({} trials indexed)",
        t.elapsed().as_secs_f64(),
        store.with_memories(|m| m.episodic().trial_count()).unwrap()
    );
}
