//! Replication between cells through a real `nats-server` on 127.0.0.1: exactly once,
//! in origin order, through a server crash, with foreign and malformed messages refused.

#[path = "../../store/tests/common/mod.rs"]
mod store_common;
mod support;

use std::time::Duration;

use engram_events::Event;
use engram_fleet::Replicator;
use engram_store::Store;
use support::*;

const SYNC: Duration = Duration::from_secs(60);

#[test]
fn two_cells_exchange_their_logs_and_the_memories_fold_both() {
    let dir = tempfile::tempdir().unwrap();
    let server = server(dir.path());
    let a = Store::open(dir.path().join("a")).unwrap();
    let b = Store::open(dir.path().join("b")).unwrap();
    // Both learned the same parts offline, with overlapping run ids (each counts from 0).
    a.append_batch(&store_common::lifelong_log(1, 3, 6))
        .unwrap();
    b.append_batch(&store_common::lifelong_log(2, 2, 5))
        .unwrap();
    let ra = Replicator::start(config(&server.url(), "cell-a"), a.clone()).unwrap();
    let rb = Replicator::start(config(&server.url(), "cell-b"), b.clone()).unwrap();
    assert!(ra.wait_in_sync(&a, SYNC) && rb.wait_in_sync(&b, SYNC));
    // Learning goes on while replicating.
    for i in 0..40 {
        a.append(&trial(0, 100 + i)).unwrap();
        if i % 3 == 0 {
            b.append(&trial(1, 100 + i)).unwrap();
        }
    }
    assert!(ra.wait_in_sync(&a, SYNC) && rb.wait_in_sync(&b, SYNC));
    assert!(rb.wait_in_sync(&b, SYNC) && ra.wait_in_sync(&a, SYNC));
    assert_replicated(&a, "cell-a", &b);
    assert_replicated(&b, "cell-b", &a);
    // The memories: runs of both cells, kept apart by cell; no conflict on shared parts.
    b.with_memories(|m| {
        let own: usize = m
            .procedural()
            .objects()
            .values()
            .flatten()
            .filter(|e| e.cell.is_none())
            .count();
        let foreign: usize = m
            .procedural()
            .objects()
            .values()
            .flatten()
            .filter(|e| e.cell.as_deref() == Some("cell-a"))
            .count();
        assert_eq!((own, foreign), (2, 3));
        assert_eq!(m.episodic().runs().len(), 2, "b's own runs");
        assert_eq!(
            m.episodic().foreign_runs().len(),
            3,
            "a's runs, keyed by cell"
        );
        assert_eq!(
            m.episodic().next_run_id(),
            2,
            "foreign runs never take b's run ids"
        );
        assert_eq!(
            m.replication().cell("cell-a").unwrap().count,
            own_events(&a).len() as u64
        );
    })
    .unwrap();
    // Both know the peg by different clouds: each keeps its own observation.
    let own_digest = |s: &Store| {
        s.read_from(0)
            .map(|r| r.unwrap())
            .find_map(|r| match (r.origin, r.event) {
                (None, Event::ObjectObserved(o)) if o.object == "peg" => Some(o.cloud_digest),
                _ => None,
            })
    };
    for s in [&a, &b] {
        let known = s
            .with_memories(|m| m.semantic().object("peg").unwrap().cloud_digest)
            .unwrap();
        assert_eq!(
            known,
            own_digest(s),
            "a cell's own view of a part is not replaced"
        );
    }
    assert_ne!(own_digest(&a), own_digest(&b));
    // Rebuilding the memories from seq 0 gives the same state as following the log.
    let live = b.memories().unwrap();
    b.rebuild_memories().unwrap();
    assert_eq!(b.memories().unwrap(), live);
    let (sa, sb) = (ra.stop().unwrap(), rb.stop().unwrap());
    assert_eq!(sa.refused + sb.refused + sa.gaps + sb.gaps, 0);
}

