//! A three-server JetStream cluster on local ports with a three-replica stream: the
//! fleet survives one server's death with nothing lost.

mod support;

use std::time::Duration;

use engram_fleet::local::{free_port, NatsServer, ServerOptions};
use engram_fleet::Replicator;
use engram_store::Store;
use support::*;

#[test]
fn a_three_replica_stream_survives_one_servers_death() {
    let dir = tempfile::tempdir().unwrap();
    let ports: Vec<(u16, u16)> = (0..3).map(|_| (free_port(), free_port())).collect();
    let mut servers: Vec<NatsServer> = (0..3)
        .map(|i| {
            let peers = ports
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, p)| p.1)
                .collect();
            NatsServer::start(
                &nats_server(),
                ServerOptions {
                    port: ports[i].0,
                    store_dir: dir.path().join(format!("n{i}")),
                    cluster: Some((format!("n{i}"), ports[i].1, peers)),
                },
            )
            .unwrap()
        })
        .collect();
    let urls: Vec<String> = servers.iter().map(NatsServer::url).collect();
    let url = urls.join(",");
    let mut ca = config(&url, "cell-a");
    ca.replicas = 3;
    let mut cb = config(&urls[2], "cell-b");
    cb.replicas = 3;
    let a = Store::open(dir.path().join("a")).unwrap();
    let b = Store::open(dir.path().join("b")).unwrap();
    let ra = Replicator::start(ca, a.clone()).unwrap();
    let rb = Replicator::start(cb, b.clone()).unwrap();
    for i in 0..150u32 {
        a.append(&trial(0, i)).unwrap();
        if i == 50 {
            assert!(
                ra.wait_in_sync(&a, Duration::from_secs(60)),
                "a publishes before the death"
            );
            // The first server, which cell a may be connected to, dies for good.
            servers[0].kill();
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    b.append(&trial(0, 0)).unwrap();
    assert!(ra.wait_in_sync(&a, Duration::from_secs(90)));
    assert!(rb.wait_in_sync(&b, Duration::from_secs(90)));
    assert!(ra.wait_in_sync(&a, Duration::from_secs(90)));
    assert_replicated(&a, "cell-a", &b);
    assert_replicated(&b, "cell-b", &a);
    drop((ra, rb));
}
