//! Top-1 retrieval accuracy of PointNet, Chamfer and D2, on full and partial clouds.
//!
//! `cargo run --release --example retrieval_eval -- [MODEL.safetensors]`
//!
//! Procedural classes: the known set is one instance per class; queries are 4 held-out
//! instances per class (new dimensions, new samples). Simulated parts: the known set is
//! each part's canonical cloud; queries are a fresh sample of the full surface, and the
//! partial, noisy view a top-down camera gets of the part in a random pose.

use std::time::Instant;

use engram_rng::Rng;
use engram_similarity::fused::FastEmbedder;
use engram_similarity::{baseline, cloud, dataset, train};

type Cloud = Vec<[f32; 3]>;
type Describe<'a> = Box<dyn Fn(&Cloud) -> Vec<f32> + 'a>;

struct Method<'a> {
    name: &'static str,
    describe: Describe<'a>,
    cloud_distance: bool,
}

fn distance(m: &Method, a: &(Cloud, Vec<f32>), b: &(Cloud, Vec<f32>)) -> f32 {
    if m.cloud_distance {
        baseline::chamfer(&a.0, &b.0)
    } else if m.name == "d2" {
        baseline::l1(&a.1, &b.1)
    } else {
        baseline::l2(&a.1, &b.1)
    }
}

fn accuracy(m: &Method, known: &[(usize, Cloud)], queries: &[(usize, Cloud)]) -> (f64, f64) {
    let prep = |c: &Cloud| {
        let p = cloud::prepare(c, 1024, 3).expect("valid cloud");
        let d = (m.describe)(&p);
        (p, d)
    };
    let k: Vec<(usize, (Cloud, Vec<f32>))> = known.iter().map(|(l, c)| (*l, prep(c))).collect();
    let t = Instant::now();
    let mut correct = 0;
    for (label, q) in queries {
        let qd = prep(q);
        let best = k
            .iter()
            .min_by(|a, b| distance(m, &qd, &a.1).total_cmp(&distance(m, &qd, &b.1)))
            .map(|(l, _)| *l);
        correct += usize::from(best == Some(*label));
    }
    let per_query_ms = 1e3 * t.elapsed().as_secs_f64() / queries.len() as f64;
    (100.0 * correct as f64 / queries.len() as f64, per_query_ms)
}

fn main() {
    let model_path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/pointnet.safetensors").to_string()
    });
    let model = train::load(std::path::Path::new(&model_path)).expect("PointNet weights");
    let fast = FastEmbedder::new(&model).expect("fold");
    let methods = [
        Method {
            name: "pointnet",
            describe: Box::new(|c: &Cloud| fast.embed(c)),
            cloud_distance: false,
        },
        Method {
            name: "chamfer",
            describe: Box::new(|_: &Cloud| Vec::new()),
            cloud_distance: true,
        },
        Method {
            name: "d2",
            describe: Box::new(|c: &Cloud| baseline::d2_histogram(c, 0)),
            cloud_distance: false,
        },
    ];
    let mut rng = Rng::new(2026);
    let n_classes = dataset::CLASSES.len();
    let proc_known: Vec<(usize, Cloud)> = (0..n_classes)
        .map(|l| (l, dataset::instance(l, 2048, &mut rng)))
        .collect();
    let proc_full: Vec<(usize, Cloud)> = (0..4 * n_classes)
        .map(|i| {
            (
                i % n_classes,
                dataset::instance(i % n_classes, 2048, &mut rng),
            )
        })
        .collect();
    let proc_partial: Vec<(usize, Cloud)> = proc_full
        .iter()
        .map(|(l, c)| {
            (
                *l,
                dataset::top_view(&dataset::random_pose(c, &mut rng), 32, 0.01, &mut rng),
            )
        })
        .collect();
    let parts = engram_sim::parts::catalogue();
    let part_cloud = |p: &engram_sim::parts::Part, seed: u64| {
        p.mesh.sample_surface(4096, &mut Rng::derive(seed, 1))
    };
    let parts_known: Vec<(usize, Cloud)> = parts
        .iter()
        .enumerate()
        .map(|(i, p)| (i, part_cloud(p, 1)))
        .collect();
    let parts_full: Vec<(usize, Cloud)> = parts
        .iter()
        .enumerate()
        .flat_map(|(i, _)| (0..3).map(move |s| (i, s)))
        .map(|(i, s)| (i, part_cloud(&parts[i], 10 + s)))
        .collect();
    let parts_partial: Vec<(usize, Cloud)> = parts_full
        .iter()
        .map(|(i, c)| {
            (
                *i,
                dataset::top_view(&dataset::random_pose(c, &mut rng), 32, 0.0005, &mut rng),
            )
        })
        .collect();
    println!("top-1 retrieval accuracy (%) and time per query (ms, against all known)");
    println!("| method | procedural full | procedural partial | sim parts full | sim parts partial | ms/query (parts) |");
    println!("|---|---|---|---|---|---|");
    for m in &methods {
        let (a, _) = accuracy(m, &proc_known, &proc_full);
        let (b, _) = accuracy(m, &proc_known, &proc_partial);
        let (c, ms) = accuracy(m, &parts_known, &parts_full);
        let (d, _) = accuracy(m, &parts_known, &parts_partial);
        println!(
            "| {} | {a:.1} | {b:.1} | {c:.1} | {d:.1} | {ms:.1} |",
            m.name
        );
    }
}
