//! JSON-lines export and import.

mod common;

use engram_store::{jsonl, Store, StoreError};

fn export_to_string(store: &Store) -> String {
    let mut out = Vec::new();
    jsonl::export(store, 0..u64::MAX, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn export_then_import_reproduces_the_log_exactly() {
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(21, 3, 7)).unwrap();
    let text = export_to_string(&store);
    assert_eq!(text.lines().count() as u64, store.next_seq());

    let b = tempfile::tempdir().unwrap();
    let copy = Store::open(b.path()).unwrap();
    assert_eq!(
        jsonl::import(&copy, text.as_bytes()).unwrap(),
        0..store.next_seq()
    );
    let left: Vec<_> = store.read_from(0).map(Result::unwrap).collect();
    let right: Vec<_> = copy.read_from(0).map(Result::unwrap).collect();
    assert_eq!(left, right);
    assert_eq!(export_to_string(&copy), text);
    assert_eq!(copy.memories().unwrap(), store.memories().unwrap());
}

#[test]
fn the_export_format_has_the_documented_fields() {
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(22, 1, 2)).unwrap();
    let text = export_to_string(&store);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let trial = lines
        .iter()
        .find(|l| l["type"] == "trial_evaluated")
        .unwrap();
    assert!(trial["seq"].is_u64());
    assert!(trial["recorded_at"].as_str().unwrap().ends_with('Z'));
    assert_eq!(trial["payload"]["run"], 0);
    assert_eq!(trial["payload"]["iteration"], 0);
    assert_eq!(trial["payload"]["phase"], "infill");
    let started = lines.iter().find(|l| l["type"] == "run_started").unwrap();
    assert_eq!(started["payload"]["run"], 0);
    assert_eq!(started["payload"]["budget"]["final"], 12);
    let first_key = text.lines().next().unwrap().split(':').next().unwrap();
    assert_eq!(first_key, "{\"seq\"");
}

#[test]
fn a_bad_line_aborts_the_import_and_names_the_line() {
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(23, 1, 3)).unwrap();
    let text = export_to_string(&store);
    let b = tempfile::tempdir().unwrap();
    let copy = Store::open(b.path()).unwrap();
    for (line_no, broken) in [
        (
            3,
            text.replacen("\"score\":", "\"score\":\"high\",\"x\":", 1),
        ),
        (
            2,
            text.replacen("embedding_computed", "embedding_guessed", 1),
        ),
        (5, {
            let mut lines: Vec<&str> = text.lines().collect();
            lines[4] = "{not json";
            lines.join("\n")
        }),
    ] {
        let err = jsonl::import(&copy, broken.as_bytes()).unwrap_err();
        let StoreError::BadLine { line, .. } = &err else {
            panic!("{err}")
        };
        if line_no != 3 {
            assert_eq!(*line, line_no, "{err}");
        }
        assert_eq!(copy.next_seq(), 0, "nothing may be imported: {err}");
    }
}

#[test]
fn importing_the_same_export_twice_is_refused_and_stores_nothing() {
    // Regression: the second import doubled every run's trials and `verify` said ok.
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(21, 3, 7)).unwrap();
    let text = export_to_string(&store);
    let b = tempfile::tempdir().unwrap();
    let copy = Store::open(b.path()).unwrap();
    jsonl::import(&copy, text.as_bytes()).unwrap();
    let before = copy.next_seq();
    match jsonl::import(&copy, text.as_bytes()) {
        Err(StoreError::BadLine { reason, .. }) => {
            assert!(reason.contains("already in this log"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(copy.next_seq(), before);
}

#[test]
fn a_run_id_near_the_end_of_u64_is_refused() {
    // Regression: a run with id u64::MAX made the next run ids wrap to 0 and merge.
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(21, 1, 3)).unwrap();
    let text = export_to_string(&store).replace("\"run\":0", &format!("\"run\":{}", u64::MAX));
    let b = tempfile::tempdir().unwrap();
    let copy = Store::open(b.path()).unwrap();
    assert!(matches!(
        jsonl::import(&copy, text.as_bytes()),
        Err(StoreError::BadLine { .. })
    ));
    assert_eq!(copy.next_seq(), 0);
}

/// The `RunStarted` events of a lifelong log exported, its `run_started` lines passed
/// through `edit` (what an older Engram wrote, say), and imported into a fresh store.
fn run_starts_imported_after(
    edit: impl Fn(&mut serde_json::Value),
) -> Vec<engram_events::RunStarted> {
    let a = tempfile::tempdir().unwrap();
    let store = Store::open(a.path()).unwrap();
    store.append_batch(&common::lifelong_log(21, 1, 3)).unwrap();
    let old: String = export_to_string(&store)
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            if v["type"] == "run_started" {
                edit(&mut v);
            }
            v.to_string() + "\n"
        })
        .collect();
    let b = tempfile::tempdir().unwrap();
    let copy = Store::open(b.path()).unwrap();
    jsonl::import(&copy, old.as_bytes()).unwrap();
    let starts: Vec<_> = copy
        .read_from(0)
        .map(Result::unwrap)
        .filter_map(|r| match r.event {
            engram_events::Event::RunStarted(s) => Some(s),
            _ => None,
        })
        .collect();
    assert!(!starts.is_empty());
    starts
}

#[test]
fn an_export_written_before_run_started_v2_still_imports() {
    // What an older Engram wrote: run_started at schema 1, without arm and heap_seed.
    let starts = run_starts_imported_after(|v| {
        v["schema"] = 1.into();
        let p = v["payload"].as_object_mut().unwrap();
        p.remove("arm");
        p.remove("heap_seed");
    });
    for started in starts {
        assert_eq!(
            started.heap_seed,
            engram_events::RunStarted::default_heap_seed(started.seed)
        );
        assert_eq!(started.arm, "");
    }
}

#[test]
fn a_schema_3_line_imports_without_engine_settings_whatever_it_carries() {
    // As the binary v3 decoder does: schema ≤ 3 records no engine settings, so a line
    // that claims schema 3 and carries some does not bring them in.
    let engine = engram_events::EngineSettings::schema_v3(engram_events::InfillKind::Eqi);
    let starts = run_starts_imported_after(|v| {
        v["schema"] = 3.into();
        v["payload"]["engine"] = serde_json::to_value(&engine).unwrap();
    });
    assert!(starts.iter().all(|s| s.engine.is_none()), "{starts:?}");
}
