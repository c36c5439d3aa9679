//! The acknowledged high-water mark: a log that comes back shorter than acknowledged is
//! reported, never quietly reused.

mod common;

use engram_store::{Store, StoreError};

fn fill(dir: &std::path::Path, n: u32) {
    let store = Store::open(dir).unwrap();
    let mut rng = common::Rng(5);
    for i in 0..n {
        store
            .append(&common::trial(
                &mut rng,
                0,
                i,
                engram_events::Phase::Init,
                3,
            ))
            .unwrap();
    }
}

#[test]
fn a_log_shorter_than_acknowledged_is_refused_and_verify_names_the_loss() {
    // Regression: after a crash, one flipped bit made sled drop a suffix of the log;
    // `verify` said "ok: 16 records" though 36 had been acknowledged, and `life` redid
    // the work. Here the suffix is dropped by hand: the log is cut back to its first 16
    // records by a copy made when it held 16, under the mark of the 36-record log.
    let dir = tempfile::tempdir().unwrap();
    let short = dir.path().join("short");
    fill(&short, 16);
    let long = dir.path().join("long");
    common::fault::copy_dir(&short, &long);
    {
        let store = Store::open(&long).unwrap();
        let mut rng = common::Rng(6);
        for i in 16..36 {
            store
                .append(&common::trial(
                    &mut rng,
                    0,
                    i,
                    engram_events::Phase::Init,
                    3,
                ))
                .unwrap();
        }
    }
    std::fs::copy(long.join("acked"), short.join("acked")).unwrap();

    match Store::open(&short) {
        Err(StoreError::Lost {
            acknowledged,
            found,
            lost,
        }) => assert_eq!((acknowledged, found, lost), (36, 16, 20)),
        Err(e) => panic!("expected Lost, got {e}"),
        Ok(s) => panic!(
            "opened a log missing acknowledged records ({} records)",
            s.next_seq()
        ),
    }
    let store = Store::builder(&short).catch_up(false).open().unwrap();
    let report = store.verify().unwrap();
    assert_eq!(report.good_records, 16);
    assert!(
        matches!(
            report.first_problem,
            Some(StoreError::Lost { lost: 20, .. })
        ),
        "{:?}",
        report.first_problem
    );
    // Nothing is appended over the lost seqs.
    let mut rng = common::Rng(7);
    assert!(store
        .append(&common::trial(
            &mut rng,
            0,
            16,
            engram_events::Phase::Init,
            3
        ))
        .is_err());
}

#[test]
fn a_damaged_byte_anywhere_never_opens_as_a_shorter_log() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good");
    fill(&good, 36);
    let db = good.join("store").join("db");
    let len = std::fs::metadata(&db).unwrap().len();
    for k in 1..24u64 {
        let copy = dir.path().join(format!("bad{k}"));
        common::fault::copy_dir(&good, &copy);
        let path = copy.join("store").join("db");
        let mut bytes = std::fs::read(&path).unwrap();
        let at = (len * k / 24) as usize;
        bytes[at] ^= 0x10;
        std::fs::write(&path, &bytes).unwrap();
        if let Ok(store) = Store::open(&copy) {
            assert!(
                store.next_seq() >= 36,
                "byte {at}: opened with {} of 36 acknowledged records",
                store.next_seq()
            );
        }
    }
}

#[test]
fn salvage_reads_what_sled_cannot_and_names_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    fill(dir.path(), 40);
    let expected: Vec<_> = Store::open(dir.path())
        .unwrap()
        .read_from(0)
        .map(Result::unwrap)
        .collect();
    // Wreck the start of sled's file (its header and first pages): sled can no longer
    // be trusted to open it, but records further on are intact.
    let db = dir.path().join("store").join("db");
    let mut bytes = std::fs::read(&db).unwrap();
    for b in bytes.iter_mut().take(64) {
        *b ^= 0xA5;
    }
    std::fs::write(&db, &bytes).unwrap();
    let found = engram_store::salvage::salvage(dir.path()).unwrap();
    assert_eq!(found.acknowledged, Some(40));
    assert!(!found.records.is_empty(), "salvage found nothing");
    for (seq, record) in &found.records {
        assert_eq!(record, &expected[*seq as usize], "seq {seq} salvaged wrong");
    }
    let missing: u64 = found.missing().iter().map(|r| r.end - r.start).sum();
    assert_eq!(found.records.len() as u64 + missing, 40);
}
