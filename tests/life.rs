//! `engram life` end to end: transfer, idempotent restart, and SIGKILL resume.

mod common;

use common::ok;

use std::path::Path;
use std::time::Duration;

const SMALL: [&str; 8] = [
    "life",
    "--parts",
    "peg,hex-nut,peg-xl",
    "--budget",
    "4,2,2",
    "--attempts",
    "2",
    "--json",
];

/// The `RunStarted` payload of `part`'s first run in the log of `data`.
fn started_of(data: &Path, part: &str) -> serde_json::Value {
    ok(data, &["replay", "--json"])
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|e| e["type"] == "run_started" && e["payload"]["object"] == part)
        .map(|e| e["payload"].clone())
        .unwrap()
}

#[test]
fn the_paper_s_transfer_puts_the_sets_last_in_the_design_on_the_paper_s_engine() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = SMALL.to_vec();
    args.extend(["--transfer", "nearest", "--infill", "eqi"]);
    ok(dir.path(), &args);
    let xl = started_of(dir.path(), "peg-xl");
    assert_eq!(xl["transferred"][0]["from_object"], "peg");
    assert_eq!(xl["transferred_first"], false);
    assert!(xl["prior"].is_null());
    assert_eq!(xl["infill"], "eqi");
    assert_eq!(xl["kernel"], "matern32");
    let trials = &episodic(dir.path())[2]["trials"];
    assert_eq!(trials[3]["phase"], "transfer");
    assert_eq!(
        trials[3]["unit_params"],
        xl["transferred"][0]["unit_params"]
    );
}

fn episodic(data: &Path) -> Vec<serde_json::Value> {
    let v: serde_json::Value =
        serde_json::from_str(&ok(data, &["memory", "episodic", "--json"])).unwrap();
    v.as_array().unwrap().clone()
}

#[test]
fn a_life_transfers_from_the_most_similar_part_and_a_restart_repeats_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(dir.path(), &SMALL);
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3);
    assert_eq!(
        runs[0]["transfer_from"],
        serde_json::Value::Null,
        "the first part starts cold"
    );
    assert_eq!(runs[2]["part"], "peg-xl");
    assert_eq!(
        runs[2]["transfer_from"], "peg",
        "peg-xl inherits from its near twin"
    );
    // By default Engram's transfer: the sets tried first, the source's trials the
    // model's prior mean, on Engram's engine — all recorded in peg-xl's RunStarted.
    let xl = started_of(dir.path(), "peg-xl");
    assert_eq!(xl["transferred"][0]["from_object"], "peg");
    assert_eq!(xl["transferred_first"], true);
    assert_eq!(xl["prior"]["from_object"], "peg");
    assert_eq!(xl["infill"], "confidence_bound");
    assert_eq!(xl["kernel"], "selected");
    // The near twin counts almost fully against the farthest known part (hex-nut); the
    // second part, with one candidate, has nothing to compare with and counts fully.
    let w = xl["prior"]["similarity_weight"].as_f64().unwrap();
    assert!(w > 0.5 && w < 1.0, "peg-xl's weight {w}");
    let nut = started_of(dir.path(), "hex-nut");
    assert_eq!(nut["prior"]["from_object"], "peg");
    assert_eq!(nut["prior"]["similarity_weight"].as_f64(), Some(1.0));
    let trials = &episodic(dir.path())[2]["trials"];
    assert_eq!(trials[0]["phase"], "transfer");
    assert_eq!(
        trials[0]["unit_params"],
        xl["transferred"][0]["unit_params"]
    );
    // Starting the same life again finds everything done.
    let again: serde_json::Value =
        serde_json::from_str(ok(dir.path(), &SMALL).lines().last().unwrap()).unwrap();
    assert_eq!(again["runs"].as_array().unwrap().len(), 0);
    assert_eq!(episodic(dir.path()).len(), 3);
}

