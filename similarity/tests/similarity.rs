//! PointNet, the baselines and the point-cloud readers.

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use engram_rng::Rng;
use engram_similarity::cloud::{self, CloudError};
use engram_similarity::fused::FastEmbedder;
use engram_similarity::pointnet::PointNet;
use engram_similarity::train::{self, FineTune, ModelError, TrainConfig};
use engram_similarity::{baseline, dataset};

fn random_model(classes: usize) -> (VarMap, PointNet) {
    let varmap = VarMap::new();
    let model = PointNet::new(
        classes,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )
    .unwrap();
    (varmap, model)
}

fn instance(label: usize, n: usize, seed: u64) -> Vec<[f32; 3]> {
    cloud::normalise(&dataset::instance(label, n, &mut Rng::new(seed))).unwrap()
}

#[test]
fn shapes_through_the_network_with_zero_weights() {
    let model = PointNet::new(7, VarBuilder::zeros(DType::F32, &Device::Cpu)).unwrap();
    let x = Tensor::zeros((2, 100, 3), DType::F32, &Device::Cpu).unwrap();
    let out = model.forward_t(&x, false).unwrap();
    assert_eq!(out.global.dims(), &[2, 1024]);
    assert_eq!(out.logits.dims(), &[2, 7]);
    assert_eq!(out.feature_transform.dims(), &[2, 64, 64]);
    let bad = Tensor::zeros((2, 100, 4), DType::F32, &Device::Cpu).unwrap();
    let err = model.forward_t(&bad, false).unwrap_err().to_string();
    assert!(
        err.contains("(batch, points, 3)") && err.contains("[2, 100, 4]"),
        "{err}"
    );
}

