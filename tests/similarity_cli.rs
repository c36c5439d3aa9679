//! `engram similarity …` end to end.

mod common;

use common::{engram, ok};

/// A ring-like cloud as an ascii PLY (a washer seen by some scanner).
fn ring_ply(scale: f32) -> String {
    let mut s = String::from("ply\nformat ascii 1.0\nelement vertex 600\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    for i in 0..600 {
        let a = i as f32 * 0.0105;
        let r = if i % 2 == 0 { 0.022 } else { 0.011 };
        s.push_str(&format!(
            "{} {} {}\n",
            scale * r * a.cos(),
            scale * r * a.sin(),
            scale * 0.002 * ((i % 3) as f32 - 1.0)
        ));
    }
    s
}

#[test]
fn a_part_added_as_a_cloud_is_remembered_and_retrieved() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let ply = dir.path().join("ring.ply");
    std::fs::write(&ply, ring_ply(1.0)).unwrap();
    let out = ok(
        &data,
        &[
            "similarity",
            "add",
            "--name",
            "scanned-ring",
            "--cloud",
            ply.to_str().unwrap(),
            "--method",
            "d2",
        ],
    );
    assert!(out.contains("added scanned-ring"), "{out}");
    let semantic: serde_json::Value =
        serde_json::from_str(&ok(&data, &["memory", "semantic", "--json"])).unwrap();
    assert_eq!(semantic[0]["object"], "scanned-ring");
    assert_eq!(semantic[0]["cloud"].as_array().unwrap().len(), 1024);

    let twin = dir.path().join("twin.ply");
    std::fs::write(&twin, ring_ply(1.05)).unwrap();
    for method in ["d2", "chamfer"] {
        let q: serde_json::Value = serde_json::from_str(&ok(
            &data,
            &[
                "similarity",
                "query",
                "--cloud",
                twin.to_str().unwrap(),
                "--method",
                method,
                "--top",
                "3",
                "--json",
            ],
        ))
        .unwrap();
        assert_eq!(q["nearest"][0]["part"], "scanned-ring", "{method}: {q}");
        assert_eq!(q["nearest"].as_array().unwrap().len(), 3);
    }
    let m: serde_json::Value = serde_json::from_str(&ok(
        &data,
        &["similarity", "matrix", "--method", "d2", "--json"],
    ))
    .unwrap();
    let names = m["parts"].as_array().unwrap();
    assert!(names.len() >= 16 && names.iter().any(|n| n == "scanned-ring"));
}

#[test]
fn bad_clouds_and_weights_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let err = |args: &[&str]| {
        let out = engram(&data, args);
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let tiny = dir.path().join("tiny.xyz");
    std::fs::write(&tiny, "0 0 0\n1 1 1\n").unwrap();
    assert!(err(&[
        "similarity",
        "add",
        "--name",
        "t",
        "--cloud",
        tiny.to_str().unwrap(),
        "--method",
        "d2"
    ])
    .contains("at least 16 points"));
    let nan = dir.path().join("nan.xyz");
    std::fs::write(
        &nan,
        (0..40)
            .map(|i| {
                if i == 3 {
                    "nan 0 0\n".to_string()
                } else {
                    format!("{i} 1 2\n")
                }
            })
            .collect::<String>(),
    )
    .unwrap();
    assert!(err(&[
        "similarity",
        "query",
        "--cloud",
        nan.to_str().unwrap(),
        "--method",
        "chamfer"
    ])
    .contains("non-finite"));
    let weights = dir.path().join("w.safetensors");
    std::fs::write(&weights, b"garbage").unwrap();
    assert!(
        err(&["similarity", "matrix", "--model", weights.to_str().unwrap()])
            .contains("not a PointNet weights file")
    );
    assert!(
        err(&["similarity", "query", "--part", "teapot", "--method", "d2"])
            .contains("no known part named \"teapot\"")
    );
    // Nothing was recorded by the failed commands.
    assert!(ok(&data, &["verify"]).contains("0 records"));
}

