//! `engram memory episodic|procedural|semantic`.

use std::path::Path;
use std::process::ExitCode;

use clap::ValueEnum;
use engram_events::{Event, ObjectSource};
use engram_store::Store;
use serde_json::{json, Value};

use crate::table::{num, vector, Table};

/// Arguments of `engram memory`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which memory.
    kind: Kind,
    /// Only this object.
    #[arg(long, value_name = "NAME")]
    object: Option<String>,
    /// Episodic: list the trials of this run instead of one line per run.
    #[arg(long, value_name = "RUN")]
    run: Option<u64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// The three memories.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Kind {
    /// Every trial, by object and run.
    Episodic,
    /// The best parameters of every finished run, ranked per object.
    Procedural,
    /// Objects, their point clouds and embeddings.
    Semantic,
}

/// `engram memory`: prints the memory asked for, projected from the log in `data`.
pub fn run(data: &Path, args: Args) -> anyhow::Result<ExitCode> {
    let store = super::open(data)?;
    let object = args.object.as_deref();
    match args.kind {
        Kind::Episodic => episodic(&store, object, args.run, args.json),
        Kind::Procedural => procedural(&store, object, args.json),
        Kind::Semantic => semantic(&store, object, args.json),
    }?;
    Ok(ExitCode::SUCCESS)
}

fn print_json(value: &Value) {
    println!("{value}");
}

/// Runs as one line each, or one run's trials.
pub fn episodic(
    store: &Store,
    object: Option<&str>,
    run: Option<u64>,
    as_json: bool,
) -> anyhow::Result<()> {
    let runs: Vec<(u64, engram_store::EpisodicRun)> = store.with_memories(|m| {
        m.episodic()
            .runs()
            .iter()
            .filter(|(id, r)| {
                object.is_none_or(|o| r.object.as_deref() == Some(o))
                    && run.is_none_or(|x| x == **id)
            })
            .map(|(id, r)| (*id, r.clone()))
            .collect()
    })?;
    if let Some(wanted) = run {
        if runs.is_empty() {
            anyhow::bail!("no run {wanted} in the episodic memory");
        }
    }
    let mut docs = Vec::new();
    let mut table = if run.is_some() {
        Table::new(&[
            "seq",
            "run",
            "iter",
            "phase",
            "score",
            "succ/att",
            "ms",
            "params (unit)",
            "failure",
        ])
    } else {
        Table::new(&[
            "run",
            "object",
            "trials",
            "failed",
            "best score",
            "finished",
        ])
    };
    for (id, r) in &runs {
        let trials = store.trials(*id)?;
        if as_json {
            let list: Vec<Value> = trials
                .iter()
                .map(|(seq, t)| {
                    let mut v = serde_json::to_value(t).unwrap_or_default();
                    v["seq"] = json!(seq);
                    v
                })
                .collect();
            docs.push(json!({
                "run": id,
                "object": r.object,
                "started_seq": r.started_seq,
                "finished_seq": r.finished_seq,
                "space": r.space.map(|d| d.to_string()),
                "arm": r.arm,
                "trials": list,
            }));
        } else if run.is_some() {
            for (seq, t) in &trials {
                table.row(vec![
                    seq.to_string(),
                    t.run.to_string(),
                    t.iteration.to_string(),
                    t.phase.name().into(),
                    num(t.score, 1),
                    format!("{}/{}", t.successes, t.attempts),
                    (t.wall_time_us / 1000).to_string(),
                    vector(&t.unit_params),
                    t.failure.clone().unwrap_or_default(),
                ]);
            }
        } else {
            let failed = trials.iter().filter(|(_, t)| t.failure.is_some()).count();
            let best = trials
                .iter()
                .filter_map(|(_, t)| t.score)
                .fold(None, |b: Option<f64>, s| Some(b.map_or(s, |b| b.max(s))));
            table.row(vec![
                id.to_string(),
                r.object.clone().unwrap_or_else(|| "?".into()),
                trials.len().to_string(),
                failed.to_string(),
                num(best, 1),
                if r.finished_seq.is_some() {
                    "yes"
                } else {
                    "no"
                }
                .into(),
            ]);
        }
    }
    if as_json {
        print_json(&Value::Array(docs));
    } else if table.is_empty() {
        println!(
            "episodic memory: no runs{}",
            object.map(|o| format!(" for {o}")).unwrap_or_default()
        );
    } else {
        print!("{}", table.render());
    }
    Ok(())
}

