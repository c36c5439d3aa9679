//! `engram sim …`: the simulated bin-picking cell from the command line.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use engram_rng::Rng;
use engram_sim::camera::capture;
use engram_sim::cell::Cell;
use engram_sim::eval::{evaluate, Evaluation, SimConfig};
use engram_sim::gripper::Outcome;
use engram_sim::parts::{self, Part};
use engram_sim::pipeline::{plan, GraspParams, PARAMS};
use engram_sim::render::heap_and_depth;
use serde_json::{json, Value};

use crate::table::Table;

/// Which part: a catalogue name, or a mesh file.
pub struct PartChoice {
    /// Catalogue name (or the name given to a mesh file).
    pub name: Option<String>,
    /// OBJ/STL file.
    pub mesh: Option<PathBuf>,
    /// Scale of the mesh file's coordinates to metres.
    pub scale: f32,
}

impl PartChoice {
    fn resolve(&self) -> anyhow::Result<Part> {
        match (&self.name, &self.mesh) {
            (_, Some(path)) => {
                let name = self.name.clone().unwrap_or_else(|| {
                    path.file_stem()
                        .map_or("mesh".into(), |s| s.to_string_lossy().into_owned())
                });
                Ok(parts::load_part(&name, path, self.scale)?)
            }
            (Some(name), None) => parts::part(name).cloned().with_context(|| {
                let known: Vec<&str> = parts::catalogue().iter().map(|p| p.name.as_str()).collect();
                format!("unknown part {name:?}; known parts: {}", known.join(", "))
            }),
            (None, None) => anyhow::bail!("give --part NAME or --mesh FILE"),
        }
    }
}

fn dims(part: &Part) -> [f32; 3] {
    let (lo, hi) = part.mesh.bounds();
    [0, 1, 2].map(|k| 1000.0 * (hi[k] - lo[k]))
}

/// `engram sim parts`.
pub fn list_parts(as_json: bool) {
    if as_json {
        let list: Vec<Value> = parts::catalogue()
            .iter()
            .map(|p| {
                json!({
                    "name": p.name,
                    "description": p.description,
                    "size_mm": dims(p),
                    "collision": format!("{:?}", p.collision).to_lowercase(),
                    "hulls": p.hulls.len(),
                    "triangles": p.mesh.triangles.len(),
                })
            })
            .collect();
        println!("{}", Value::Array(list));
        return;
    }
    let mut t = Table::new(&["name", "size (mm)", "collision", "hulls", "description"]);
    for p in parts::catalogue() {
        let d = dims(p);
        t.row(vec![
            p.name.clone(),
            format!("{:.0}×{:.0}×{:.0}", d[0], d[1], d[2]),
            format!("{:?}", p.collision).to_lowercase(),
            p.hulls.len().to_string(),
            p.description.clone(),
        ]);
    }
    print!("{}", t.render());
}

/// `engram sim params`: the pipeline's parameters, or a space file for `engram optimize`.
pub fn list_params(toml: bool) {
    if toml {
        for p in PARAMS {
            println!(
                "[[param]]\nname = \"{}\"\nlow = {:?}\nhigh = {:?}\nunit = \"{}\"\n",
                p.name, p.low, p.high, p.unit
            );
        }
        return;
    }
    let mut t = Table::new(&["#", "name", "unit", "low", "high", "what it does"]);
    for (i, p) in PARAMS.iter().enumerate() {
        t.row(vec![
            (i + 1).to_string(),
            p.name.into(),
            p.unit.into(),
            p.low.to_string(),
            p.high.to_string(),
            p.doc.into(),
        ]);
    }
    print!("{}", t.render());
}

/// Parses `v1,…,v9` in unit or physical form.
pub fn parse_params(text: &str, unit: bool) -> anyhow::Result<GraspParams> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .with_context(|| format!("{v:?} is not a number"))
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(if unit {
        GraspParams::from_unit(&values)?
    } else {
        GraspParams::from_physical(&values)?
    })
}

fn evaluation_json(part: &str, e: &Evaluation) -> Value {
    let attempts: Vec<Value> = e
        .attempts
        .iter()
        .map(|a| {
            json!({
                "outcome": a.outcome.name(),
                "reason": match &a.outcome { Outcome::NoGrasp(w) => Some(w.clone()), _ => None },
                "grasp": a.plan.map(|p| json!({"x": p.centre[0], "y": p.centre[1], "tip_z": p.tip_z, "yaw": p.yaw, "opening": p.opening})),
                "steps": a.steps,
            })
        })
        .collect();
    json!({"part": part, "score": e.score, "successes": e.successes, "attempts": attempts, "steps": e.steps})
}

