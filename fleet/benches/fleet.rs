//! The fleet's figures, two cells on one host through a local `nats-server`:
//! replication lag (p50/p99) at a busy cell's rate and at 100× that, the catch-up of a
//! cell that was away for many events, throughput, and what a fleet adds to a trial.
//!
//! `cargo bench -p engram-fleet --bench fleet` (needs `nats-server`: on PATH, in
//! `$ENGRAM_NATS_SERVER`, or run `cargo test -p engram-fleet` once, which installs one
//! under target/). `ENGRAM_BENCH_EVENTS` sets the catch-up size (default 1 000 000).

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::{Duration, Instant};

use engram_fleet::Replicator;
use engram_store::Store;
use support::*;

fn cpu_seconds() -> f64 {
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes into the struct we own.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Appends at `rate` events/s for `secs`; returns the append latencies (ms).
fn learn(store: &Store, rate: f64, secs: f64, run: u64) -> Vec<f64> {
    let n = (rate * secs) as u32;
    let start = Instant::now();
    let mut latencies = Vec::with_capacity(n as usize);
    for i in 0..n {
        let due = start + Duration::from_secs_f64(f64::from(i) / rate);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let t = Instant::now();
        store.append(&trial(run, i)).unwrap();
        latencies.push(t.elapsed().as_secs_f64() * 1e3);
    }
    latencies.sort_by(f64::total_cmp);
    latencies
}

/// Lag of each of `cell`'s records from its append there to its append here, ms.
fn lags(b: &Store, cell: &str, from_seq: u64) -> Vec<f64> {
    let mut lags: Vec<f64> = b
        .read_from(0)
        .map(|r| r.unwrap())
        .filter_map(|r| {
            let o = r.origin?;
            (o.cell == cell && o.seq >= from_seq)
                .then(|| (r.recorded_at_us as f64 - o.recorded_at_us as f64) / 1e3)
        })
        .collect();
    lags.sort_by(f64::total_cmp);
    lags
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // `ENGRAM_BENCH_NATS_DIR` puts the server's storage elsewhere (another disk, tmpfs).
    let nats_dir = std::env::var_os("ENGRAM_BENCH_NATS_DIR").map(std::path::PathBuf::from);
    let server = server(nats_dir.as_deref().unwrap_or(dir.path()));
    let url = server.url();
    println!(
        "fleet benchmark: two cells on one host, nats-server {}",
        nats_server().display()
    );

    // 1. Lag at a busy cell's rate and at 100×; what the fleet adds to the learning
    // cell's appends (the one step of a trial's orchestration it could slow down):
    // alone, publishing (the other cell on another host), and with the other cell
    // receiving on this host's disk too.
    let a = Store::open(dir.path().join("a")).unwrap();
    let b = Store::open(dir.path().join("b")).unwrap();
    println!("\n| rate (events/s) | events | lag p50 (ms) | lag p99 (ms) | append p50 alone (ms) | publishing (ms) | + receiving cell on this host (ms) | fleet CPU per event (µs) |");
    println!("|---|---|---|---|---|---|---|---|");
    let ra = Replicator::start(config(&url, "cell-a"), a.clone()).unwrap();
    for (run, rate, secs) in [(0u64, 20.0, 15.0), (1, 2000.0, 5.0)] {
        let alone = Store::open(dir.path().join(format!("alone-{run}"))).unwrap();
        let cpu0 = cpu_seconds();
        let base = learn(&alone, rate, secs, run);
        let cpu_alone = cpu_seconds() - cpu0;
        let publishing = learn(&a, rate, secs, 10 + run);
        assert!(ra.wait_in_sync(&a, Duration::from_secs(120)));
        let from = a.next_seq();
        let rb = Replicator::start(config(&url, "cell-b"), b.clone()).unwrap();
        assert!(rb.wait_in_sync(&b, Duration::from_secs(120)));
        let cpu1 = cpu_seconds();
        let with = learn(&a, rate, secs, 20 + run);
        assert!(
            ra.wait_in_sync(&a, Duration::from_secs(120))
                && rb.wait_in_sync(&b, Duration::from_secs(120))
        );
        let cpu_with = cpu_seconds() - cpu1;
        drop(rb);
        let l = lags(&b, "cell-a", from);
        println!(
            "| {rate} | {} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {:.0} |",
            l.len(),
            quantile(&l, 0.5),
            quantile(&l, 0.99),
            quantile(&base, 0.5),
            quantile(&publishing, 0.5),
            quantile(&with, 0.5),
            (cpu_with - cpu_alone).max(0.0) / l.len() as f64 * 1e6
        );
    }
    drop(ra);

    // 2. Catch-up: a cell that was away while another recorded N events.
    let n: u32 = std::env::var("ENGRAM_BENCH_EVENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let c = Store::open(dir.path().join("c")).unwrap();
    let t = Instant::now();
    for chunk in (0..n).collect::<Vec<_>>().chunks(10_000) {
        let events: Vec<_> = chunk.iter().map(|i| trial(7, *i)).collect();
        c.append_batch(&events).unwrap();
    }
    let local = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let rc = Replicator::start(config(&url, "cell-c"), c.clone()).unwrap();
    assert!(rc.wait_in_sync(&c, Duration::from_secs(3600)));
    let publish = t.elapsed().as_secs_f64();
    let d = Store::open(dir.path().join("d")).unwrap();
    let t = Instant::now();
    let rd = Replicator::start(config(&url, "cell-d"), d.clone()).unwrap();
    assert!(rd.wait_in_sync(&d, Duration::from_secs(3600)));
    let catch_up = t.elapsed().as_secs_f64();
    let got = d
        .with_memories(|m| m.replication().cell("cell-c").map_or(0, |p| p.count))
        .unwrap();
    assert_eq!(got, u64::from(n), "every record caught up");
    println!("\n| {n} events | seconds | events/s |");
    println!("|---|---|---|");
    println!(
        "| recorded locally (batches of 10 000) | {local:.1} | {:.0} |",
        f64::from(n) / local
    );
    println!(
        "| published by the cell that recorded them | {publish:.1} | {:.0} |",
        f64::from(n) / publish
    );
    println!(
        "| caught up by a cell that was away (all cells' records) | {catch_up:.1} | {:.0} |",
        (d.next_seq() as f64) / catch_up
    );
    drop((rc, rd));
}
