//! The external black box against misbehaving and well-behaved child processes.

use std::time::{Duration, Instant};

use engram_robot_actor::{BlackBox, Evaluation};

fn sh(script: &str, timeout: Duration) -> BlackBox {
    BlackBox::new(vec!["sh".into(), "-c".into(), script.into()], timeout)
}

fn score(e: &Evaluation) -> Option<f64> {
    e.value()
}

#[test]
fn a_stale_reply_is_never_recorded_for_the_next_trial() {
    // Regression: an evaluator that printed one extra line shifted every later score
    // onto the wrong parameters.
    let mut bb = sh(
        r#"read l; echo '{"trial": 0, "score": 1}'; echo '{"trial": 0, "score": 99}';
           while read l; do echo '{"trial": 1, "score": 2}'; done"#,
        Duration::from_secs(10),
    );
    assert_eq!(score(&bb.evaluate(0, &[0.5])), Some(1.0));
    assert_eq!(score(&bb.evaluate(1, &[0.5])), Some(2.0));
}

#[test]
fn lines_written_between_trials_are_discarded() {
    let mut bb = sh(
        r#"read l; echo '{"score": 1}'; echo '{"score": 99}'; while read l; do echo '{"score": 2}'; done"#,
        Duration::from_secs(10),
    );
    assert_eq!(score(&bb.evaluate(0, &[0.5])), Some(1.0));
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(score(&bb.evaluate(1, &[0.5])), Some(2.0));
}

#[test]
fn an_endless_line_fails_the_trial_without_growing() {
    let mut bb = sh("read l; cat /dev/zero", Duration::from_secs(20));
    let t = Instant::now();
    match bb.evaluate(0, &[0.5]) {
        Evaluation::Failed(why) => assert!(why.contains("longer than"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(10));
}

#[test]
fn a_child_that_exits_while_its_child_holds_the_output_fails_fast() {
    // Regression: every trial waited the whole timeout, and the grandchild was orphaned.
    let mut bb = sh("read l; sleep 30 & exit 0", Duration::from_secs(20));
    let t = Instant::now();
    match bb.evaluate(0, &[0.5]) {
        Evaluation::Failed(why) => assert!(why.contains("exited without answering"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert!(
        t.elapsed() < Duration::from_secs(5),
        "took {:?}",
        t.elapsed()
    );
}

#[test]
fn at_the_end_the_black_box_is_told_and_may_finish_by_itself() {
    let dir = tempfile::tempdir().unwrap();
    let marker = dir.path().join("parked");
    let script = format!(
        r#"while read l; do echo '{{"score": 1}}'; done; echo parked > '{}'"#,
        marker.display()
    );
    let mut bb = sh(&script, Duration::from_secs(10));
    assert_eq!(score(&bb.evaluate(0, &[0.5])), Some(1.0));
    drop(bb);
    assert!(
        marker.exists(),
        "the evaluator was killed before it could park"
    );
}

#[test]
fn a_black_box_that_answers_once_and_exits_serves_every_trial() {
    let mut bb = sh(r#"read l; echo '{"score": 3}'"#, Duration::from_secs(10));
    for trial in 0..4 {
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(
            score(&bb.evaluate(trial, &[0.5])),
            Some(3.0),
            "trial {trial}"
        );
    }
}
