//! `engram sim …` end to end, and `engram optimize` tuning the simulated cell.

mod common;

use common::{engram, ok};

const PEG: &str = "0.005,0.36,0.034,244.16,55.925,0.023,0.006,0.006,0.778";

#[test]
fn parts_params_eval_and_render() {
    let dir = tempfile::tempdir().unwrap();
    let parts: serde_json::Value =
        serde_json::from_str(&ok(dir.path(), &["sim", "parts", "--json"])).unwrap();
    let names: Vec<&str> = parts
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(names.len() >= 12 && names.contains(&"peg-xl") && names.contains(&"bracket-vhacd"));
    assert!(ok(dir.path(), &["sim", "params"]).contains("finger_clearance"));

    let out = ok(
        dir.path(),
        &[
            "sim",
            "eval",
            "--part",
            "peg",
            "--params",
            PEG,
            "--attempts",
            "4",
            "--seed",
            "2",
            "--json",
        ],
    );
    let e: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(e["attempts"].as_array().unwrap().len(), 4);
    let score = e["score"].as_f64().unwrap();
    assert!((0.0..=100.0).contains(&score));
    let again = ok(
        dir.path(),
        &[
            "sim",
            "eval",
            "--part",
            "peg",
            "--params",
            PEG,
            "--attempts",
            "4",
            "--seed",
            "2",
            "--json",
        ],
    );
    assert_eq!(out, again, "same seed, same parameters, same result");

    let unit = ok(
        dir.path(),
        &[
            "sim",
            "eval",
            "--part",
            "box",
            "--params",
            "0.5,0.5,0.5,0.5,0.5,0.5,0.5,0.5,0.5",
            "--unit",
            "--attempts",
            "2",
        ],
    );
    assert!(unit.contains("grasps succeeded"), "{unit}");

    let png = dir.path().join("heap.png");
    ok(
        dir.path(),
        &[
            "sim",
            "render",
            "--part",
            "t-pipe",
            "--out",
            png.to_str().unwrap(),
        ],
    );
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"));
}

#[test]
fn bad_sim_input_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let err = |args: &[&str]| {
        let out = engram(dir.path(), args);
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    assert!(err(&["sim", "eval", "--part", "teapot", "--params", PEG])
        .contains("unknown part \"teapot\""));
    assert!(err(&[
        "sim",
        "eval",
        "--part",
        "peg",
        "--params",
        "0.5,0.5,1.5,0.5,0.5,0.5,0.5,0.5,0.5",
        "--unit"
    ])
    .contains("top_band = 1.5 is outside [0, 1]"));
    assert!(
        err(&["sim", "eval", "--part", "peg", "--params", "1,2,3"]).contains("takes 9 parameters")
    );
    let bad = dir.path().join("bad.obj");
    std::fs::write(&bad, "v 0 0 zero\n").unwrap();
    assert!(err(&[
        "sim",
        "eval",
        "--mesh",
        bad.to_str().unwrap(),
        "--params",
        PEG
    ])
    .contains("is not a number"));
}

#[test]
fn optimize_tunes_the_simulated_cell_through_the_evaluator_protocol() {
    let dir = tempfile::tempdir().unwrap();
    let space = dir.path().join("grasp.toml");
    std::fs::write(&space, ok(dir.path(), &["sim", "params", "--toml"])).unwrap();
    let evaluator = format!(
        "{} sim evaluator --part box --attempts 3",
        env!("CARGO_BIN_EXE_engram")
    );
    let out = ok(
        dir.path(),
        &[
            "optimize",
            "--space",
            space.to_str().unwrap(),
            "--evaluator",
            &evaluator,
            "--budget",
            "4,2,2",
            "--seed",
            "3",
            "--object",
            "box",
            "--json",
        ],
    );
    let result: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!(result["final_scores"].as_array().unwrap().len(), 2);
    let trials: serde_json::Value = serde_json::from_str(&ok(
        dir.path(),
        &["memory", "episodic", "--run", "0", "--json"],
    ))
    .unwrap();
    let t = trials[0]["trials"].as_array().unwrap();
    assert_eq!(t.len(), 8);
    assert!(
        t.iter().all(|t| t["attempts"] == 3),
        "the cell reports its attempts"
    );
}