/// `engram sim eval`.
pub fn eval(
    choice: &PartChoice,
    params: &GraspParams,
    attempts: usize,
    seed: u64,
    as_json: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(attempts > 0, "--attempts must be at least 1");
    let part = choice.resolve()?;
    let t = std::time::Instant::now();
    let e = evaluate(&part, params, &SimConfig::default(), attempts, seed);
    if as_json {
        println!("{}", evaluation_json(&part.name, &e));
        return Ok(());
    }
    let mut table = Table::new(&["attempt", "outcome", "detail"]);
    for (i, a) in e.attempts.iter().enumerate() {
        let detail = match (&a.outcome, &a.plan) {
            (Outcome::NoGrasp(w), _) => w.clone(),
            (Outcome::DoublePick(n), _) => format!("{n} parts lifted"),
            (_, Some(p)) => format!(
                "at ({:.3}, {:.3}) m, opening {:.1} mm",
                p.centre[0],
                p.centre[1],
                1000.0 * p.opening
            ),
            _ => String::new(),
        };
        table.row(vec![(i + 1).to_string(), a.outcome.name().into(), detail]);
    }
    print!("{}", table.render());
    println!(
        "{}: {}/{} grasps succeeded = {:.1} % ({:.2} s)",
        part.name,
        e.successes,
        e.attempts.len(),
        e.score,
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `engram sim cloud`: the part's surface sampled to `points` points, as ASCII PLY;
/// with `partial`, the view a top-down camera gets of it in a random pose.
pub fn cloud(
    choice: &PartChoice,
    points: usize,
    partial: bool,
    seed: u64,
    out: &Path,
) -> anyhow::Result<()> {
    anyhow::ensure!(points >= 16, "--points must be at least 16, got {points}");
    let part = choice.resolve()?;
    let mut rng = Rng::derive(seed, 7);
    let mut cloud = part.mesh.sample_surface(points, &mut rng);
    if partial {
        let posed = engram_similarity::dataset::random_pose(&cloud, &mut rng);
        cloud = engram_similarity::dataset::top_view(&posed, 32, 0.0005, &mut rng);
    }
    std::fs::write(out, engram_similarity::cloud::to_ply_ascii(&cloud))
        .with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} points of {} to {}",
        cloud.len(),
        part.name,
        out.display()
    );
    Ok(())
}

/// `engram sim render`.
pub fn render(
    choice: &PartChoice,
    params: &GraspParams,
    seed: u64,
    out: &Path,
) -> anyhow::Result<()> {
    let part = choice.resolve()?;
    let config = SimConfig::default();
    let cell = Cell::heap(&part, &config.cell, &mut Rng::derive(seed, 1));
    let depth = capture(&cell, &config.camera, &mut Rng::derive(seed, 2));
    let planned = plan(&depth, params, &config.setup());
    let img = heap_and_depth(&cell, &depth, planned.as_ref().ok(), &config.setup(), 2);
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut encoder = png::Encoder::new(
        std::io::BufWriter::new(file),
        img.width as u32,
        img.height as u32,
    );
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.write_header()?.write_image_data(&img.data)?;
    match planned {
        Ok(p) => println!(
            "wrote {} ({} parts; grasp at ({:.3}, {:.3}) m, opening {:.1} mm)",
            out.display(),
            cell.parts().len(),
            p.centre[0],
            p.centre[1],
            1000.0 * p.opening
        ),
        Err(why) => println!(
            "wrote {} ({} parts; {why})",
            out.display(),
            cell.parts().len()
        ),
    }
    Ok(())
}

/// `engram sim evaluator`: the black-box protocol on stdin/stdout; trial N uses heap
/// seed `derive(seed, N)`, so every evaluation meets a new heap, reproducibly.
pub fn evaluator(choice: &PartChoice, attempts: usize, seed: u64) -> anyhow::Result<()> {
    let part = choice.resolve()?;
    let config = SimConfig::default();
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let reply = match serde_json::from_str::<Value>(&line) {
            Err(e) => json!({"error": format!("not JSON: {e}")}),
            Ok(request) => {
                let trial = request.get("trial").and_then(Value::as_u64).unwrap_or(0);
                let values: Option<Vec<f64>> = request
                    .get("params")
                    .and_then(Value::as_array)
                    .map(|a| a.iter().filter_map(Value::as_f64).collect());
                match values.map(|v| GraspParams::from_physical(&v)) {
                    None => json!({"error": "request has no \"params\" array"}),
                    Some(Err(e)) => json!({"error": e.to_string()}),
                    Some(Ok(params)) => {
                        let e = evaluate(
                            &part,
                            &params,
                            &config,
                            attempts,
                            Rng::derive(seed, trial).next_u64(),
                        );
                        json!({"score": e.score, "attempts": e.attempts.len(), "successes": e.successes})
                    }
                }
            }
        };
        writeln!(stdout, "{reply}")?;
        stdout.flush()?;
    }
    Ok(())
}