#[test]
fn embeddings_ignore_point_order_and_the_fast_path_agrees() {
    let (_, model) = random_model(5);
    let c = instance(3, 256, 1);
    let mut shuffled = c.clone();
    let perm = Rng::new(2).permutation(c.len());
    for (i, p) in perm.iter().enumerate() {
        shuffled[i] = c[*p];
    }
    let e = model
        .embed(&[c.clone(), shuffled.clone()], &Device::Cpu)
        .unwrap();
    let diff = e[0]
        .iter()
        .zip(&e[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(diff < 1e-4, "order changed the embedding by {diff}");
    let fast = FastEmbedder::new(&model).unwrap();
    let (f1, f2) = (fast.embed(&c), fast.embed(&shuffled));
    assert_eq!(f1.len(), 1024);
    let scale = e[0].iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
    let agree = f1
        .iter()
        .zip(&e[0])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max)
        / scale;
    assert!(agree < 1e-3, "fast path differs by {agree} (relative)");
    assert!(f1
        .iter()
        .zip(&f2)
        .all(|(a, b)| (a - b).abs() < 1e-4 * scale));
}

#[test]
fn a_tiny_training_run_reduces_the_loss_and_weights_round_trip() {
    let all = train::procedural_classes();
    let classes: Vec<_> = all
        .into_iter()
        .filter(|(n, _)| ["box", "sphere", "rod"].contains(&n.as_str()))
        .collect();
    let cfg = TrainConfig {
        points: 64,
        batch: 12,
        steps: 40,
        seconds_max: 120.0,
        lr: 3e-3,
        ..TrainConfig::default()
    };
    let (varmap, _model, report) = train::pretrain(&classes, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(report.steps, 40);
    assert!(report.loss_last < report.loss_first, "{report:?}");

    let dir = std::env::temp_dir().join(format!("engram-sim-w-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b) = (dir.join("a.safetensors"), dir.join("b.safetensors"));
    train::save(&varmap, &a).unwrap();
    let (loaded_vars, loaded) = train::load_with_vars(&a).unwrap();
    assert_eq!(loaded.classes(), 3);
    let c = instance(0, 128, 9);
    let e1 = loaded
        .embed(std::slice::from_ref(&c), &Device::Cpu)
        .unwrap();
    // Saving what was loaded and loading that again gives bit-identical embeddings.
    train::save(&loaded_vars, &b).unwrap();
    let again = train::load(&b).unwrap();
    assert_eq!(
        e1,
        again.embed(std::slice::from_ref(&c), &Device::Cpu).unwrap()
    );
    // And f16 storage stays close to the trained f32 weights.
    let (_, original) = (
        varmap.all_vars().len(),
        _model.embed(&[c], &Device::Cpu).unwrap(),
    );
    let scale = original[0]
        .iter()
        .fold(0.0f32, |m, v| m.max(v.abs()))
        .max(1e-6);
    let drift = original[0]
        .iter()
        .zip(&e1[0])
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
        / scale;
    assert!(
        drift < 1e-2,
        "f16 storage moved the embedding by {drift} (relative)"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fine_tuning_through_conv5_moves_the_embedding_and_keeps_the_layers_before_it() {
    let pick = |names: &[&str]| -> Vec<_> {
        train::procedural_classes()
            .into_iter()
            .filter(|(n, _)| names.contains(&n.as_str()))
            .collect()
    };
    let cfg = TrainConfig {
        points: 48,
        batch: 8,
        steps: 4,
        seconds_max: 120.0,
        lr: 3e-3,
        ..TrainConfig::default()
    };
    let (varmap, _, _) =
        train::pretrain(&pick(&["box", "sphere", "rod"]), &cfg, &mut |_, _| {}).unwrap();
    let dir = std::env::temp_dir().join(format!("engram-finetune-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base_file = dir.join("base.safetensors");
    train::save(&varmap, &base_file).unwrap();
    let (base_vars, base) = train::load_with_vars(&base_file).unwrap();
    let c = instance(0, 96, 4);
    let embed = |m: &PointNet| m.embed(std::slice::from_ref(&c), &Device::Cpu).unwrap();
    let weights = |v: &VarMap| -> std::collections::BTreeMap<String, Vec<f32>> {
        v.data()
            .lock()
            .unwrap()
            .iter()
            .map(|(k, t)| {
                (
                    k.clone(),
                    t.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                )
            })
            .collect()
    };
    let before = weights(&base_vars);
    let new_classes = pick(&["cylinder", "torus"]);
    for layers in [FineTune::Conv5, FineTune::Head] {
        let (tuned_vars, tuned, report) =
            train::finetune(&base_file, &new_classes, &cfg, layers, &mut |_, _| {}).unwrap();
        assert_eq!((report.steps, tuned.classes()), (4, 2));
        let after = weights(&tuned_vars);
        for (k, w) in &before {
            if k.starts_with("head.") {
                continue;
            }
            let conv5 = k.starts_with("feat.mlp2.conv2.");
            let moved = after.get(k) != Some(w);
            assert_eq!(moved, conv5 && layers == FineTune::Conv5, "{layers:?} {k}");
        }
        let moved = embed(&tuned) != embed(&base);
        assert_eq!(moved, layers == FineTune::Conv5, "{layers:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_weights_file_of_another_architecture_is_named() {
    let dir = std::env::temp_dir().join(format!("engram-sim-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("other.safetensors");
    let mut t = std::collections::HashMap::new();
    t.insert(
        "head.out.weight".to_string(),
        Tensor::zeros((4, 256), DType::F32, &Device::Cpu).unwrap(),
    );
    t.insert(
        "feat.tnet3.out.weight".to_string(),
        Tensor::zeros((5, 5), DType::F32, &Device::Cpu).unwrap(),
    );
    candle_core::safetensors::save(&t, &path).unwrap();
    let err = train::load(&path).unwrap_err();
    assert!(matches!(err, ModelError::Architecture { .. }), "{err}");
    std::fs::write(&path, b"not safetensors").unwrap();
    assert!(matches!(
        train::load(&path),
        Err(ModelError::Architecture { .. })
    ));
    assert!(matches!(
        train::load(&dir.join("missing.safetensors")),
        Err(ModelError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn baselines_find_the_near_identical_pair() {
    // Known: one instance per class; query: the cylinder again, 5 % larger, resampled.
    let known: Vec<Vec<[f32; 3]>> = (0..dataset::CLASSES.len())
        .map(|l| instance(l, 1024, 100 + l as u64))
        .collect();
    let raw = dataset::instance(3, 1024, &mut Rng::new(103));
    let scaled: Vec<[f32; 3]> = raw.iter().map(|p| p.map(|v| v * 1.05)).collect();
    let twin = cloud::prepare(&scaled, 1024, 7).unwrap();
    type Distance<'a> = &'a dyn Fn(&[[f32; 3]], &[[f32; 3]]) -> f32;
    let nearest = |d: Distance| {
        (0..known.len())
            .min_by(|&i, &j| d(&twin, &known[i]).total_cmp(&d(&twin, &known[j])))
            .unwrap()
    };
    assert_eq!(
        dataset::CLASSES[nearest(&|a, b| baseline::chamfer(a, b))],
        "cylinder"
    );
    assert_eq!(
        dataset::CLASSES[nearest(&|a, b| baseline::l1(
            &baseline::d2_histogram(a, 1),
            &baseline::d2_histogram(b, 1)
        ))],
        "cylinder"
    );
}

#[test]
fn clouds_are_read_and_bad_ones_named() {
    let pts: Vec<[f32; 3]> = (0..40).map(|i| [i as f32, (i * 2) as f32, 0.5]).collect();
    let ply = cloud::to_ply_ascii(&pts);
    assert_eq!(cloud::parse_ply(ply.as_bytes(), "a.ply").unwrap(), pts);
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 40\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n".to_vec();
    for p in &pts {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
        bin.push(255);
    }
    assert_eq!(cloud::parse_ply(&bin, "b.ply").unwrap(), pts);
    let err = cloud::parse_ply(&bin[..bin.len() - 10], "c.ply").unwrap_err();
    assert!(err.to_string().contains("need"), "{err}");
    let csv: String = std::iter::once("x,y,z\n".to_string())
        .chain(pts.iter().map(|p| format!("{},{},{}\n", p[0], p[1], p[2])))
        .collect();
    assert_eq!(cloud::parse_xyz(&csv, "d.csv").unwrap(), pts);

    assert!(matches!(
        cloud::validate(&pts[..5]),
        Err(CloudError::TooSmall(5))
    ));
    let mut nan = pts.clone();
    nan[7][1] = f32::NAN;
    assert!(matches!(
        cloud::validate(&nan),
        Err(CloudError::NotFinite { index: 7 })
    ));
    assert!(matches!(
        cloud::validate(&[[1.0; 3]; 20]),
        Err(CloudError::Degenerate)
    ));
    let mut far = pts.clone();
    far[3][0] = 3e38;
    assert!(matches!(
        cloud::validate(&far),
        Err(CloudError::TooFar { index: 3 })
    ));
    // Millions of points are subsampled to the model's size.
    let big: Vec<[f32; 3]> = (0..2_000_000)
        .map(|i| [(i % 1000) as f32, (i / 1000) as f32, 0.0])
        .collect();
    let prepared = cloud::prepare(&big, 1024, 1).unwrap();
    assert_eq!(prepared.len(), 1024);
    assert!(prepared
        .iter()
        .all(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() <= 1.0 + 1e-5));
}

#[test]
fn partial_views_see_only_the_top() {
    let c = instance(0, 4096, 3);
    let top = dataset::top_view(&c, 24, 0.0, &mut Rng::new(1));
    assert!(top.len() < c.len() / 4 && top.len() > 100, "{}", top.len());
    let zmax = c.iter().map(|p| p[2]).fold(f32::NEG_INFINITY, f32::max);
    let mean_top = top.iter().map(|p| p[2]).sum::<f32>() / top.len() as f32;
    let mean_all = c.iter().map(|p| p[2]).sum::<f32>() / c.len() as f32;
    assert!(mean_top > mean_all && mean_top <= zmax);
}
