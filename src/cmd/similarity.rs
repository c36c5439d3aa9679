//! `engram similarity …`: train PointNet, register parts, find the nearest known part.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use engram_events::ObjectSource;
use engram_rng::Rng;
use engram_similarity::cloud;
use engram_similarity::train::{self, ClassSampler, TrainConfig};
use engram_similarity_actor::{registration, Decision};
use engram_store::Store;
use serde_json::json;

use super::args::CompareArgs;
use crate::table::Table;

/// How clouds are compared (re-exported for the commands).
pub use engram_similarity::compare::{with_size, Comparer, Descriptor, CLOUD_POINTS};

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

/// The layers `engram similarity finetune` re-trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Layers {
    /// conv5 and the head: the embedding moves (the paper's).
    Conv5,
    /// The head alone: the embedding stays the pre-trained one.
    Head,
}

/// Subcommands of `engram similarity`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Pre-train PointNet on the procedural dataset plus the catalogue parts.
    Train(TrainArgs),
    /// Re-train conv5 and a new head on the catalogue parts, the layers before conv5
    /// frozen (the paper's fine-tuning; `--layers head` keeps the embedding).
    Finetune {
        /// Pre-trained weights.
        #[arg(long, value_name = "FILE.safetensors")]
        model: Option<PathBuf>,
        /// Output weights (default: DATA/models/pointnet.safetensors, where the model
        /// search finds it).
        #[arg(long, value_name = "FILE.safetensors")]
        out: Option<PathBuf>,
        /// Wall-clock limit in minutes.
        #[arg(long, default_value_t = 3.0)]
        minutes: f64,
        /// Step limit.
        #[arg(long, default_value_t = 100_000)]
        steps: usize,
        /// Seed of the data.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// What is re-trained.
        #[arg(long, value_enum, default_value_t = Layers::Conv5)]
        layers: Layers,
    },
    /// Register a part seen as a point cloud (PLY, XYZ, CSV): an event in the log.
    Add {
        /// Its name.
        #[arg(long)]
        name: String,
        /// The cloud file.
        #[arg(long, value_name = "FILE")]
        cloud: PathBuf,
        #[command(flatten)]
        compare: CompareArgs,
    },
    /// The known parts nearest to a part or a cloud.
    Query {
        /// A known part.
        #[arg(long, conflicts_with = "cloud", required_unless_present = "cloud")]
        part: Option<String>,
        /// A cloud file.
        #[arg(long, value_name = "FILE")]
        cloud: Option<PathBuf>,
        /// How many to list.
        #[arg(long, default_value_t = 5)]
        top: usize,
        #[command(flatten)]
        compare: CompareArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The distance table over all known parts.
    Matrix {
        #[command(flatten)]
        compare: CompareArgs,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Arguments of `engram similarity train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Output weights, a .json with the run's facts beside it (default:
    /// DATA/models/pointnet.safetensors, where the model search finds it; the weights
    /// built into the binary are `models/pointnet.safetensors` of the checkout).
    #[arg(long, value_name = "FILE.safetensors")]
    out: Option<PathBuf>,
    /// Wall-clock limit in minutes.
    #[arg(long, default_value_t = 15.0)]
    minutes: f64,
    /// Step limit.
    #[arg(long, default_value_t = 100_000)]
    steps: usize,
    /// Points per training cloud.
    #[arg(long, default_value_t = 256)]
    points: usize,
    /// Clouds per step.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Seed of the data.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Share of training clouds shown as partial top-down camera views.
    #[arg(long, default_value_t = 0.5)]
    partial: f64,
}

/// `engram similarity …`: runs one subcommand on the data directory `data`.
pub fn run(data: &Path, command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Train(args) => {
            let line = std::env::args().collect::<Vec<_>>().join(" ");
            let out = args.out.clone().unwrap_or_else(|| default_out(data));
            train(&args, &out, &line)?;
        }
        Command::Finetune {
            model,
            out,
            minutes,
            steps,
            seed,
            layers,
        } => {
            let source = crate::model::find(model.as_deref(), data)?;
            let out = out.unwrap_or_else(|| default_out(data));
            let layers = match layers {
                Layers::Conv5 => train::FineTune::Conv5,
                Layers::Head => train::FineTune::Head,
            };
            finetune(&source, &out, minutes, steps, seed, layers)?;
        }
        Command::Add {
            name,
            cloud,
            compare,
        } => {
            let comparer = compare.comparer(data)?;
            add(&super::open(data)?, &name, &cloud, &comparer)?;
        }
        Command::Query {
            part,
            cloud,
            top,
            compare,
            json,
        } => {
            let comparer = compare.comparer(data)?;
            let store = super::open(data)?;
            // A file's units are its own: its size is unknown, so it is compared by shape.
            let (raw, size_m) = match (&part, &cloud) {
                (_, Some(file)) => (engram_similarity::cloud::read(file)?, None),
                (Some(name), None) => known_clouds(&store)?
                    .into_iter()
                    .find(|k| k.name == *name)
                    .map(|k| (k.cloud, k.size_m))
                    .ok_or_else(|| anyhow::anyhow!("no known part named {name:?}"))?,
                (None, None) => anyhow::bail!("give --part NAME or --cloud FILE"),
            };
            query(
                &store,
                part.as_deref(),
                (&raw, size_m),
                &comparer,
                top,
                json,
            )?;
        }
        Command::Matrix { compare, json } => {
            let comparer = compare.comparer(data)?;
            matrix(&super::open(data)?, &comparer, json)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `engram similarity train`: pre-trains on the procedural dataset and the catalogue.
/// Where trained weights go by default: where the model search looks.
fn default_out(data: &Path) -> PathBuf {
    data.join("models").join(crate::model::FILE_NAME)
}

fn train(args: &TrainArgs, out: &Path, command_line: &str) -> anyhow::Result<()> {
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
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    train::save(&varmap, out)?;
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
    let meta_path = out.with_extension("json");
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
        out.display(),
        meta_path.display()
    );
    Ok(())
}

/// `engram similarity finetune`: conv5 and a new head (or the head alone) on the
/// catalogue parts, the layers before frozen.
fn finetune(
    source: &crate::model::ModelSource,
    out: &Path,
    minutes: f64,
    steps: usize,
    seed: u64,
    layers: train::FineTune,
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
    let (varmap, _, report) = train::finetune(model, &classes, &cfg, layers, &mut |step, loss| {
        if step % 10 == 0 {
            eprintln!("step {step:5}  loss {loss:.3}");
        }
    })?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    train::save(&varmap, out)?;
    println!(
        "fine-tuned {} on {} parts: {} steps, loss {:.3} → {:.3}, train accuracy {:.1} %; wrote {}",
        match layers {
            train::FineTune::Conv5 => "conv5 and the head",
            train::FineTune::Head => "the head",
        },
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

/// A part the robot can compare with: its cloud and, when known, its size in metres.
pub struct Known {
    /// Its name.
    pub name: String,
    /// Its cloud (in metres for the catalogue, prepared for the semantic memory's).
    pub cloud: Vec<[f32; 3]>,
    /// Its size (`cloud::size` in metres), `None` if unknown.
    pub size_m: Option<f32>,
}

/// Every known part: the catalogue plus every object in the semantic memory with a cloud.
pub fn known_clouds(store: &Store) -> anyhow::Result<Vec<Known>> {
    let mut known: Vec<Known> = engram_sim::parts::catalogue()
        .iter()
        .map(|p| {
            let cloud = part_cloud(p);
            Known {
                name: p.name.clone(),
                size_m: cloud::size(&cloud),
                cloud,
            }
        })
        .collect();
    let semantic = store.with_memories(|m| m.semantic().clone())?;
    for (name, entry) in semantic.objects() {
        if entry.cloud.len() >= cloud::CLOUD_POINTS_MIN && !known.iter().any(|k| k.name == *name) {
            known.push(Known {
                name: name.clone(),
                cloud: entry.cloud.clone(),
                size_m: entry.size_m,
            });
        }
    }
    Ok(known)
}

/// `engram similarity add`: records the object and its embedding in the log.
fn add(store: &Store, name: &str, file: &Path, comparer: &Comparer) -> anyhow::Result<()> {
    let raw = cloud::read(file)?;
    let source = ObjectSource::File {
        path: file.display().to_string(),
    };
    anyhow::ensure!(
        engram_sim::parts::part(name).is_none(),
        "{name:?} is a part of the built-in catalogue; choose another name"
    );
    // The same registration as the similarity actor's, with its duplicate check. A
    // file's units are its own (metres or millimetres): its size is not recorded, so it
    // is compared by shape alone.
    let events = registration::events(comparer, name, &raw, None, source)?;
    let semantic = store.with_memories(|m| m.semantic().clone())?;
    if let Some((digest, source)) = registration::identity(&events) {
        if registration::decide(&semantic, name, digest, source)? == Decision::Known {
            println!("{name} is already known with this very cloud; nothing added");
            return Ok(());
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
fn query(
    store: &Store,
    name: Option<&str>,
    (raw, size_m): (&[[f32; 3]], Option<f32>),
    comparer: &Comparer,
    top: usize,
    as_json: bool,
) -> anyhow::Result<()> {
    let q = comparer.describe(raw)?;
    let mut ranked: Vec<(String, f32)> = known_clouds(store)?
        .into_iter()
        .filter(|k| Some(k.name.as_str()) != name)
        .map(|k| {
            comparer.describe(&k.cloud).map(|d| {
                let shape = comparer.distance(&q, &d);
                (k.name, with_size(shape, size_m, k.size_m))
            })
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
fn matrix(store: &Store, comparer: &Comparer, as_json: bool) -> anyhow::Result<()> {
    let known = known_clouds(store)?;
    let descriptors: Vec<Descriptor> = known
        .iter()
        .map(|k| comparer.describe(&k.cloud))
        .collect::<Result<_, _>>()?;
    let n = known.len();
    let d: Vec<Vec<f32>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    let shape = comparer.distance(&descriptors[i], &descriptors[j]);
                    with_size(shape, known[i].size_m, known[j].size_m)
                })
                .collect()
        })
        .collect();
    if as_json {
        let names: Vec<&str> = known.iter().map(|k| k.name.as_str()).collect();
        println!(
            "{}",
            json!({"method": comparer.model_id(), "parts": names, "distances": d})
        );
        return Ok(());
    }
    let mut header = vec!["part", "nearest"];
    let names: Vec<String> = known.iter().map(|k| k.name.clone()).collect();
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
