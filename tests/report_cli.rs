//! `engram report` end to end: figures and tables from a log with finished and
//! unfinished runs.

mod common;

use common::{engram, ok};

#[test]
fn report_writes_figures_and_tables_and_names_the_unfinished_run() {
    let dir = tempfile::tempdir().unwrap();
    // Finished runs: the synthetic demo session.
    ok(dir.path(), &["demo", "--runs", "2"]);
    // An unfinished run: no evaluator answers, the run stops after 5 failed trials.
    let stopped = engram(
        dir.path(),
        &[
            "life",
            "--parts",
            "peg",
            "--budget",
            "8,1,1",
            "--attempts",
            "1",
            "--evaluator",
            "remote",
            "--trial-timeout",
            "100ms",
        ],
    );
    assert!(!stopped.status.success());
    let out = dir.path().join("report");
    let md = ok(dir.path(), &["report", "--out", out.to_str().unwrap()]);
    assert!(md.contains("Table III"), "{md}");
    assert!(md.contains("Left out (unfinished): run"), "{md}");
    assert!(md.contains("(peg, 5 trials)"), "{md}");
    let written = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert_eq!(written, md);
    // Without --out the report goes beside the log, not into the working directory.
    std::fs::remove_dir_all(&out).unwrap();
    assert_eq!(ok(dir.path(), &["report"]), md);
    assert!(out.join("report.md").is_file());
    for f in ["curves_all", "final_boxplot"] {
        for ext in ["png", "svg"] {
            let p = out.join(format!("{f}.{ext}"));
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{} is missing or empty", p.display());
        }
    }
    // Each demo object has a row and a figure of its own.
    let rows = md
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains(" ± "))
        .count();
    assert!(rows >= 2, "{md}");
}

#[test]
fn the_expert_experiment_needs_optimised_parts_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = engram(dir.path(), &["experiment", "expert", "--quick"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("engram experiment cold"), "{err}");
}
