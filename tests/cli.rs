//! End-to-end tests of the `engram` binary.

mod common;

use common::{engram, ok};

#[test]
fn demo_writes_a_log_that_every_command_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let out = ok(&data, &["demo", "--runs", "2", "--seed", "3"]);
    assert!(out.contains("verify: 129 records"), "{out}");

    let episodic: serde_json::Value =
        serde_json::from_str(&ok(&data, &["memory", "episodic", "--json"])).unwrap();
    let runs = episodic.as_array().unwrap();
    assert_eq!(runs.len(), 6);
    assert_eq!(runs[0]["trials"].as_array().unwrap().len(), 19);
    assert_eq!(runs[0]["trials"][18]["phase"], "final");

    let procedural: serde_json::Value = serde_json::from_str(&ok(
        &data,
        &["memory", "procedural", "--object", "demo-peg", "--json"],
    ))
    .unwrap();
    let entries = procedural.as_array().unwrap();
    assert_eq!(entries.len(), 2);
    assert!(entries[0]["final_mean"].as_f64() >= entries[1]["final_mean"].as_f64());
    assert!(entries.iter().all(|e| e["object"] == "demo-peg"));

    let semantic = ok(&data, &["memory", "semantic"]);
    assert!(
        semantic.contains("demo-ring") && semantic.contains("256"),
        "{semantic}"
    );

    let replay = ok(
        &data,
        &["replay", "--from", "10", "--until", "13", "--json"],
    );
    let seqs: Vec<u64> = replay
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["seq"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(seqs, [10, 11, 12]);
    assert!(ok(&data, &["replay", "--until", "3"]).contains("run_started"));
}

#[test]
fn export_import_export_is_identical() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    ok(&a, &["demo", "--runs", "1"]);
    let first = dir.path().join("first.jsonl");
    let second = dir.path().join("second.jsonl");
    assert!(ok(&a, &["export", "--out", first.to_str().unwrap()]).contains("exported 66 events"));
    assert!(ok(&b, &["import", first.to_str().unwrap()]).contains("seq 0..66"));
    ok(&b, &["export", "--out", second.to_str().unwrap()]);
    assert_eq!(
        std::fs::read(&first).unwrap(),
        std::fs::read(&second).unwrap()
    );
    assert_eq!(
        ok(&a, &["memory", "procedural", "--json"]),
        ok(&b, &["memory", "procedural", "--json"])
    );
}

#[test]
fn a_malformed_import_names_the_line_and_stores_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    ok(&a, &["demo", "--runs", "1"]);
    let file = dir.path().join("log.jsonl");
    ok(&a, &["export", "--out", file.to_str().unwrap()]);
    let text = std::fs::read_to_string(&file).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[6] = lines[6].replacen("\"score\":", "\"score\":NaN,\"was\":", 1);
    std::fs::write(&file, lines.join("\n")).unwrap();
    let out = engram(&b, &["import", file.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 7"), "{err}");
    assert!(ok(&b, &["verify"]).contains("0 records"));
}

#[test]
fn verify_reports_a_damaged_record_by_seq_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(&data, &["demo", "--runs", "1"]);
    {
        let db = sled::open(data.join("store")).unwrap();
        let log = db.open_tree("log").unwrap();
        let key = 20u64.to_be_bytes();
        let mut value = log.get(key).unwrap().unwrap().to_vec();
        value[18] ^= 0x20;
        log.insert(key, value).unwrap();
        db.flush().unwrap();
    }
    let out = engram(&data, &["verify", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["ok"], false);
    assert_eq!(report["first_bad_seq"], 20);
    assert!(report["problem"].as_str().unwrap().contains("checksum"));
    // Queries that need the damaged record fail with a message naming it, not garbage.
    let out = engram(&data, &["memory", "episodic"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("record 20 is corrupt"));
}

#[test]
fn a_store_sled_cannot_read_is_salvaged_by_verify_and_export() {
    // Regression: any damage to sled's files made the whole log unreadable: `verify`
    // could not name a seq and no export was possible.
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    ok(&data, &["demo", "--runs", "1"]);
    let total: u64 = ok(&data, &["verify", "--json"])
        .parse::<serde_json::Value>()
        .unwrap()["good_records"]
        .as_u64()
        .unwrap();
    let db = data.join("store").join("db");
    let mut bytes = std::fs::read(&db).unwrap();
    for b in bytes.iter_mut().take(64) {
        *b ^= 0xA5;
    }
    std::fs::write(&db, &bytes).unwrap();
    let before = std::fs::read(&db).unwrap();
    // Plain verify and export first: they must not let sled's recovery rewrite the
    // damaged file (it would zero what salvage can still read).
    let out = engram(&data, &["verify", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        report["hint"].as_str().unwrap_or("").contains("--salvage"),
        "{report}"
    );
    let _ = engram(
        &data,
        &[
            "export",
            "--out",
            dir.path().join("x.jsonl").to_str().unwrap(),
        ],
    );
    assert_eq!(
        std::fs::read(&db).unwrap(),
        before,
        "verify or export wrote to the store"
    );
    let out = engram(&data, &["verify", "--salvage", "--json"]);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let readable = report["readable_records"].as_u64().unwrap();
    assert!(readable > 0, "{report}");
    assert_eq!(report["acknowledged"], total);
    let missing: u64 = report["missing"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r[1].as_u64().unwrap() - r[0].as_u64().unwrap())
        .sum();
    assert_eq!(readable + missing, total, "{report}");
    let export = dir.path().join("salvaged.jsonl");
    ok(
        &data,
        &["export", "--salvage", "--out", export.to_str().unwrap()],
    );
    let lines = std::fs::read_to_string(&export).unwrap().lines().count() as u64;
    assert_eq!(lines, readable);
    assert_eq!(
        std::fs::read(&db).unwrap(),
        before,
        "salvage wrote to the store"
    );
}
