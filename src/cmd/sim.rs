//! `engram sim …`: the simulated bin-picking cell from the command line.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Subcommand;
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

/// Subcommands of `engram sim`.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the built-in parts.
    Parts {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// List the grasp pipeline's 9 parameters (`--toml`: as a space file for `optimize`).
    Params {
        /// Print a space file.
        #[arg(long)]
        toml: bool,
    },
    /// Score one parameter set: K grasp attempts on a fresh heap.
    Eval {
        #[command(flatten)]
        part: PartArgs,
        /// v1,…,v9 in physical units (or in [0, 1] with --unit).
        #[arg(long, value_name = "V1,…,V9", allow_hyphen_values = true)]
        params: String,
        /// The values are in [0, 1].
        #[arg(long)]
        unit: bool,
        /// Grasp attempts.
        #[arg(long, default_value_t = 15)]
        attempts: usize,
        /// Seed of the heap and the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print one JSON line.
        #[arg(long)]
        json: bool,
    },
    /// Write a part's point cloud as a PLY file (for `similarity add`, the vision bus).
    Cloud {
        #[command(flatten)]
        part: PartArgs,
        /// Output file.
        #[arg(long, value_name = "FILE.ply")]
        out: PathBuf,
        /// Points sampled on the surface.
        #[arg(long, default_value_t = 2048)]
        points: usize,
        /// Only what a top-down camera sees of the part in a random pose.
        #[arg(long)]
        partial: bool,
        /// Seed of the sampling (and the pose).
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Draw the heap and the depth image with the chosen grasp to a PNG.
    Render {
        #[command(flatten)]
        part: PartArgs,
        /// Output file.
        #[arg(long, value_name = "FILE.png")]
        out: PathBuf,
        /// Parameters (physical) of the grasp to draw; default: the middle of every range.
        #[arg(long, value_name = "V1,…,V9", allow_hyphen_values = true)]
        params: Option<String>,
        /// The values are in [0, 1].
        #[arg(long)]
        unit: bool,
        /// Seed of the heap.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Serve the cell as a black box on stdin/stdout (JSON lines) for `engram optimize`.
    Evaluator {
        #[command(flatten)]
        part: PartArgs,
        /// Grasp attempts per evaluation.
        #[arg(long, default_value_t = 15)]
        attempts: usize,
        /// Base seed; trial N gets its own heap.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// Which part a `sim` command uses: a catalogue name, or a mesh file.
#[derive(Debug, clap::Args)]
pub struct PartArgs {
    /// A part of the built-in catalogue (see `engram sim parts`).
    #[arg(long, value_name = "NAME", required_unless_present = "mesh")]
    part: Option<String>,
    /// Your own part, as an OBJ or STL mesh (decomposed by V-HACD).
    #[arg(long, value_name = "FILE")]
    mesh: Option<PathBuf>,
    /// Scale from the mesh file's units to metres (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
}

impl PartArgs {
    fn resolve(&self) -> anyhow::Result<Part> {
        match (&self.part, &self.mesh) {
            (_, Some(path)) => {
                let name = self.part.clone().unwrap_or_else(|| {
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

/// `engram sim …`: runs one subcommand.
pub fn run(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Parts { json } => list_parts(json),
        Command::Params { toml } => list_params(toml),
        Command::Eval {
            part,
            params,
            unit,
            attempts,
            seed,
            json,
        } => eval(&part, &parse_params(&params, unit)?, attempts, seed, json)?,
        Command::Render {
            part,
            out,
            params,
            unit,
            seed,
        } => {
            let params = match params {
                Some(p) => parse_params(&p, unit)?,
                None => GraspParams::from_unit(&[0.5; 9])?,
            };
            render(&part, &params, seed, &out)?;
        }
        Command::Cloud {
            part,
            out,
            points,
            partial,
            seed,
        } => cloud(&part, points, partial, seed, &out)?,
        Command::Evaluator {
            part,
            attempts,
            seed,
        } => evaluator(&part, attempts, seed)?,
    }
    Ok(ExitCode::SUCCESS)
}

fn dims(part: &Part) -> [f32; 3] {
    let (lo, hi) = part.mesh.bounds();
    [0, 1, 2].map(|k| 1000.0 * (hi[k] - lo[k]))
}

/// `engram sim parts`.
fn list_parts(as_json: bool) {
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
fn list_params(toml: bool) {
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
fn parse_params(text: &str, unit: bool) -> anyhow::Result<GraspParams> {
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
fn eval(
    choice: &PartArgs,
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
fn cloud(
    choice: &PartArgs,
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
fn render(choice: &PartArgs, params: &GraspParams, seed: u64, out: &Path) -> anyhow::Result<()> {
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
fn evaluator(choice: &PartArgs, attempts: usize, seed: u64) -> anyhow::Result<()> {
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