/// The ranked best parameter sets per object.
pub fn procedural(store: &Store, object: Option<&str>, as_json: bool) -> anyhow::Result<()> {
    let memory = store.with_memories(|m| m.procedural().clone())?;
    let mut docs = Vec::new();
    let mut table = Table::new(&[
        "object",
        "rank",
        "run",
        "final mean",
        "sd",
        "n",
        "predicted",
        "best params",
    ]);
    for (name, entries) in memory.objects() {
        if object.is_some_and(|o| o != name) {
            continue;
        }
        for (rank, e) in entries.iter().enumerate() {
            if as_json {
                docs.push(json!({
                    "object": name,
                    "rank": rank + 1,
                    "run": e.run,
                    "cell": e.cell,
                    "seq": e.seq,
                    "final_mean": e.final_mean,
                    "final_sd": e.final_sd,
                    "final_count": e.final_count,
                    "predicted": e.predicted,
                    "best_params": e.best_params,
                    "best_unit_params": e.best_unit_params,
                }));
            } else {
                table.row(vec![
                    name.clone(),
                    (rank + 1).to_string(),
                    match &e.cell {
                        None => e.run.to_string(),
                        Some(cell) => format!("{cell}:{}", e.run),
                    },
                    num(Some(e.final_mean), 1),
                    num(e.final_sd, 1),
                    e.final_count.to_string(),
                    num(e.predicted, 1),
                    vector(&e.best_params),
                ]);
            }
        }
    }
    if as_json {
        print_json(&Value::Array(docs));
    } else if table.is_empty() {
        println!(
            "procedural memory: no finished runs{}",
            object.map(|o| format!(" for {o}")).unwrap_or_default()
        );
    } else {
        print!("{}", table.render());
    }
    Ok(())
}

fn source_name(source: Option<&ObjectSource>) -> String {
    match source {
        None => "-".into(),
        Some(ObjectSource::Catalogue) => "catalogue".into(),
        Some(ObjectSource::File { path }) => format!("file {path}"),
        Some(ObjectSource::Vision { publisher }) => format!("vision {publisher}"),
    }
}

/// Objects with their clouds and embeddings.
pub fn semantic(store: &Store, object: Option<&str>, as_json: bool) -> anyhow::Result<()> {
    let memory = store.with_memories(|m| m.semantic().clone())?;
    let mut docs = Vec::new();
    let mut table = Table::new(&["object", "source", "points", "digest", "embeddings"]);
    for (name, e) in memory.objects() {
        if object.is_some_and(|o| o != name) {
            continue;
        }
        if as_json {
            let embeddings: serde_json::Map<String, Value> = e
                .embeddings
                .iter()
                .map(|(model, v)| (model.clone(), json!({"seq": v.seq, "vector": v.vector})))
                .collect();
            docs.push(json!({
                "object": name,
                "source": e.source,
                "observed_seq": e.observed_seq,
                "cloud_digest": e.cloud_digest.map(|d| format!("{d:016x}")),
                "cloud": e.cloud,
                "embeddings": embeddings,
            }));
        } else {
            let models: Vec<String> = e
                .embeddings
                .iter()
                .map(|(m, v)| format!("{m} ({}-d)", v.vector.len()))
                .collect();
            table.row(vec![
                name.clone(),
                source_name(e.source.as_ref()),
                e.cloud.len().to_string(),
                e.cloud_digest.map_or("-".into(), |d| format!("{d:016x}")),
                models.join(", "),
            ]);
        }
    }
    if as_json {
        print_json(&Value::Array(docs));
    } else if table.is_empty() {
        println!(
            "semantic memory: no objects{}",
            object.map(|o| format!(" named {o}")).unwrap_or_default()
        );
    } else {
        print!("{}", table.render());
    }
    Ok(())
}

/// A one-line human summary of an event (used by `replay`).
pub fn summary(event: &Event) -> String {
    match event {
        Event::ObjectObserved(e) => format!(
            "{} ({} points, {})",
            e.object,
            e.cloud.len(),
            source_name(Some(&e.source))
        ),
        Event::RunStarted(e) => format!(
            "run {} on {}: {}-d, budget {}/{}/{}, seed {}, {} transferred, {:?} {:?}, {}",
            e.run,
            e.object,
            e.space.dim(),
            e.budget.init,
            e.budget.infill,
            e.budget.final_evals,
            e.seed,
            e.transferred.len(),
            e.infill,
            e.kernel,
            if e.engine.is_some() {
                "engine settings recorded"
            } else {
                "engine settings not recorded (schema-v3 defaults)"
            }
        ),
        Event::TrialEvaluated(e) => match (&e.score, &e.failure) {
            (Some(s), _) => format!(
                "run {} #{} {}: score {s:.1} ({}/{})",
                e.run,
                e.iteration,
                e.phase.name(),
                e.successes,
                e.attempts
            ),
            (None, Some(f)) => format!(
                "run {} #{} {}: failed: {f}",
                e.run,
                e.iteration,
                e.phase.name()
            ),
            (None, None) => format!("run {} #{} {}", e.run, e.iteration, e.phase.name()),
        },
        Event::RunFinished(e) => format!(
            "run {} on {}: final mean {} over {} ({:?})",
            e.run,
            e.object,
            num(e.final_mean(), 1),
            e.final_scores.len(),
            e.termination
        ),
        Event::EmbeddingComputed(e) => {
            format!("{} by {} ({}-d)", e.object, e.model_id, e.vector.len())
        }
    }
}
