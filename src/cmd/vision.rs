//! `engram vision send`: the vision side of the bus, from the command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Subcommand;
use engram_bus::{Bus, NearestAnswer, Topic};
use serde_json::json;

/// Vision commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Publish a cloud on `engram/vision/cloud` and print the similarity actor's answer.
    Send {
        /// The object's name.
        #[arg(long)]
        name: String,
        /// The cloud (PLY, XYZ or CSV).
        #[arg(long, value_name = "FILE")]
        cloud: PathBuf,
        /// How long to wait for the answer.
        #[arg(long, default_value = "20s", value_parser = humantime::parse_duration)]
        timeout: Duration,
        /// Print the answer as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// `engram vision …`: runs one subcommand; exit code 1 if the cloud was refused.
pub fn run(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Send {
            name,
            cloud,
            timeout,
            json,
        } => send_cloud(&name, &cloud, timeout, json),
    }
}

/// `engram vision send`: publishes a cloud and prints the answer to it.
fn send_cloud(
    name: &str,
    file: &Path,
    timeout: Duration,
    as_json: bool,
) -> anyhow::Result<ExitCode> {
    let raw = engram_similarity::cloud::read(file)?;
    let bus = Bus::join("engram-vision-send")?;
    let answers = bus.inbox::<NearestAnswer>(Topic::SimilarityNearest)?;
    let publisher = bus.cloud_publisher(raw.len())?;
    let frame = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_micros() as u64);
    let deadline = Instant::now() + timeout;
    // The subscriber may not be connected yet when this process has just joined:
    // publish until someone receives it.
    while publisher.send(frame, name, &raw)? == 0 {
        anyhow::ensure!(
            Instant::now() < deadline,
            "nobody subscribes to {} (is `engram actor similarity` or `engram life --vision` running?)",
            Topic::VisionCloud.service()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let Some(a) = answers.next(left)? else {
            anyhow::bail!("no answer to frame {frame} within {timeout:?}");
        };
        if a.frame != frame {
            continue;
        }
        let text = |t: &engram_bus::Text| t.get().unwrap_or("").to_string();
        let ok = a.status == NearestAnswer::OK;
        if as_json {
            println!(
                "{}",
                json!({
                    "frame": frame,
                    "accepted": ok,
                    "object": text(&a.object),
                    "nearest": text(&a.nearest),
                    "distance": if a.distance.is_finite() { Some(a.distance) } else { None },
                    "registered_seq": a.registered_seq,
                    "reason": text(&a.reason),
                })
            );
        } else if ok {
            println!(
                "{} registered (seq {}); nearest known part: {} (distance {:.4})",
                text(&a.object),
                a.registered_seq,
                text(&a.nearest),
                a.distance
            );
        } else {
            println!("refused: {}", text(&a.reason));
        }
        return Ok(if ok {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
}
