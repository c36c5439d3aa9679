//! `engram`: the command line of Engram. The only place that reads arguments, files named
//! by the user and the environment; everything else lives in the library crates.
//!
//! This file only dispatches: each command's arguments and work live in its module of
//! [`cmd`].

mod cmd;
mod model;
mod progress;
mod space_file;
mod table;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Lifelong Bayesian optimisation of a robot's grasping pipeline, with memory.
#[derive(Debug, Parser)]
#[command(name = "engram", version, about, long_about = None)]
struct Cli {
    /// Data directory holding the event log and the memories.
    #[arg(
        long,
        global = true,
        default_value = "./engram-data",
        value_name = "DIR"
    )]
    data: PathBuf,

    /// Bus domain: processes see each other on the bus only within one domain.
    #[arg(
        long,
        global = true,
        env = "ENGRAM_BUS_DOMAIN",
        default_value = "engram",
        value_name = "NAME"
    )]
    bus_domain: String,

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show one of the robot's memories, projected from the log.
    Memory(cmd::memory::Args),
    /// Print the events of the log in order.
    Replay(cmd::log::ReplayArgs),
    /// Check every record of the log: checksums, sequence, decoding.
    Verify(cmd::log::VerifyArgs),
    /// Write the log as JSON lines (see README, "Export format").
    Export(cmd::log::ExportArgs),
    /// Append the events of a JSON-lines export to the log (all or nothing).
    Import(cmd::log::ImportArgs),
    /// The lifelong loop: part after part on the simulated cell, with transfer.
    Life(cmd::life::Args),
    /// The paper's experiments on the simulated cell (each resumable, like `life`).
    Experiment(cmd::experiment::Args),
    /// The paper's figures and tables from the log: PNG and SVG figures, markdown tables.
    Report(cmd::report::Args),
    /// Run one actor in its own process; the others find it through the bus.
    #[command(subcommand)]
    Actor(cmd::actor::Command),
    /// Talk to the vision side of the bus.
    #[command(subcommand)]
    Vision(cmd::vision::Command),
    /// Tune any black box: one Bayesian-optimisation run, every trial in the log.
    Optimize(cmd::optimize::Args),
    /// The simulated bin-picking cell.
    #[command(subcommand)]
    Sim(cmd::sim::Command),
    /// Visual similarity: PointNet embeddings, nearest known part.
    #[command(subcommand)]
    Similarity(cmd::similarity::Command),
    /// Write a small synthetic session into the log and read its memories back.
    Demo(cmd::demo::Args),
    /// Several cells learn as one: this cell's log replicated over NATS JetStream.
    #[command(subcommand)]
    Fleet(cmd::fleet::Command),
}

/// Joins the bus domain, then hands the command to its module.
fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    engram_bus::domain::use_domain(&cli.bus_domain)?;
    let data = cli.data.as_path();
    match cli.command {
        Command::Memory(a) => cmd::memory::run(data, a),
        Command::Replay(a) => cmd::log::replay(data, a),
        Command::Verify(a) => cmd::log::verify(data, a),
        Command::Export(a) => cmd::log::export(data, a),
        Command::Import(a) => cmd::log::import(data, a),
        Command::Life(a) => cmd::life::run(data, a),
        Command::Experiment(a) => cmd::experiment::run(data, a),
        Command::Report(a) => cmd::report::run(data, a),
        Command::Actor(c) => cmd::actor::run(data, c),
        Command::Vision(c) => cmd::vision::run(c),
        Command::Optimize(a) => cmd::optimize::run(data, a),
        Command::Sim(c) => cmd::sim::run(c),
        Command::Similarity(c) => cmd::similarity::run(data, c),
        Command::Demo(a) => cmd::demo::run(data, a),
        Command::Fleet(c) => cmd::fleet::run(data, c),
    }
}

/// Logs (and tracing spans) go to stderr; `RUST_LOG` chooses what is shown.
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

fn main() -> ExitCode {
    init_tracing();
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_consistent() {
        super::Cli::command().debug_assert();
    }
}
