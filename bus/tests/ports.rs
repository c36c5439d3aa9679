//! Several lives and observers share one bus: a service admits more than iceoryx2's
//! default two publishers, and every sample reaches every inbox.

use std::time::Duration;

use engram_bus::{Bus, Committed, Topic};

#[test]
fn several_publishers_on_one_topic_all_reach_a_subscriber() {
    engram_bus::domain::use_domain(&format!("porttest{}", std::process::id())).unwrap();
    let bus = Bus::join("ports-test").unwrap();
    let inbox = bus.inbox::<Committed>(Topic::MemoryCommitted).unwrap();
    let publishers: Vec<_> = (0..4)
        .map(|_| bus.publisher::<Committed>(Topic::MemoryCommitted).unwrap())
        .collect();
    for (i, p) in publishers.iter().enumerate() {
        let n = p
            .send(Committed {
                first: i as u64,
                last: i as u64,
                tag: 3,
                events: 1,
            })
            .unwrap();
        assert_eq!(n, 1, "publisher {i} reached the one subscriber");
    }
    let mut got: Vec<u64> = (0..4)
        .map(|_| {
            inbox
                .next(Duration::from_secs(2))
                .unwrap()
                .expect("a sample")
                .first
        })
        .collect();
    got.sort_unstable();
    assert_eq!(got, [0, 1, 2, 3]);
    assert_eq!(inbox.next(Duration::from_millis(50)).unwrap(), None);
}
