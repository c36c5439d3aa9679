//! `engram fleet` end to end, with a real `nats-server` on 127.0.0.1: a part one cell
//! learned is a transfer source for another; a cell SIGKILLed mid-replication resumes
//! from its acknowledged position with nothing lost or doubled.

mod common;
#[path = "../fleet/tests/support/mod.rs"]
mod fleet_support;

use std::time::Duration;

use common::{command, engram, ok};
use engram_store::Store;

const LIFE: [&str; 8] = [
    "life",
    "--fleet",
    "--budget",
    "4,2,2",
    "--attempts",
    "2",
    "--json",
    "--parts",
];

#[test]
fn a_part_learned_by_one_cell_is_a_transfer_source_for_another() {
    let dir = tempfile::tempdir().unwrap();
    let server = fleet_support::server(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let url = server.url();
    // Before joining, the command says how to.
    let out = engram(&a, &["fleet", "status"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fleet join"));
    let bad = engram(&a, &["fleet", "join", "--url", &url, "--cell", "a.b"]);
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("'.'"),
        "a bad cell name is refused by name"
    );
    ok(&a, &["fleet", "join", "--url", &url, "--cell", "cell-a"]);
    ok(&b, &["fleet", "join", "--url", &url, "--cell", "cell-b"]);
    let mut life = LIFE.to_vec();
    life.push("peg");
    ok(&a, &life);
    // Cell b has never seen the peg; after a sync it knows it, and its runs.
    ok(&b, &["fleet", "sync"]);
    let semantic = ok(&b, &["memory", "semantic", "--json"]);
    assert!(semantic.contains("\"peg\""), "b knows a's part: {semantic}");
    let mut life = LIFE.to_vec();
    life.push("peg-xl");
    let out = ok(&b, &life);
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(
        summary["runs"][0]["transfer_from"], "peg",
        "b's new part learns from a's"
    );
    ok(&a, &["fleet", "sync"]);
    let status: serde_json::Value =
        serde_json::from_str(&ok(&a, &["fleet", "status", "--json"])).unwrap();
    assert_eq!(status["unpublished"], 0);
    assert_eq!(status["cells"][0]["cell"], "cell-b");
    assert_eq!(status["cells"][0]["lag"], 0);
    assert!(status["cells"][0]["received"].as_u64().unwrap() > 10);
    for data in [&a, &b] {
        ok(data, &["verify"]);
    }
    // A cell keeps its name.
    let rename = engram(&a, &["fleet", "join", "--url", &url, "--cell", "other"]);
    assert!(!rename.status.success());
    ok(&a, &["fleet", "leave"]);
    let out = engram(&a, &["fleet", "status"]);
    assert!(!out.status.success());
}

#[test]
fn a_cell_killed_mid_replication_resumes_from_its_acknowledged_position() {
    let dir = tempfile::tempdir().unwrap();
    let server = fleet_support::server(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let url = server.url();
    {
        let store = Store::open(&a).unwrap();
        let events: Vec<_> = (0..20_000).map(|i| fleet_support::trial(0, i)).collect();
        store.append_batch(&events).unwrap();
    }
    ok(&a, &["fleet", "join", "--url", &url, "--cell", "cell-a"]);
    ok(&a, &["fleet", "sync"]);
    ok(&b, &["fleet", "join", "--url", &url, "--cell", "cell-b"]);
    let mut partial = Vec::new();
    for delay_ms in [150u64, 400, 900] {
        let mut child = command(&b).args(["fleet", "run"]).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        // SIGKILL: no chance to flush, ack or say goodbye.
        child.kill().unwrap();
        child.wait().unwrap();
        partial.push(Store::open(&b).unwrap().next_seq());
    }
    assert!(
        partial[0] < 20_000,
        "the first kill lands mid-replication: {partial:?}"
    );
    let partial = partial[2];
    ok(&b, &["fleet", "sync"]);
    let (a, b) = (Store::open(&a).unwrap(), Store::open(&b).unwrap());
    assert!(b.next_seq() >= partial);
    fleet_support::assert_replicated(&a, "cell-a", &b);
}

/// Starts `engram actor evaluator --fleet` on `data` and waits until it serves.
fn fleet_evaluator(data: &std::path::Path) -> std::process::Child {
    use std::io::BufRead;
    let mut child = command(data)
        .args(["actor", "evaluator", "--fleet"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.contains("evaluator ready"), "{line}");
    child
}

#[test]
fn trials_farmed_to_the_fleet_survive_an_evaluator_that_dies() {
    let dir = tempfile::tempdir().unwrap();
    let server = fleet_support::server(dir.path());
    let url = server.url();
    let (a, x, y, alone) = (
        dir.path().join("a"),
        dir.path().join("x"),
        dir.path().join("y"),
        dir.path().join("alone"),
    );
    for (data, cell) in [(&a, "cell-a"), (&x, "farm-x"), (&y, "farm-y")] {
        ok(data, &["fleet", "join", "--url", &url, "--cell", cell]);
    }
    let mut ex = fleet_evaluator(&x);
    let mut ey = fleet_evaluator(&y);
    let args = [
        "life",
        "--parts",
        "peg",
        "--budget",
        "8,8,3",
        "--attempts",
        "3",
        "--json",
        "--trial-timeout",
        "15s",
    ];
    let mut farmed = command(&a)
        .args(args)
        .args(["--fleet", "--evaluator", "fleet"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    // One evaluator dies mid-life: its trial times out and goes to the other.
    assert!(
        farmed.try_wait().unwrap().is_none(),
        "the life still runs when the evaluator dies"
    );
    ex.kill().unwrap();
    ex.wait().unwrap();
    let out = farmed.wait_with_output().unwrap();
    assert!(out.status.success());
    ey.kill().unwrap();
    ey.wait().unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    // The same life on this host's own simulator gives the same scores, trial for
    // trial: each trial was evaluated and recorded once, wherever it ran.
    let local = ok(&alone, &args);
    let reference: serde_json::Value = serde_json::from_str(local.lines().last().unwrap()).unwrap();
    assert_eq!(
        summary["runs"][0]["final_scores"],
        reference["runs"][0]["final_scores"]
    );
    let trials = |data: &std::path::Path| -> Vec<serde_json::Value> {
        let v: serde_json::Value =
            serde_json::from_str(&ok(data, &["memory", "episodic", "--run", "0", "--json"]))
                .unwrap();
        v[0]["trials"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["score"].clone())
            .collect()
    };
    assert_eq!(trials(&a), trials(&alone));
    assert_eq!(trials(&a).len(), 19);
}

#[test]
fn join_refuses_missing_credentials_and_bad_urls_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let out = engram(
        &a,
        &[
            "fleet",
            "join",
            "--url",
            "nats://127.0.0.1:1",
            "--cell",
            "a",
            "--creds",
            "nope.creds",
        ],
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("--creds nope.creds: no such file"));
    let out = engram(&a, &["fleet", "join", "--url", "http://x", "--cell", "a"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid scheme"));
    let out = engram(
        &a,
        &[
            "fleet",
            "join",
            "--url",
            "nats://127.0.0.1:1",
            "--cell",
            "a",
        ],
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("Connection refused"));
    assert!(
        !a.join("fleet.json").exists(),
        "nothing remembered after a failed join"
    );
}
