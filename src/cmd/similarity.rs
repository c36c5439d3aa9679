//! `engram similarity …`: train PointNet, register parts, find the nearest known part.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use engram_events::{cloud_digest, EmbeddingComputed, Event, ObjectObserved, ObjectSource};
use engram_rng::Rng;
use engram_similarity::cloud;
use engram_similarity::train::{self, ClassSampler, TrainConfig};
use engram_store::Store;
use serde_json::json;

use crate::table::Table;

/// How clouds are compared (re-exported for the commands).
pub use engram_similarity::compare::{Comparer, Descriptor, Method, CLOUD_POINTS};

/// The classes for training: the procedural families plus every catalogue part.
fn training_classes() -> Vec<(String, ClassSampler)> {
    let mut classes = train::procedural_classes();
    for part in engram_sim::parts::catalogue() {
        let mesh = part.mesh.clone();
        let sampler: ClassSampler = Box::new(move |n, rng| mesh.sample_surface(n, rng));
        classes.push((format!("part:{}", part.name), sampler));
    }
    classes
}

/// Training settings from the command line.
pub struct TrainArgs {
    /// Output weights file.
    pub out: PathBuf,
    /// Wall-clock limit, minutes.
    pub minutes: f64,
    /// Step limit.
    pub steps: usize,
    /// Points per cloud.
    pub points: usize,
    /// Clouds per step.
    pub batch: usize,
    /// Seed.
    pub seed: u64,
    /// Share of partial (camera-like) training views.
    pub partial: f64,
}

/// `engram similarity train`: pre-trains on the procedural dataset and the catalogue.
pub fn train(args: &TrainArgs, command_line: &str) -> anyhow::Result<()> {
    let classes = training_classes();
    let cfg = TrainConfig {
        points: args.points,
        batch: args.batch,
        steps: args.steps,
        seconds_max: args.minutes * 60.0,
        seed: args.seed,
        partial_fraction: args.partial,
        ..TrainConfig::default()
    };
    eprintln!(
        "pre-training PointNet on {} classes ({} points, batch {})",
        classes.len(),
        cfg.points,
        cfg.batch
    );
    let started = Instant::now();
    let (varmap, _model, report) = train::pretrain(&classes, &cfg, &mut |step, loss| {
        if step % 10 == 0 {
            eprintln!(
                "step {step:5}  loss {loss:.3}  ({:.0} s)",
                started.elapsed().as_secs_f64()
            );
        }
    })?;
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    train::save(&varmap, &args.out)?;
    let names: Vec<&str> = classes.iter().map(|(n, _)| n.as_str()).collect();
    let meta = json!({
        "command": command_line,
        "seed": args.seed,
        "partial_fraction": args.partial,
        "classes": names,
        "points": cfg.points,
        "batch": cfg.batch,
        "steps": report.steps,
        "seconds": report.seconds,
        "clouds_per_s": report.clouds_per_s,
        "loss_first": report.loss_first,
        "loss_last": report.loss_last,
        "train_accuracy_last_10pct": report.train_accuracy,
    });
    let meta_path = args.out.with_extension("json");
    std::fs::write(&meta_path, serde_json::to_string_pretty(&meta)? + "\n")
        .with_context(|| format!("writing {}", meta_path.display()))?;
    println!(
        "trained {} steps in {:.0} s ({:.1} clouds/s); loss {:.3} → {:.3}; train accuracy {:.1} %; wrote {} and {}",
        report.steps,
        report.seconds,
        report.clouds_per_s,
        report.loss_first,
        report.loss_last,
        100.0 * report.train_accuracy,
        args.out.display(),
        meta_path.display()
    );
    Ok(())
}

/// `engram similarity finetune`: a new head on the catalogue parts, early layers frozen.
pub fn finetune(
    source: &crate::model::ModelSource,
    out: &Path,
    minutes: f64,
    steps: usize,
    seed: u64,
) -> anyhow::Result<()> {
    let classes: Vec<(String, ClassSampler)> = training_classes()
        .into_iter()
        .filter(|(n, _)| n.starts_with("part:"))
        .collect();
    let cfg = TrainConfig {
        points: 256,
        batch: 16,
        steps,
        seconds_max: minutes * 60.0,
        seed,
        ..TrainConfig::default()
    };
    // Fine-tuning reads its start from a file: the shipped weights go to one first.
    let shipped_copy;
    let model: &Path = match crate::model::path_of(source) {
        Some(p) => p,
        None => {
            shipped_copy = std::env::temp_dir()
                .join(format!("engram-shipped-{}.safetensors", std::process::id()));
            std::fs::write(&shipped_copy, crate::model::SHIPPED)
                .with_context(|| format!("writing {}", shipped_copy.display()))?;
            &shipped_copy
        }
    };
    let (varmap, _, report) = train::finetune(model, &classes, &cfg, &mut |step, loss| {
        if step % 10 == 0 {
            eprintln!("step {step:5}  loss {loss:.3}");
        }
    })?;
    train::save(&varmap, out)?;
    println!(
        "fine-tuned the head on {} parts: {} steps, loss {:.3} → {:.3}, train accuracy {:.1} %; wrote {}",
        classes.len(),
        report.steps,
        report.loss_first,
        report.loss_last,
        100.0 * report.train_accuracy,
        out.display()
    );
    Ok(())
}

