//! Fault injection against a model of what was acknowledged, in the spirit of sled's
//! and TigerBeetle's: a seeded loop kills a writer process at a random moment, then
//! damages one random byte of the store (in a copy), reopens, and checks the outcome
//! against what the writer had acknowledged. Shared by the test (a few rounds) and the
//! `faults` bench (many); the seed is printed and accepted back (`ENGRAM_FAULT_SEED`).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use engram_events::Event;
use engram_store::Store;

use super::Rng;

/// The event the writer appends at `seq`: a pure function of `seq`, so every survivor's
/// content can be checked.
pub fn event_at(seq: u64) -> Event {
    let mut rng = Rng(seq);
    super::trial(
        &mut rng,
        seq / 80,
        (seq % 80) as u32,
        engram_events::Phase::Infill,
        9,
    )
}

/// The writer: appends forever (singly, and every fifth time a batch of 16), printing
/// each acknowledged seq on stdout.
pub fn writer(dir: &Path) -> ! {
    let store = Store::open(dir).expect("the writer opens the store");
    let mut n = 0u64;
    loop {
        let next = store.next_seq();
        if n % 5 == 4 {
            let batch: Vec<Event> = (next..next + 16).map(event_at).collect();
            let range = store.append_batch(&batch).expect("append");
            println!("ack {}", range.end - 1);
        } else {
            let seq = store.append(&event_at(next)).expect("append");
            println!("ack {seq}");
        }
        n += 1;
    }
}

/// Rounds on one store before a fresh one (the log grows by up to ~800 events a round).
pub const ROUNDS_PER_STORE: u32 = 8;

/// What the rounds saw.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Stats {
    /// Writers killed; after each, the store reopened with every acknowledged event.
    pub kills_survived: u64,
    /// Damaged copies that opened with every acknowledged event intact (the byte was in
    /// space sled no longer uses).
    pub damage_harmless: u64,
    /// Damaged copies where the damage was reported: open refused it, or verify named
    /// a bad record or missing acknowledged records.
    pub damage_detected: u64,
    /// Of the detected ones, those where salvage still read every acknowledged event.
    pub salvaged_whole: u64,
}

/// The seed to use: `ENGRAM_FAULT_SEED` if set (to replay a failure), else the clock.
pub fn seed() -> u64 {
    std::env::var("ENGRAM_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(1, |d| d.as_nanos() as u64)
        })
}

/// Copies a folder tree (a store, to damage the copy).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// How a store fails to hold what was acknowledged.
#[derive(Debug)]
enum Loss {
    /// A read said so (a corrupt record named).
    Reported(String),
    /// Nothing said so: fewer records, or other content.
    Silent(String),
}

impl std::fmt::Display for Loss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Loss::Reported(e) | Loss::Silent(e) => f.write_str(e),
        }
    }
}

/// Checks that `store` holds every acknowledged event (up to `acked`), each the model's.
fn holds_everything(store: &Store, acked: u64) -> Result<(), Loss> {
    if store.next_seq() <= acked {
        return Err(Loss::Silent(format!(
            "acknowledged {acked} but the log ends at {}",
            store.next_seq()
        )));
    }
    for record in store.read_from(0) {
        let record = record.map_err(|e| Loss::Reported(e.to_string()))?;
        if record.event != event_at(record.seq) {
            return Err(Loss::Silent(format!(
                "seq {} holds another event",
                record.seq
            )));
        }
    }
    Ok(())
}

