//! The memory actor appends, flushes, answers with seqs, and announces each commit on
//! the bus; whoever missed announcements catches up from the store.

use std::time::Duration;

use actix::prelude::*;
use engram_bus::{Bus, Committed, Topic};
use engram_events::{Event, ObjectObserved, ObjectSource};
use engram_memory_actor::{Append, Read};
use engram_store::Store;

fn observed(name: &str) -> Event {
    Event::ObjectObserved(ObjectObserved {
        object: name.into(),
        source: ObjectSource::Catalogue,
        cloud_digest: 0,
        cloud: Vec::new(),
        size_m: None,
    })
}

#[test]
fn appends_are_answered_with_seqs_and_announced_and_the_store_has_them_all() {
    let dir = tempfile::tempdir().unwrap();
    engram_bus::domain::use_domain(&format!("memtest{}", std::process::id())).unwrap();
    let bus = Bus::join("memory-test").unwrap();
    let inbox = bus.inbox::<Committed>(Topic::MemoryCommitted).unwrap();
    let system = actix_rt::System::new();
    let arbiter = Arbiter::new();
    let store = Store::open(dir.path()).unwrap();
    let memory =
        system.block_on(async { engram_memory_actor::start(store, true, &arbiter.handle()) });
    let (first, second, names) = system.block_on(async {
        let a = memory
            .send(Append(vec![observed("a")]))
            .await
            .unwrap()
            .unwrap()
            .seqs;
        let b = memory
            .send(Append(vec![observed("b"), observed("c")]))
            .await
            .unwrap()
            .unwrap()
            .seqs;
        let names: Vec<String> = memory
            .send(Read::new(|s| {
                s.with_memories(|m| m.semantic().objects().keys().cloned().collect())
            }))
            .await
            .unwrap()
            .unwrap();
        (a, b, names)
    });
    assert_eq!(first, 0..1);
    assert_eq!(second, 1..3);
    assert_eq!(names, ["a", "b", "c"]);
    let got: Vec<Committed> = (0..2)
        .map(|_| {
            inbox
                .next(Duration::from_secs(5))
                .unwrap()
                .expect("an announcement")
        })
        .collect();
    assert_eq!((got[0].first, got[0].last, got[0].events), (0, 0, 1));
    assert_eq!((got[1].first, got[1].last, got[1].events), (1, 2, 2));
    assert_eq!(got[1].tag, 1, "object_observed's tag");
    // A late consumer catches up from the store by seq, not from the bus.
    let late: Vec<u64> = system.block_on(async {
        memory
            .send(Read::new(|s| {
                s.read_from(1)
                    .map(|r| r.map(|r| r.seq))
                    .collect::<Result<Vec<_>, _>>()
            }))
            .await
            .unwrap()
            .unwrap()
    });
    assert_eq!(late, [1, 2]);
    arbiter.stop();
    arbiter.join().unwrap();
}
