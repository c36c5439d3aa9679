//! `engram actor …` and `engram vision send`: one actor alone in its process, found by
//! the others through the bus.

use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use actix::prelude::*;
use anyhow::Context;
use engram_bus::{Bus, NearestAnswer, Topic};
use engram_events::ObjectSource;
use engram_similarity_actor::{CloudLimits, Listen, Observe};
use engram_store::Store;
use serde_json::json;

use engram_life::grasp_space;
use engram_similarity::compare::Comparer;

use super::similarity::part_cloud;
use crate::progress;

/// Waits until Ctrl-C (or SIGTERM), then stops `arbiters` and waits for them.
fn serve_until_stopped(system: &actix_rt::SystemRunner, arbiters: Vec<Arbiter>) {
    let stop = progress::stop_flag();
    system.block_on(async move {
        while !stop.load(Ordering::SeqCst) {
            actix_rt::time::sleep(Duration::from_millis(50)).await;
        }
    });
    for a in &arbiters {
        a.stop();
    }
    for a in arbiters {
        let _ = a.join();
    }
}

/// `engram actor evaluator`: the evaluator and its robot, until stopped.
pub fn evaluator(backend: engram_robot_actor::Backend) -> anyhow::Result<ExitCode> {
    let system = actix_rt::System::new();
    let arbiter = Arbiter::new();
    let handle = arbiter.handle();
    let addr = system.block_on(async move {
        engram_evaluator_actor::start(backend, 1, grasp_space(), "engram-evaluator", &handle)
    })?;
    println!(
        "evaluator ready: answering {} on {} (Ctrl-C to stop)",
        Topic::TrialRequest.service(),
        Topic::TrialResult.service()
    );
    serve_until_stopped(&system, vec![arbiter]);
    drop(addr);
    Ok(ExitCode::SUCCESS)
}

/// `engram actor similarity`: registers the catalogue, then every cloud from the bus.
pub fn similarity(store: Store, comparer: Comparer, max_points: usize) -> anyhow::Result<ExitCode> {
    let system = actix_rt::System::new();
    let arbiters: Vec<Arbiter> = (0..2).map(|_| Arbiter::new()).collect();
    let (h0, h1) = (arbiters[0].handle(), arbiters[1].handle());
    let limits = CloudLimits {
        max_points,
        ..CloudLimits::default()
    };
    system.block_on(async move {
        let memory = engram_memory_actor::start(store, true, &h0);
        let similarity = engram_similarity_actor::start(comparer, memory, Listen::Bus(limits), &h1)
            .context("starting the similarity actor")?;
        for part in engram_sim::parts::catalogue() {
            similarity
                .send(Observe {
                    object: part.name.clone(),
                    cloud: part_cloud(part),
                    source: ObjectSource::Catalogue,
                })
                .await
                .map_err(|_| anyhow::anyhow!("the similarity actor stopped"))?
                .map_err(|e| anyhow::anyhow!("registering {}: {e}", part.name))?;
        }
        anyhow::Ok(())
    })?;
    println!(
        "similarity ready: registering clouds from {}, answering on {} (Ctrl-C to stop)",
        Topic::VisionCloud.service(),
        Topic::SimilarityNearest.service()
    );
    serve_until_stopped(&system, arbiters);
    Ok(ExitCode::SUCCESS)
}

/// `engram vision send`: publishes a cloud and prints the answer to it.
pub fn send_cloud(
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
