//! The log: appends, replay, subscription, verification, locking, corruption.

mod common;

use std::time::Duration;

use engram_events::{envelope, Event};
use engram_store::{Store, StoreError};

fn seqs(store: &Store, from: u64) -> Vec<u64> {
    store.read_from(from).map(|r| r.unwrap().seq).collect()
}

#[test]
fn appends_get_contiguous_seqs_and_replay_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let events = common::lifelong_log(1, 3, 5);
    assert_eq!(store.append(&events[0]).unwrap(), 0);
    assert_eq!(
        store.append_batch(&events[1..]).unwrap(),
        1..events.len() as u64
    );
    let replayed: Vec<Event> = store.read_from(0).map(|r| r.unwrap().event).collect();
    assert_eq!(replayed, events);
    assert_eq!(
        seqs(&store, 5),
        (5..events.len() as u64).collect::<Vec<_>>()
    );
    let window: Vec<u64> = store.read_range(2..4).map(|r| r.unwrap().seq).collect();
    assert_eq!(window, [2, 3]);
}

#[test]
fn reopening_continues_the_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let events = common::lifelong_log(2, 1, 3);
    {
        let store = Store::open(dir.path()).unwrap();
        store.append_batch(&events).unwrap();
    }
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.next_seq(), events.len() as u64);
    assert_eq!(store.append(&events[0]).unwrap(), events.len() as u64);
    assert!(store.verify().unwrap().is_ok());
}

#[test]
fn an_invalid_event_is_refused_and_nothing_is_appended() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let mut events = common::lifelong_log(3, 1, 2);
    if let Event::TrialEvaluated(t) = &mut events[9] {
        t.score = Some(f64::NAN);
    } else {
        panic!("event 9 should be a trial");
    }
    let err = store.append_batch(&events).unwrap_err();
    assert!(matches!(err, StoreError::Refused(_)), "{err}");
    assert!(err.to_string().contains("score"), "{err}");
    assert_eq!(store.next_seq(), 0);
    assert_eq!(seqs(&store, 0), Vec::<u64>::new());
}

#[test]
fn a_subscriber_sees_every_committed_event_once_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let events = common::lifelong_log(4, 2, 10);
    let mut sub = store.subscribe(0);
    assert!(sub.poll().unwrap().is_none());
    let writer = {
        let store = store.clone();
        let events = events.clone();
        std::thread::spawn(move || {
            for e in &events {
                store.append(e).unwrap();
            }
        })
    };
    let mut seen = Vec::new();
    while seen.len() < events.len() {
        let record = sub
            .wait(Duration::from_secs(10))
            .unwrap()
            .expect("writer stalled for 10 s");
        seen.push(record);
    }
    writer.join().unwrap();
    assert!(sub.wait(Duration::from_millis(20)).unwrap().is_none());
    assert_eq!(
        seen.iter().map(|r| r.seq).collect::<Vec<_>>(),
        (0..events.len() as u64).collect::<Vec<_>>()
    );
    assert_eq!(
        seen.into_iter().map(|r| r.event).collect::<Vec<_>>(),
        events
    );
}

#[test]
fn a_second_open_of_the_same_directory_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let _first = Store::open(dir.path()).unwrap();
    let err = Store::open(dir.path()).unwrap_err();
    assert!(matches!(err, StoreError::Locked { .. }), "{err}");
    assert!(
        err.to_string().contains("in use by another process"),
        "{err}"
    );
}

/// Writes raw bytes under a key of the log tree, behind the store's back.
fn tamper(dir: &std::path::Path, key: &[u8], value: Option<&[u8]>) {
    let db = sled::open(dir.join("store")).unwrap();
    let log = db.open_tree("log").unwrap();
    match value {
        Some(v) => log.insert(key, v).unwrap(),
        None => log.remove(key).unwrap(),
    };
    db.flush().unwrap();
}

/// A log of single-event appends, so that every record is its own sled key.
fn filled(seed: u64) -> (tempfile::TempDir, usize) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let events = common::lifelong_log(seed, 2, 6);
    for e in &events {
        store.append(e).unwrap();
    }
    (dir, events.len())
}