#[test]
fn a_life_killed_mid_run_continues_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = common::command(dir.path())
        .args([
            "life",
            "--parts",
            "peg,hex-nut",
            "--budget",
            "8,6,3",
            "--attempts",
            "3",
            "--json",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let before: usize = episodic(dir.path())
        .iter()
        .map(|r| r["trials"].as_array().unwrap().len())
        .sum();
    assert!(
        before < 34,
        "the life finished before it was killed; the test needs a longer one"
    );
    let out = ok(
        dir.path(),
        &[
            "life",
            "--parts",
            "peg,hex-nut",
            "--budget",
            "8,6,3",
            "--attempts",
            "3",
            "--json",
        ],
    );
    assert!(out.contains("\"runs\""));
    let runs = episodic(dir.path());
    assert_eq!(runs.len(), 2, "one run per part, none duplicated");
    for r in &runs {
        let its: Vec<u64> = r["trials"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t["iteration"].as_u64().unwrap())
            .collect();
        assert_eq!(its, (0..17).collect::<Vec<_>>(), "every iteration once");
        assert!(r["finished_seq"].is_u64());
    }
    assert!(ok(dir.path(), &["verify"]).contains("log ok"));
}

#[test]
fn a_life_never_adopts_an_open_run_of_another_parameter_space() {
    // Regression: an interrupted `optimize` run on a 2-D space with `--object peg` was
    // picked up by `life`, every trial refused, the run marked finished, the peg never
    // tuned.
    let dir = tempfile::tempdir().unwrap();
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");
    let evaluator = format!("python3 {fixtures}/evaluator.py --always-fail");
    let out = common::engram(
        dir.path(),
        &[
            "optimize",
            "--space",
            &format!("{fixtures}/branin.toml"),
            "--object",
            "peg",
            "--budget",
            "4,2,2",
            "--max-failures",
            "2",
            "--seed",
            "3",
            "--evaluator",
            &evaluator,
        ],
    );
    assert!(!out.status.success(), "the optimize run should stop open");
    let out = ok(
        dir.path(),
        &[
            "life",
            "--parts",
            "peg",
            "--budget",
            "4,2,2",
            "--attempts",
            "2",
            "--json",
        ],
    );
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(summary["runs"][0]["part"], "peg");
    assert_ne!(summary["runs"][0]["run"], 0, "life adopted the 2-D run 0");
    let runs = episodic(dir.path());
    let two_d = runs.iter().find(|r| r["run"] == 0).unwrap();
    assert_eq!(
        two_d["finished_seq"],
        serde_json::Value::Null,
        "the foreign run was left alone: {two_d}"
    );
}

#[test]
fn an_absurd_trial_timeout_is_refused_before_anything_is_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::engram(
        dir.path(),
        &["life", "--quick", "--trial-timeout", "100000000years"],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--trial-timeout"));
    assert!(episodic(dir.path()).is_empty());
}

/// The log's trials as (run, iteration, unit params, score), and its run starts, without
/// wall-clock fields: what must not depend on how many runs went at once.
fn content(data: &Path) -> (Vec<serde_json::Value>, Vec<serde_json::Value>, Vec<u64>) {
    let mut trials = Vec::new();
    let mut starts = Vec::new();
    let mut order = Vec::new();
    for line in ok(data, &["replay", "--json"]).lines() {
        let e: serde_json::Value = serde_json::from_str(line).unwrap();
        let p = &e["payload"];
        match e["type"].as_str() {
            Some("trial_evaluated") => {
                order.push(p["run"].as_u64().unwrap());
                trials.push(serde_json::json!([
                    p["run"],
                    p["iteration"],
                    p["unit_params"],
                    p["score"]
                ]));
            }
            Some("run_started") => starts.push(p.clone()),
            _ => {}
        }
    }
    trials.sort_by_key(|t| (t[0].as_u64(), t[1].as_u64()));
    (trials, starts, order)
}

#[test]
fn runs_driven_at_once_are_each_exactly_as_when_driven_alone() {
    let args = |jobs: &'static str| {
        vec![
            "life",
            "--parts",
            "peg,hex-nut",
            "--runs",
            "2",
            "--budget",
            "4,2,2",
            "--attempts",
            "2",
            "--jobs",
            jobs,
            "--json",
        ]
    };
    let alone = tempfile::tempdir().unwrap();
    ok(alone.path(), &args("1"));
    let together = tempfile::tempdir().unwrap();
    ok(together.path(), &args("2"));
    let (a_trials, a_starts, _) = content(alone.path());
    let (b_trials, b_starts, b_order) = content(together.path());
    assert_eq!(a_starts, b_starts, "same runs, seeds and transferred sets");
    assert_eq!(a_trials.len(), 32);
    assert_eq!(
        a_trials, b_trials,
        "same proposals and scores, trial by trial"
    );
    // ... and the two runs of a part really went at once: their trials interleave.
    let switches = b_order.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        switches > 4,
        "runs were driven one after the other: {b_order:?}"
    );
}