/// The canonical cloud of a catalogue part (seeded by its name).
pub fn part_cloud(part: &engram_sim::parts::Part) -> Vec<[f32; 3]> {
    let seed = part
        .name
        .bytes()
        .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)));
    part.mesh
        .sample_surface(4 * CLOUD_POINTS, &mut Rng::derive(seed, 1))
}

/// Every known part: the catalogue plus every object in the semantic memory with a cloud.
pub fn known_clouds(store: &Store) -> anyhow::Result<Vec<(String, Vec<[f32; 3]>)>> {
    let mut known: Vec<(String, Vec<[f32; 3]>)> = engram_sim::parts::catalogue()
        .iter()
        .map(|p| (p.name.clone(), part_cloud(p)))
        .collect();
    let semantic = store.with_memories(|m| m.semantic().clone())?;
    for (name, entry) in semantic.objects() {
        if entry.cloud.len() >= cloud::CLOUD_POINTS_MIN && !known.iter().any(|(n, _)| n == name) {
            known.push((name.clone(), entry.cloud.clone()));
        }
    }
    Ok(known)
}

/// `engram similarity add`: records the object and its embedding in the log.
pub fn add(store: &Store, name: &str, file: &Path, comparer: &Comparer) -> anyhow::Result<()> {
    let raw = cloud::read(file)?;
    let prepared = cloud::prepare(&raw, CLOUD_POINTS, 0)?;
    let mut events = vec![Event::ObjectObserved(ObjectObserved {
        object: name.to_string(),
        source: ObjectSource::File {
            path: file.display().to_string(),
        },
        cloud_digest: cloud_digest(&prepared),
        cloud: prepared.clone(),
    })];
    if let Descriptor::Vector(vector) = comparer.describe(&prepared)? {
        if comparer.method() == Method::PointNet {
            events.push(Event::EmbeddingComputed(EmbeddingComputed {
                object: name.to_string(),
                model_id: comparer.model_id().to_string(),
                vector,
            }));
        }
    }
    let seqs = store.append_batch(&events)?;
    println!(
        "added {name} ({} points) as events {}..{}",
        raw.len(),
        seqs.start,
        seqs.end
    );
    Ok(())
}

/// `engram similarity query`: the nearest known parts to a cloud.
pub fn query(
    store: &Store,
    name: Option<&str>,
    raw: &[[f32; 3]],
    comparer: &Comparer,
    top: usize,
    as_json: bool,
) -> anyhow::Result<()> {
    let q = comparer.describe(raw)?;
    let mut ranked: Vec<(String, f32)> = known_clouds(store)?
        .into_iter()
        .filter(|(n, _)| Some(n.as_str()) != name)
        .map(|(n, c)| {
            comparer
                .describe(&c)
                .map(|d| (n, comparer.distance(&q, &d)))
        })
        .collect::<Result<_, _>>()?;
    ranked.sort_by(|a, b| a.1.total_cmp(&b.1));
    ranked.truncate(top);
    if as_json {
        let list: Vec<_> = ranked
            .iter()
            .map(|(n, d)| json!({"part": n, "distance": d}))
            .collect();
        println!(
            "{}",
            json!({"query": name, "method": comparer.model_id(), "nearest": list})
        );
    } else {
        let mut t = Table::new(&["rank", "part", "distance"]);
        for (i, (n, d)) in ranked.iter().enumerate() {
            t.row(vec![(i + 1).to_string(), n.clone(), format!("{d:.4}")]);
        }
        print!("{}", t.render());
    }
    Ok(())
}

/// `engram similarity matrix`: distances between all known parts.
pub fn matrix(store: &Store, comparer: &Comparer, as_json: bool) -> anyhow::Result<()> {
    let known = known_clouds(store)?;
    let descriptors: Vec<Descriptor> = known
        .iter()
        .map(|(_, c)| comparer.describe(c))
        .collect::<Result<_, _>>()?;
    let n = known.len();
    let d: Vec<Vec<f32>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| comparer.distance(&descriptors[i], &descriptors[j]))
                .collect()
        })
        .collect();
    if as_json {
        let names: Vec<&str> = known.iter().map(|(n, _)| n.as_str()).collect();
        println!(
            "{}",
            json!({"method": comparer.model_id(), "parts": names, "distances": d})
        );
        return Ok(());
    }
    let mut header = vec!["part", "nearest"];
    let names: Vec<String> = known.iter().map(|(n, _)| n.clone()).collect();
    header.extend(names.iter().map(String::as_str));
    let mut t = Table::new(&header);
    for i in 0..n {
        let nearest = (0..n)
            .filter(|&j| j != i)
            .min_by(|&a, &b| d[i][a].total_cmp(&d[i][b]))
            .map_or(String::new(), |j| names[j].clone());
        let mut row = vec![names[i].clone(), nearest];
        row.extend(d[i].iter().map(|v| format!("{v:.3}")));
        t.row(row);
    }
    print!("{}", t.render());
    Ok(())
}
