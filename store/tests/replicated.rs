//! Records of other cells: each enters the log once, in its origin's order, with its
//! origin kept through every read, snapshot, export and import.

mod common;

use engram_events::{Origin, Phase};
use engram_store::{jsonl, Replicated, Store, StoreError};

fn from(cell: &str, seq: u64, prev: Option<u64>) -> Replicated {
    let mut rng = common::Rng(seq);
    Replicated {
        origin: Origin {
            cell: cell.into(),
            seq,
            recorded_at_us: 1_000 + seq,
        },
        prev,
        event: common::trial(&mut rng, 0, seq as u32, Phase::Infill, 3),
    }
}

#[test]
fn replicated_records_enter_once_in_order_and_gaps_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let own = common::lifelong_log(3, 2, 3);
    store.append_batch(&own).unwrap();
    let a = store
        .append_replicated(&[
            from("b", 0, None),
            from("b", 4, Some(0)),
            from("c", 2, None),
        ])
        .unwrap();
    assert_eq!((a.seqs.end - a.seqs.start, a.duplicates), (3, 0));
    // Delivered again, with one new record: only the new one is appended.
    let again = store
        .append_replicated(&[
            from("b", 0, None),
            from("b", 4, Some(0)),
            from("b", 9, Some(4)),
        ])
        .unwrap();
    assert_eq!(
        (again.seqs.end - again.seqs.start, again.duplicates),
        (1, 2)
    );
    // A record whose predecessor is missing is refused, and nothing of its batch lands.
    let before = store.next_seq();
    let gap = store.append_replicated(&[from("c", 5, Some(2)), from("b", 12, Some(10))]);
    assert!(
        matches!(gap, Err(StoreError::OriginGap { ref cell, held: Some(9), prev: Some(10) }) if cell == "b")
    );
    assert_eq!(store.next_seq(), before);
    let ledger = store.with_memories(|m| m.replication().clone()).unwrap();
    assert_eq!(
        ledger.cell("b").map(|p| (p.last_seq, p.count)),
        Some((9, 3))
    );
    assert_eq!(
        ledger.cell("c").map(|p| (p.last_seq, p.count)),
        Some((2, 1))
    );
    assert_eq!(ledger.own_count(), own.len() as u64);
    // The foreign trials are the fleet's, not runs of this cell.
    store
        .with_memories(|m| {
            assert_eq!(m.episodic().foreign_runs().len(), 2);
            assert_eq!(m.episodic().next_run_id(), 2);
        })
        .unwrap();
    // Reopened, the ledger comes from its snapshot and still refuses the duplicates.
    drop(store);
    let store = Store::open(dir.path()).unwrap();
    let dup = store.append_replicated(&[from("b", 9, Some(4))]).unwrap();
    assert_eq!(dup.duplicates, 1);
    assert!(store.verify().unwrap().is_ok());
    // Export and import keep the origins; importing the fleet's records twice is refused.
    let mut out = Vec::new();
    jsonl::export(&store, 0..store.next_seq(), &mut out).unwrap();
    let text = String::from_utf8(out.clone()).unwrap();
    assert!(text.contains(r#""origin":{"cell":"b","seq":9"#));
    let copy_dir = tempfile::tempdir().unwrap();
    let copy = Store::open(copy_dir.path()).unwrap();
    jsonl::import(&copy, &out[..]).unwrap();
    let records = |s: &Store| -> Vec<_> {
        s.read_from(0)
            .map(|r| r.map(|r| (r.origin, r.event)))
            .collect::<Result<_, _>>()
            .unwrap()
    };
    assert_eq!(records(&copy), records(&store));
    assert_eq!(copy.memories().unwrap(), store.memories().unwrap());
    let foreign_only: Vec<u8> = text
        .lines()
        .filter(|l| l.contains("\"origin\""))
        .flat_map(|l| format!("{l}\n").into_bytes())
        .collect();
    let twice = jsonl::import(&copy, &foreign_only[..]);
    assert!(
        matches!(twice, Err(StoreError::BadLine { .. })),
        "{twice:?}"
    );
}