/// Runs `rounds` rounds in `dir` with `seed`; `child` makes the writer's command.
/// Panics, naming the seed and round, on any acknowledged event lost without a word.
pub fn run(dir: &Path, seed: u64, rounds: u32, child: impl Fn() -> Command) -> Stats {
    println!("fault injection seed {seed} (ENGRAM_FAULT_SEED={seed} replays it)");
    let mut rng = Rng(seed);
    let mut stats = Stats::default();
    let store_dir = dir.join("store-under-test");
    let mut acked_max: Option<u64> = None;
    for round in 0..rounds {
        let here = format!("round {round}, seed {seed}");
        // A fresh store every ROUNDS_PER_STORE rounds keeps each round's cost bounded.
        if round % ROUNDS_PER_STORE == 0 && round > 0 {
            std::fs::remove_dir_all(&store_dir).unwrap();
            acked_max = None;
        }
        let mut writer = child()
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(writer.stdout.take().unwrap()).lines();
        let acks_wanted = 1 + rng.next_u64() % 200;
        let extra_delay = Duration::from_micros(rng.next_u64() % 3_000);
        let (mut acks, started) = (0, Instant::now());
        while acks < acks_wanted && started.elapsed() < Duration::from_secs(60) {
            let Some(Ok(line)) = lines.next() else { break };
            if let Some(seq) = line.strip_prefix("ack ") {
                let seq: u64 = seq.trim().parse().unwrap();
                assert!(
                    acked_max.is_none_or(|m| seq > m),
                    "{here}: acks must increase"
                );
                acked_max = Some(seq);
                acks += 1;
            }
        }
        std::thread::sleep(extra_delay);
        writer.kill().unwrap(); // SIGKILL
                                // Acks printed before the kill but not yet read count as acknowledged too.
        for line in lines.map_while(Result::ok) {
            if let Some(seq) = line.strip_prefix("ack ") {
                acked_max = Some(seq.trim().parse().unwrap());
            }
        }
        writer.wait().unwrap();
        assert!(acks > 0, "{here}: the writer acknowledged nothing");
        let acked = acked_max.unwrap();

        // The kill alone: everything acknowledged is there, gap-free and checksummed.
        {
            let store = Store::open(&store_dir).unwrap_or_else(|e| panic!("{here}: {e}"));
            let report = store.verify().unwrap();
            assert!(report.is_ok(), "{here}: {:?}", report.first_problem);
            holds_everything(&store, acked).unwrap_or_else(|e| panic!("{here}: {e}"));
            let trials = store.with_memories(|m| m.episodic().trial_count()).unwrap();
            assert_eq!(
                trials as u64,
                store.next_seq(),
                "{here}: memories caught up"
            );
        }
        stats.kills_survived += 1;

        // The kill plus one damaged byte, in a copy: reported, or harmless — never a
        // shorter or different log opened as if nothing happened.
        let copy = dir.join(format!("damaged-{round}"));
        copy_dir(&store_dir, &copy);
        let db = copy.join("store").join("db");
        let mut bytes = std::fs::read(&db).unwrap();
        let at = (rng.next_u64() % bytes.len() as u64) as usize;
        bytes[at] ^= 1 << (rng.next_u64() % 8);
        std::fs::write(&db, &bytes).unwrap();
        // Salvage first: opening lets sled's recovery rewrite the damaged file.
        let found = engram_store::salvage::salvage(&copy).unwrap();
        for (seq, record) in &found.records {
            assert_eq!(
                record.event,
                event_at(*seq),
                "{here}: salvage misread {seq}"
            );
        }
        let whole = (0..=acked).all(|s| found.records.contains_key(&s));
        let detected = match Store::open(&copy) {
            Err(_) => true,
            Ok(store) => match store.verify() {
                Err(_) => true,
                Ok(report) if !report.is_ok() => true,
                Ok(_) => match holds_everything(&store, acked) {
                    Ok(()) => false,
                    // A reader was told (a corrupt record named): reported, not silent.
                    Err(Loss::Reported(_)) => true,
                    Err(Loss::Silent(e)) => panic!("{here}: byte {at} damaged silently: {e}"),
                },
            },
        };
        if detected {
            stats.damage_detected += 1;
            if whole {
                stats.salvaged_whole += 1;
            }
        } else {
            stats.damage_harmless += 1;
        }
        let _ = std::fs::remove_dir_all(&copy);
    }
    stats
}