#[test]
fn a_server_crash_during_learning_loses_and_duplicates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = server(dir.path());
    let a = Store::open(dir.path().join("a")).unwrap();
    let b = Store::open(dir.path().join("b")).unwrap();
    let ra = Replicator::start(config(&server.url(), "cell-a"), a.clone()).unwrap();
    let rb = Replicator::start(config(&server.url(), "cell-b"), b.clone()).unwrap();
    for i in 0..200u32 {
        a.append(&trial(0, i)).unwrap();
        b.append(&trial(0, i)).unwrap();
        if i == 60 {
            server.kill();
        }
        if i == 140 {
            server.restart().unwrap();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Both cells learned on while the server was down: nothing was lost locally.
    assert_eq!(own_events(&a).len(), 200);
    assert!(ra.wait_in_sync(&a, SYNC) && rb.wait_in_sync(&b, SYNC));
    assert!(rb.wait_in_sync(&b, SYNC) && ra.wait_in_sync(&a, SYNC));
    assert_replicated(&a, "cell-a", &b);
    assert_replicated(&b, "cell-b", &a);
    ra.stop().unwrap();
    rb.stop().unwrap();
}

#[test]
fn a_replicator_restarted_many_times_receives_each_record_once() {
    let dir = tempfile::tempdir().unwrap();
    let server = server(dir.path());
    let a = Store::open(dir.path().join("a")).unwrap();
    let events: Vec<Event> = (0..3000).map(|i| trial(0, i)).collect();
    a.append_batch(&events).unwrap();
    let ra = Replicator::start(config(&server.url(), "cell-a"), a.clone()).unwrap();
    assert!(ra.wait_in_sync(&a, SYNC));
    let b_dir = dir.path().join("b");
    // Stop b's replicator at arbitrary moments mid-catch-up (its acks lag its appends),
    // reopening its store each time: the duplicates it is sent again are skipped.
    for pause in [5u64, 20, 40, 80] {
        let b = Store::open(&b_dir).unwrap();
        let rb = Replicator::start(config(&server.url(), "cell-b"), b.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(pause));
        drop(rb);
    }
    let b = Store::open(&b_dir).unwrap();
    let rb = Replicator::start(config(&server.url(), "cell-b"), b.clone()).unwrap();
    assert!(rb.wait_in_sync(&b, SYNC));
    assert_replicated(&a, "cell-a", &b);
    drop(ra);
}

#[test]
fn malformed_and_oversized_messages_are_refused_and_the_cell_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let server = server(dir.path());
    let a = Store::open(dir.path().join("a")).unwrap();
    let b = Store::open(dir.path().join("b")).unwrap();
    a.append_batch(&[trial(0, 0), trial(0, 1)]).unwrap();
    let ra = Replicator::start(config(&server.url(), "cell-a"), a.clone()).unwrap();
    assert!(ra.wait_in_sync(&a, SYNC));
    // An intruder publishes garbage, a lie about its cell and an oversized payload.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let client = async_nats::connect(server.url()).await.unwrap();
        let js = async_nats::jetstream::new(client);
        js.publish("engram.lab.events.evil", "not a record".into())
            .await
            .unwrap()
            .await
            .unwrap();
        let mut headers = async_nats::HeaderMap::new();
        headers.insert("Engram-Cell", "cell-a");
        headers.insert("Engram-Seq", "99");
        headers.insert("Engram-Prev", "1");
        js.publish_with_headers("engram.lab.events.evil", headers, vec![1u8; 64].into())
            .await
            .unwrap()
            .await
            .unwrap();
        // A valid record of a cell whose predecessor (seq 3) never comes: it waits, then
        // is accepted with a hole, so one missing record cannot stop the cell.
        let ghost = engram_events::Record {
            seq: 5,
            recorded_at_us: 1,
            origin: None,
            event: trial(9, 5),
        };
        let out = engram_fleet::wire::outgoing("lab", "ghost", &ghost, Some(3)).unwrap();
        let mut headers = async_nats::HeaderMap::new();
        for (name, value) in &out.headers {
            headers.insert(*name, value.as_str());
        }
        js.publish_with_headers(out.subject, headers, out.payload.into())
            .await
            .unwrap()
            .await
            .unwrap();
        let big = vec![0u8; engram_fleet::wire::MESSAGE_BYTES_MAX + 100];
        js.publish("engram.lab.events.evil", big.into())
            .await
            .unwrap()
            .await
            .unwrap();
    });
    a.append(&trial(0, 2)).unwrap();
    let rb = Replicator::start(config(&server.url(), "cell-b"), b.clone()).unwrap();
    assert!(ra.wait_in_sync(&a, SYNC) && rb.wait_in_sync(&b, SYNC));
    assert_replicated(&a, "cell-a", &b);
    let s = rb.stop().unwrap();
    assert_eq!(s.refused, 3, "each bad message refused, by name in the log");
    assert!(received_from(&b, "evil").is_empty());
    assert_eq!(s.holes, 1);
    assert_eq!(received_from(&b, "ghost"), vec![(5, trial(9, 5))]);
    drop(ra);
}
