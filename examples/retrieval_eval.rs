//! Top-1 retrieval accuracy of PointNet, Chamfer and D2, on full and partial clouds.
//!
//! `cargo run --release --example retrieval_eval -- [MODEL.safetensors [MODEL_B.safetensors]]`
//!
//! With a second model, it is measured on the same queries as `pointnet-b`, and the two
//! are compared query by query (exact McNemar test on the discordant queries).
//!
//! Procedural classes: the known set is one instance per class; queries are 4 held-out
//! instances per class (new dimensions, new samples). Simulated parts: the known set is
//! each part's canonical cloud; queries are a fresh sample of the full surface, and the
//! partial, noisy view a top-down camera gets of the part in a random pose. Held-out
//! parts (`engram_sim::parts::held_out`, never in training): the known set is every
//! catalogue and held-out part's canonical cloud, queries are the held-out parts' own
//! fresh samples, full and partial; and for each held-out part, whether the nearest
//! catalogue part is the one it was drawn after and differs from in shape.

use std::time::Instant;

use engram_rng::Rng;
use engram_similarity::fused::FastEmbedder;
use engram_similarity::{baseline, cloud, dataset, train};

type Cloud = Vec<[f32; 3]>;
/// Clouds with their labels (class or part index).
type Labelled = [(usize, Cloud)];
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

/// The top-down partial view (with `noise`) of each cloud in a random pose, labels kept.
fn partial_views(full: &Labelled, noise: f32, rng: &mut Rng) -> Vec<(usize, Cloud)> {
    full.iter()
        .map(|(l, c)| {
            (
                *l,
                dataset::top_view(&dataset::random_pose(c, rng), 32, noise, rng),
            )
        })
        .collect()
}

/// Per query, whether its nearest known cloud has its label; and ms per query.
fn hits(m: &Method, known: &[(usize, Cloud)], queries: &[(usize, Cloud)]) -> (Vec<bool>, f64) {
    let prep = |c: &Cloud| {
        let p = cloud::prepare(c, 1024, 3).expect("valid cloud");
        let d = (m.describe)(&p);
        (p, d)
    };
    let k: Vec<(usize, (Cloud, Vec<f32>))> = known.iter().map(|(l, c)| (*l, prep(c))).collect();
    let t = Instant::now();
    let mut out = Vec::new();
    for (label, q) in queries {
        let qd = prep(q);
        let best = k
            .iter()
            .min_by(|a, b| distance(m, &qd, &a.1).total_cmp(&distance(m, &qd, &b.1)))
            .map(|(l, _)| *l);
        out.push(best == Some(*label));
    }
    let per_query_ms = 1e3 * t.elapsed().as_secs_f64() / queries.len() as f64;
    (out, per_query_ms)
}

fn percent(h: &[bool]) -> f64 {
    100.0 * h.iter().filter(|x| **x).count() as f64 / h.len().max(1) as f64
}

/// Two-sided exact McNemar p-value: `b` queries only the first got right, `c` only the
/// second (binomial(b + c, 1/2) on the smaller count, doubled, capped at 1).
fn mcnemar(b: usize, c: usize) -> f64 {
    let n = b + c;
    let choose =
        |n: usize, k: usize| (0..k).fold(1.0f64, |acc, i| acc * (n - i) as f64 / (i + 1) as f64);
    let tail: f64 = (0..=b.min(c)).map(|k| choose(n, k)).sum::<f64>() / 2f64.powi(n as i32);
    (2.0 * tail).min(1.0)
}

