//! `engram optimize` against a real child process (tests/fixtures/evaluator.py).

mod common;

use common::engram;

use std::path::{Path, PathBuf};
use std::process::Output;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn evaluator(extra: &str) -> String {
    format!("python3 {} {extra}", fixture("evaluator.py").display())
}

fn optimize(data: &Path, extra_eval: &str, more: &[&str]) -> Output {
    let space = fixture("branin.toml");
    let eval = evaluator(extra_eval);
    let mut args = vec![
        "optimize",
        "--space",
        space.to_str().unwrap(),
        "--evaluator",
        &eval,
        "--budget",
        "8,10,3",
        "--seed",
        "5",
        "--minimize",
        "--json",
    ];
    args.extend_from_slice(more);
    engram(data, &args)
}

fn last_json(out: &Output) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_else(|| {
        panic!(
            "no output; stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    serde_json::from_str(line).unwrap()
}

/// (iteration, phase, unit params, score or failure) of every trial of run 0.
fn trials(data: &Path) -> Vec<serde_json::Value> {
    let out = engram(data, &["memory", "episodic", "--run", "0", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let runs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    runs[0]["trials"].as_array().unwrap().clone()
}

#[test]
fn a_full_run_records_every_trial_and_prints_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let out = optimize(dir.path(), "", &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result = last_json(&out);
    assert_eq!(result["run"], 0);
    assert_eq!(result["final_scores"].as_array().unwrap().len(), 3);
    assert_eq!(result["best_params"].as_array().unwrap().len(), 2);
    assert!(result["final_mean"].as_f64().unwrap() < 30.0, "{result}");
    let t = trials(dir.path());
    assert_eq!(t.len(), 21);
    let phases: Vec<&str> = t.iter().map(|t| t["phase"].as_str().unwrap()).collect();
    assert_eq!(phases.iter().filter(|p| **p == "init").count(), 8);
    assert_eq!(phases.iter().filter(|p| **p == "infill").count(), 10);
    assert_eq!(phases.iter().filter(|p| **p == "final").count(), 3);
    // Physical parameters are the unit ones mapped onto the space.
    let (u, x) = (&t[0]["unit_params"], &t[0]["params"]);
    assert!((x[0].as_f64().unwrap() - (-5.0 + 15.0 * u[0].as_f64().unwrap())).abs() < 1e-12);
    let procedural = engram(dir.path(), &["memory", "procedural", "--json"]);
    let entries: serde_json::Value = serde_json::from_slice(&procedural.stdout).unwrap();
    assert_eq!(entries[0]["run"], 0);
    assert_eq!(entries[0]["object"], "blackbox");
}

/// The `kernel` every `run_started` event of the log in `data` records, in run order.
fn recorded_kernels(data: &Path) -> Vec<String> {
    let file = data.join("export.jsonl");
    let out = engram(data, &["export", "--out", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::read_to_string(&file)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|e| e["type"] == "run_started")
        .map(|e| e["payload"]["kernel"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn the_default_engine_selects_its_kernel_and_the_paper_criterion_keeps_matern() {
    let dir = tempfile::tempdir().unwrap();
    for more in [&[][..], &["--infill", "eqi"], &["--kernel", "gauss"]] {
        let out = optimize(dir.path(), "", more);
        assert!(
            out.status.success(),
            "{more:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        recorded_kernels(dir.path()),
        ["selected", "matern32", "squared_exponential"]
    );
    // A resumed run keeps the kernel its log records: asking for another is refused.
    let out = optimize(dir.path(), "", &["--resume", "0", "--kernel", "gauss"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--kernel"));
}

#[test]
fn evaluator_faults_are_failed_trials_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let out = optimize(
        dir.path(),
        "--garbage-at 2 --nan-at 4 --error-at 9 --die-at 11",
        &[],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = trials(dir.path());
    assert_eq!(t.len(), 21);
    let failure = |i: usize| t[i]["failure"].as_str().map(str::to_string);
    assert!(failure(2).unwrap().contains("not a JSON reply"));
    assert!(failure(4).unwrap().contains("not a finite number"));
    assert!(failure(9).unwrap().contains("gripper jammed"));
    assert!(failure(11).unwrap().contains("exited without answering"));
    assert_eq!(t.iter().filter(|t| t["failure"].is_string()).count(), 4);
    assert!(
        t[12]["score"].is_f64(),
        "the restarted evaluator answers again"
    );
}

#[test]
fn a_silent_evaluator_times_out_and_too_many_failures_stop_the_run_resumably() {
    let dir = tempfile::tempdir().unwrap();
    // 2 s: long enough for a restarted Python evaluator to answer on a loaded machine.
    let out = optimize(dir.path(), "--silent-at 1", &["--trial-timeout", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(trials(dir.path())[1]["failure"]
        .as_str()
        .unwrap()
        .contains("no answer within"));

    let dir = tempfile::tempdir().unwrap();
    let out = optimize(dir.path(), "--always-fail", &["--max-failures", "3"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("3 consecutive trials failed") && stderr.contains("--resume 0"),
        "{stderr}"
    );
    assert_eq!(trials(dir.path()).len(), 3);
    // Resumed with a working evaluator, the run completes with nothing repeated.
    let eval = evaluator("");
    let out = engram(
        dir.path(),
        &["optimize", "--resume", "0", "--evaluator", &eval, "--json"],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = trials(dir.path());
    let iterations: Vec<u64> = t.iter().map(|t| t["iteration"].as_u64().unwrap()).collect();
    assert_eq!(iterations, (0..21).collect::<Vec<_>>());
}

#[test]
fn a_run_killed_mid_way_resumes_to_the_uninterrupted_sequence() {
    let reference = tempfile::tempdir().unwrap();
    assert!(optimize(reference.path(), "", &[]).status.success());
    let expected = trials(reference.path());

    for kill_at in [5, 12, 19] {
        let dir = tempfile::tempdir().unwrap();
        let out = optimize(dir.path(), &format!("--kill-parent-at {kill_at}"), &[]);
        assert_eq!(
            out.status.code(),
            None,
            "engram should have died of SIGKILL"
        );
        assert_eq!(trials(dir.path()).len(), kill_at);
        let eval = evaluator("");
        let out = engram(
            dir.path(),
            &["optimize", "--resume", "0", "--evaluator", &eval, "--json"],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got = trials(dir.path());
        assert_eq!(got.len(), expected.len());
        for (a, b) in got.iter().zip(&expected) {
            assert_eq!(a["iteration"], b["iteration"]);
            assert_eq!(
                a["unit_params"], b["unit_params"],
                "kill at {kill_at}, iteration {}",
                a["iteration"]
            );
            assert_eq!(a["score"], b["score"]);
        }
        assert!(engram(dir.path(), &["verify"]).status.success());
    }
}

#[test]
fn bad_spaces_and_budgets_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[[param]]\nname = \"x\"\nlow = 1.0\nhigh = 1.0\n").unwrap();
    let eval = evaluator("");
    let out = engram(
        dir.path(),
        &[
            "optimize",
            "--space",
            bad.to_str().unwrap(),
            "--evaluator",
            &eval,
        ],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be < high"));
    let space = fixture("branin.toml");
    let refused = |extra: &[&str]| {
        let mut args = vec![
            "optimize",
            "--space",
            space.to_str().unwrap(),
            "--evaluator",
            &eval,
        ];
        args.extend_from_slice(extra);
        String::from_utf8_lossy(&engram(dir.path(), &args).stderr).into_owned()
    };
    assert!(refused(&["--beta", "1.5"]).contains("beta must be in (0, 1)"));
    assert!(refused(&["--budget", "1,2"]).contains("init,infill,final"));
    let out = engram(dir.path(), &["replay", "--json"]);
    assert!(
        String::from_utf8_lossy(&out.stdout).is_empty(),
        "nothing may be recorded"
    );
    let out = engram(
        dir.path(),
        &["optimize", "--resume", "4", "--evaluator", &eval],
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("no run 4"));
}

#[test]
fn parallel_proposals_use_several_evaluators() {
    let dir = tempfile::tempdir().unwrap();
    let out = optimize(dir.path(), "", &["--parallel", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t = trials(dir.path());
    assert_eq!(t.len(), 21);
    let iterations: Vec<u64> = t.iter().map(|t| t["iteration"].as_u64().unwrap()).collect();
    assert_eq!(iterations, (0..21).collect::<Vec<_>>());
}

#[test]
fn sigterm_stops_the_run_cleanly_and_takes_the_evaluator_with_it() {
    // Regression: SIGTERM to `optimize` orphaned the evaluator (ctrlc lacked its
    // `termination` feature), and at the end of a run the evaluator was killed instead
    // of being told.
    let dir = tempfile::tempdir().unwrap();
    let pids = dir.path().join("pids");
    let script = format!(
        "echo $$ >> '{}'; while read l; do sleep 0.2; echo '{{\"score\": 1}}'; done",
        pids.display()
    );
    let space = fixture("branin.toml");
    let mut child = common::command(&dir.path().join("data"))
        .args([
            "optimize",
            "--space",
            space.to_str().unwrap(),
            "--budget",
            "30,10,3",
            "--seed",
            "1",
            "--evaluator",
            &format!("sh -c {}", shlex_quote(&script)),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while !pids.exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "the evaluator never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(600));
    // SAFETY: sends a signal to the child we spawned.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "stopped as by Ctrl-C");
    let pid: libc::pid_t = std::fs::read_to_string(&pids)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    // SAFETY: signal 0 only asks whether the process exists.
    let alive = unsafe { libc::kill(pid, 0) } == 0;
    assert!(!alive, "the evaluator {pid} outlived engram");
    let done = trials(&dir.path().join("data")).len();
    assert!(done > 0 && done < 43, "{done} trials");
}

fn shlex_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}
