//! The three memories: contents, persistence, and rebuild-equals-incremental.

mod common;

use engram_events::{Event, RunFinished, Termination};
use engram_store::Store;

#[test]
fn rebuilding_from_seq_0_gives_the_incremental_state() {
    let dir = tempfile::tempdir().unwrap();
    let events = common::lifelong_log(11, 12, 20);
    let incremental = {
        let store = Store::open(dir.path()).unwrap();
        // Interleave appends with queries so projections advance in many small steps.
        for chunk in events.chunks(7) {
            store.append_batch(chunk).unwrap();
            store.with_memories(|m| m.episodic().trial_count()).unwrap();
        }
        store.memories().unwrap()
    };
    // Reopen: the snapshots are loaded, not rebuilt, and must equal the live state.
    let store = Store::open(dir.path()).unwrap();
    assert_eq!(store.memories().unwrap(), incremental);
    store.rebuild_memories().unwrap();
    assert_eq!(store.memories().unwrap(), incremental);
    // And a fresh store fed everything at once agrees too.
    let other = tempfile::tempdir().unwrap();
    let fresh = Store::open(other.path()).unwrap();
    fresh.append_batch(&events).unwrap();
    assert_eq!(fresh.memories().unwrap(), incremental);
}

#[test]
fn memories_catch_up_on_open_after_appends_they_did_not_see() {
    let dir = tempfile::tempdir().unwrap();
    let events = common::lifelong_log(12, 4, 5);
    let (head, tail) = events.split_at(20);
    {
        let store = Store::open(dir.path()).unwrap();
        store.append_batch(head).unwrap();
        store.memories().unwrap(); // snapshot at seq 20
        store.append_batch(tail).unwrap(); // not yet projected
    }
    let store = Store::open(dir.path()).unwrap();
    let reference = tempfile::tempdir().unwrap();
    let fresh = Store::open(reference.path()).unwrap();
    fresh.append_batch(&events).unwrap();
    assert_eq!(store.memories().unwrap(), fresh.memories().unwrap());
}

#[test]
fn episodic_memory_groups_trials_by_run_and_object() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let events = common::lifelong_log(13, 5, 8);
    store.append_batch(&events).unwrap();
    let m = store.memories().unwrap();
    assert_eq!(m.episodic().runs().len(), 5);
    assert_eq!(m.episodic().trial_count(), 40);
    assert_eq!(m.episodic().next_run_id(), 5);
    for (run, r) in m.episodic().runs() {
        assert_eq!(r.trial_seqs.len(), 8);
        let trials = store.trials(*run).unwrap();
        let iterations: Vec<u32> = trials.iter().map(|(_, t)| t.iteration).collect();
        assert_eq!(iterations, (0..8).collect::<Vec<_>>());
        assert!(trials.iter().all(|(_, t)| t.run == *run));
        let object = r.object.clone().unwrap();
        assert!(m.episodic().runs_of(&object).any(|(id, _)| id == *run));
    }
}

#[test]
fn procedural_memory_ranks_runs_by_final_mean() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let finished = |run, scores: &[f64]| {
        Event::RunFinished(RunFinished {
            run,
            object: "peg".into(),
            best_unit_params: vec![0.5],
            best_params: vec![1.0],
            predicted: None,
            final_scores: scores.to_vec(),
            termination: Termination::Completed,
        })
    };
    store
        .append_batch(&[
            finished(0, &[40.0, 60.0]),
            finished(1, &[80.0, 90.0, 70.0]),
            finished(2, &[]),
            finished(3, &[45.0]),
        ])
        .unwrap();
    let m = store.memories().unwrap();
    let ranked = m.procedural().ranked("peg");
    assert_eq!(ranked.iter().map(|e| e.run).collect::<Vec<_>>(), [1, 0, 3]);
    assert_eq!(ranked[0].final_mean, 80.0);
    assert_eq!(ranked[0].final_sd, Some(10.0));
    assert_eq!(ranked[2].final_sd, None);
    assert!(m.procedural().ranked("nut").is_empty());
}

#[test]
fn semantic_memory_keeps_the_latest_cloud_and_embedding_per_model() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(dir.path()).unwrap();
    let events = common::lifelong_log(14, 0, 0);
    store.append_batch(&events).unwrap();
    store.append(&events[0]).unwrap();
    let m = store.memories().unwrap();
    assert_eq!(m.semantic().objects().len(), 4);
    let peg = m.semantic().object("peg").unwrap();
    assert_eq!(peg.observed_seq, Some(events.len() as u64));
    assert_eq!(peg.cloud.len(), 64);
    assert_eq!(m.semantic().embeddings("pointnet-test").count(), 4);
    assert_eq!(m.semantic().embeddings("other").count(), 0);
}