fn main() {
    let model_path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/pointnet.safetensors").to_string()
    });
    let model = train::load(std::path::Path::new(&model_path)).expect("PointNet weights");
    let fast = FastEmbedder::new(&model).expect("fold");
    let second = std::env::args().nth(2).map(|p| {
        let m = train::load(std::path::Path::new(&p)).expect("PointNet weights (second model)");
        FastEmbedder::new(&m).expect("fold")
    });
    let mut methods = vec![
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
    if let Some(fast_b) = &second {
        methods.push(Method {
            name: "pointnet-b",
            describe: Box::new(move |c: &Cloud| fast_b.embed(c)),
            cloud_distance: false,
        });
    }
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
    let proc_partial = partial_views(&proc_full, 0.01, &mut rng);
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
    let parts_partial = partial_views(&parts_full, 0.0005, &mut rng);
    let held = engram_sim::parts::held_out();
    let everyone: Vec<&engram_sim::parts::Part> = parts.iter().chain(held).collect();
    let all_known: Vec<(usize, Cloud)> = everyone
        .iter()
        .enumerate()
        .map(|(i, p)| (i, part_cloud(p, 1)))
        .collect();
    let held_full: Vec<(usize, Cloud)> = (0..held.len())
        .flat_map(|i| (0..3).map(move |s| (parts.len() + i, s)))
        .map(|(i, s)| (i, part_cloud(everyone[i], 10 + s)))
        .collect();
    let held_partial = partial_views(&held_full, 0.0005, &mut rng);
    println!("top-1 retrieval accuracy (%) and time per query (ms, against all known)");
    println!("| method | procedural full | procedural partial | sim parts full | sim parts partial | held-out parts full | held-out parts partial | ms/query (parts) |");
    println!("|---|---|---|---|---|---|---|---|");
    let sets: [(&str, &Labelled, &Labelled); 6] = [
        ("procedural full", &proc_known, &proc_full),
        ("procedural partial", &proc_known, &proc_partial),
        ("sim parts full", &parts_known, &parts_full),
        ("sim parts partial", &parts_known, &parts_partial),
        ("held-out parts full", &all_known, &held_full),
        ("held-out parts partial", &all_known, &held_partial),
    ];
    let mut all_hits = Vec::new();
    for m in &methods {
        let per_set: Vec<(Vec<bool>, f64)> = sets.iter().map(|(_, k, q)| hits(m, k, q)).collect();
        let cells: Vec<String> = per_set
            .iter()
            .map(|(h, _)| format!("{:.1}", percent(h)))
            .collect();
        println!(
            "| {} | {} | {:.1} |",
            m.name,
            cells.join(" | "),
            per_set[2].1
        );
        all_hits.push(per_set);
    }
    if let Some(b) = methods.iter().position(|m| m.name == "pointnet-b") {
        println!("\npointnet (first model) against pointnet-b, query by query");
        println!("| queries | first right | pointnet-b right | only first | only pointnet-b | exact McNemar p |");
        println!("|---|---|---|---|---|---|");
        for (i, (name, _, q)) in sets.iter().enumerate() {
            let (x, y) = (&all_hits[0][i].0, &all_hits[b][i].0);
            let only_x = x.iter().zip(y).filter(|(a, b)| **a && !**b).count();
            let only_y = x.iter().zip(y).filter(|(a, b)| !**a && **b).count();
            let right = |h: &[bool]| h.iter().filter(|v| **v).count();
            println!(
                "| {name} | {}/{n} | {}/{n} | {only_x} | {only_y} | {:.3} |",
                right(x),
                right(y),
                mcnemar(only_x, only_y),
                n = q.len()
            );
        }
    }
    siblings(&methods, parts, held);
}

/// For each held-out part, the nearest catalogue part by each method (and by PointNet
/// with size): is it the part it was drawn after?
fn siblings(
    methods: &[Method],
    parts: &[engram_sim::parts::Part],
    held: &[engram_sim::parts::Part],
) {
    let canonical = |p: &engram_sim::parts::Part| {
        let raw = p.mesh.sample_surface(4096, &mut Rng::derive(1, 1));
        (
            cloud::size(&raw),
            cloud::prepare(&raw, 1024, 3).expect("valid cloud"),
        )
    };
    let known: Vec<_> = parts.iter().map(canonical).collect();
    // Each method's description of every known part, computed once.
    let described: Vec<Vec<(Cloud, Vec<f32>)>> = methods
        .iter()
        .map(|m| {
            known
                .iter()
                .map(|(_, c)| (c.clone(), (m.describe)(c)))
                .collect()
        })
        .collect();
    println!("\nnearest catalogue part of each held-out part (its sibling in brackets)");
    let mut names: Vec<String> = methods.iter().map(|m| m.name.to_string()).collect();
    names.insert(1, format!("{} + size", methods[0].name));
    println!("| held-out [sibling] | {} |", names.join(" | "));
    println!("|---|{}---|", "---|".repeat(methods.len()));
    let mut found = vec![0usize; methods.len() + 1];
    for (p, (_, sibling)) in held.iter().zip(engram_sim::parts::HELD_OUT_SIBLINGS) {
        let (size, q) = canonical(p);
        let mut row = format!("| {} [{sibling}] |", p.name);
        for (mi, m) in methods.iter().enumerate() {
            let qd = (q.clone(), (m.describe)(&q));
            let scored: Vec<(f32, &str, f32)> = known
                .iter()
                .zip(&described[mi])
                .zip(parts)
                .map(|(((s, _), k), part)| {
                    let shape = distance(m, &qd, k);
                    let sized = engram_similarity::compare::with_size(shape, size, *s);
                    (shape, part.name.as_str(), sized)
                })
                .collect();
            let by = |key: fn(&(f32, &str, f32)) -> f32| {
                scored
                    .iter()
                    .min_by(|a, b| key(a).total_cmp(&key(b)))
                    .map(|t| t.1)
                    .unwrap_or("-")
            };
            let shape_best = by(|t| t.0);
            found[mi] += usize::from(shape_best == sibling);
            row.push_str(&format!(" {shape_best} |"));
            if mi == 0 {
                let sized_best = by(|t| t.2);
                found[methods.len()] += usize::from(sized_best == sibling);
                row.push_str(&format!(" {sized_best} |"));
            }
        }
        println!("{row}");
    }
    let total = held.len();
    let counts: Vec<String> = found.iter().map(|k| format!("{k}/{total}")).collect();
    println!(
        "siblings found: {} ({}, then pointnet + size)",
        counts.join(", "),
        methods
            .iter()
            .map(|m| m.name)
            .collect::<Vec<_>>()
            .join(", ")
    );
}