#[test]
fn verify_names_the_bad_record_inside_a_batch_block() {
    let dir = tempfile::tempdir().unwrap();
    let events = common::lifelong_log(9, 2, 6);
    {
        let store = Store::open(dir.path()).unwrap();
        store.append(&events[0]).unwrap();
        store.append_batch(&events[1..]).unwrap(); // one block: seqs 1..
    }
    let db = sled::open(dir.path().join("store")).unwrap();
    let log = db.open_tree("log").unwrap();
    let mut block = log.get(1u64.to_be_bytes()).unwrap().unwrap().to_vec();
    // Find the start of record 5 inside the block and flip a payload bit there.
    let mut offset = 0;
    for _ in 1..5 {
        offset += envelope::record_len(&block[offset..]).unwrap();
    }
    block[offset + 17] ^= 0x01;
    log.insert(1u64.to_be_bytes(), block).unwrap();
    db.flush().unwrap();
    drop((log, db));
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    let report = store.verify().unwrap();
    assert_eq!(report.good_records, 5);
    assert_eq!(report.first_bad_seq(), Some(5));
    // Records before it, in the same block, still read.
    assert_eq!(store.get(4).unwrap().unwrap().event, events[4]);
    assert!(matches!(
        store.get(5),
        Err(StoreError::Corrupt { seq: 5, .. })
    ));
}

#[test]
fn verify_names_a_bit_flipped_record() {
    let (dir, _) = filled(5);
    let original = {
        let db = sled::open(dir.path().join("store")).unwrap();
        db.open_tree("log")
            .unwrap()
            .get(7u64.to_be_bytes())
            .unwrap()
            .unwrap()
            .to_vec()
    };
    let mut bad = original.clone();
    bad[original.len() / 2] ^= 0x04;
    tamper(dir.path(), &7u64.to_be_bytes(), Some(&bad));
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    let report = store.verify().unwrap();
    assert_eq!(report.good_records, 7);
    assert_eq!(report.first_bad_seq(), Some(7));
    let problem = report.first_problem.unwrap().to_string();
    assert!(
        problem.contains("record 7") && problem.contains("checksum"),
        "{problem}"
    );
    // Reading stops at the bad record with a typed error, never garbage.
    let read: Vec<_> = store.read_from(0).collect();
    assert_eq!(read.len(), 8);
    assert!(matches!(read[7], Err(StoreError::Corrupt { seq: 7, .. })));
    // Catching the memories up reports it too.
    assert!(matches!(
        store.catch_up(),
        Err(StoreError::Corrupt { seq: 7, .. })
    ));
}

#[test]
fn verify_names_a_truncated_and_a_foreign_record() {
    let (dir, _) = filled(6);
    tamper(dir.path(), &3u64.to_be_bytes(), Some(&[1, 3, 1, 0, 9]));
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    let report = store.verify().unwrap();
    assert_eq!(report.first_bad_seq(), Some(3));
    assert!(report
        .first_problem
        .unwrap()
        .to_string()
        .contains("shorter"));
    drop(store);
    // A valid record of another seq, copied in place: its CRC covers its own seq.
    let other = envelope::encode(11, 0, &common::lifelong_log(6, 1, 1)[0]).unwrap();
    tamper(dir.path(), &3u64.to_be_bytes(), Some(&other));
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    assert_eq!(store.verify().unwrap().first_bad_seq(), Some(3));
}

#[test]
fn verify_names_a_gap() {
    let (dir, _) = filled(7);
    tamper(dir.path(), &4u64.to_be_bytes(), None);
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    let report = store.verify().unwrap();
    assert_eq!(report.good_records, 4);
    assert!(matches!(
        report.first_problem,
        Some(StoreError::Gap {
            expected: 4,
            found: 5
        })
    ));
}

#[test]
fn a_corrupt_last_record_stops_the_writer_but_not_the_reader() {
    let (dir, n) = filled(8);
    let last = (n as u64 - 1).to_be_bytes();
    tamper(
        dir.path(),
        &last,
        Some(b"garbage that is long enough to pass"),
    );
    let store = Store::builder(dir.path()).catch_up(false).open().unwrap();
    let err = store.append(&common::lifelong_log(8, 0, 0)[0]).unwrap_err();
    assert!(matches!(err, StoreError::Poisoned(_)), "{err}");
    assert_eq!(store.verify().unwrap().first_bad_seq(), Some(n as u64 - 1));
    assert_eq!(store.read_from(0).filter(|r| r.is_ok()).count(), n - 1);
}

#[test]
fn reopening_right_after_a_drop_is_not_locked() {
    // Regression: under load, sled's flusher thread could still hold the file lock just
    // after the last handle was dropped, and the reopen failed with `Locked`.
    let dir = tempfile::tempdir().unwrap();
    let event = &common::lifelong_log(31, 0, 0)[0];
    for i in 0..30u64 {
        let store = Store::open(dir.path()).unwrap();
        assert_eq!(store.append(event).unwrap(), i);
        drop(store);
    }
}