#[test]
fn the_shipped_model_pairs_the_near_identical_parts() {
    let dir = tempfile::tempdir().unwrap();
    let m: serde_json::Value =
        serde_json::from_str(&ok(dir.path(), &["similarity", "matrix", "--json"])).unwrap();
    assert!(m["method"].as_str().unwrap().starts_with("pointnet-"));
    let names: Vec<&str> = m["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let d = m["distances"].as_array().unwrap();
    let nearest = |name: &str| {
        let i = names.iter().position(|n| *n == name).unwrap();
        let row = d[i].as_array().unwrap();
        let j = (0..names.len())
            .filter(|&j| j != i)
            .min_by(|&a, &b| {
                row[a]
                    .as_f64()
                    .unwrap()
                    .total_cmp(&row[b].as_f64().unwrap())
            })
            .unwrap();
        names[j]
    };
    // The paper's C1/C2 and D/D′: mutual nearest neighbours.
    assert_eq!(nearest("peg"), "peg-xl");
    assert_eq!(nearest("peg-xl"), "peg");
    assert_eq!(nearest("bracket"), "bracket-vhacd");
    assert_eq!(nearest("bracket-vhacd"), "bracket");
}

#[test]
fn finetuning_through_conv5_moves_the_distances_and_the_head_alone_keeps_them() {
    let dir = tempfile::tempdir().unwrap();
    let query = |model: Option<&std::path::Path>| -> Vec<f64> {
        let mut args = vec![
            "similarity",
            "query",
            "--part",
            "peg",
            "--top",
            "3",
            "--json",
        ];
        if let Some(m) = model {
            args.extend(["--model", m.to_str().unwrap()]);
        }
        let v: serde_json::Value = serde_json::from_str(&ok(dir.path(), &args)).unwrap();
        v["nearest"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n["distance"].as_f64().unwrap())
            .collect()
    };
    let base = query(None);
    for (layers, said) in [
        ("head", "fine-tuned the head on 15 parts: 2 steps"),
        (
            "conv5",
            "fine-tuned conv5 and the head on 15 parts: 2 steps",
        ),
    ] {
        let out = dir.path().join(format!("ft-{layers}.safetensors"));
        let msg = ok(
            dir.path(),
            &[
                "similarity",
                "finetune",
                "--steps",
                "2",
                "--layers",
                layers,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(msg.contains(said), "{msg}");
        let tuned = query(Some(&out));
        let same = base
            .iter()
            .zip(&tuned)
            .all(|(x, y)| (x - y).abs() < 1e-3 * x.abs().max(1.0));
        // The head alone leaves the embedding, hence the distances; conv5 moves them.
        assert_eq!(same, layers == "head", "{layers}: {base:?} vs {tuned:?}");
    }
}

#[test]
fn a_binary_copied_to_an_empty_directory_finds_its_model() {
    // Regression: the model was found through the build's CARGO_MANIFEST_DIR, so a copied
    // or installed binary failed once its checkout was gone.
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("engram");
    std::fs::copy(env!("CARGO_BIN_EXE_engram"), &exe).unwrap();
    let run = |args: &[&str], envs: &[(&str, &str)]| {
        let mut c = std::process::Command::new(&exe);
        c.current_dir(dir.path())
            .env_remove("ENGRAM_MODEL")
            .env("ENGRAM_BUS_DOMAIN", common::fresh_domain())
            .args(args);
        for (k, v) in envs {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    let out = run(&["similarity", "query", "--part", "peg", "--json"], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("peg-xl"), "peg's nearest parts: {text}");
    // A model that is named but missing is an error naming where it looked.
    let out = run(
        &["similarity", "query", "--part", "peg"],
        &[("ENGRAM_MODEL", "/nowhere/pointnet.safetensors")],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nowhere/pointnet.safetensors") && err.contains("ENGRAM_MODEL"),
        "{err}"
    );
}
