//! `engram`: the command line of Engram. The only place that reads arguments, files named
//! by the user and the environment; everything else lives in the library crates.

mod cmd;
mod table;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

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

    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show one of the robot's memories, projected from the log.
    Memory {
        /// Which memory.
        kind: MemoryKind,
        /// Only this object.
        #[arg(long, value_name = "NAME")]
        object: Option<String>,
        /// Episodic: list the trials of this run instead of one line per run.
        #[arg(long, value_name = "RUN")]
        run: Option<u64>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print the events of the log in order.
    Replay {
        /// First seq to print.
        #[arg(long, default_value_t = 0, value_name = "SEQ")]
        from: u64,
        /// Stop before this seq.
        #[arg(long, value_name = "SEQ")]
        until: Option<u64>,
        /// One JSON object per line, in the export format.
        #[arg(long)]
        json: bool,
    },
    /// Check every record of the log: checksums, sequence, decoding.
    Verify {
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write the log as JSON lines (see README, "Export format").
    Export {
        /// Output file.
        #[arg(long, value_name = "FILE.jsonl")]
        out: PathBuf,
        /// First seq to export.
        #[arg(long, default_value_t = 0, value_name = "SEQ")]
        from: u64,
        /// Stop before this seq.
        #[arg(long, value_name = "SEQ")]
        until: Option<u64>,
    },
    /// Append the events of a JSON-lines export to the log (all or nothing).
    Import {
        /// Input file.
        file: PathBuf,
    },
    /// Write a small synthetic session into the log and read its memories back.
    Demo {
        /// Runs per object.
        #[arg(long, default_value_t = 2)]
        runs: u32,
        /// Seed of the whole session.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// The three memories.
#[derive(Debug, Clone, Copy, ValueEnum)]
enum MemoryKind {
    /// Every trial, by object and run.
    Episodic,
    /// The best parameters of every finished run, ranked per object.
    Procedural,
    /// Objects, their point clouds and embeddings.
    Semantic,
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let data = cli.data;
    match cli.command {
        Command::Memory {
            kind,
            object,
            run,
            json,
        } => {
            let store = cmd::open(&data)?;
            let object = object.as_deref();
            match kind {
                MemoryKind::Episodic => cmd::memory::episodic(&store, object, run, json),
                MemoryKind::Procedural => cmd::memory::procedural(&store, object, json),
                MemoryKind::Semantic => cmd::memory::semantic(&store, object, json),
            }?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Replay { from, until, json } => {
            cmd::log::replay(&cmd::open(&data)?, from..until.unwrap_or(u64::MAX), json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Verify { json } => cmd::log::verify(&data, json),
        Command::Export { out, from, until } => {
            cmd::log::export(&cmd::open(&data)?, &out, from..until.unwrap_or(u64::MAX))?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Import { file } => {
            cmd::log::import(&cmd::open(&data)?, &file)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Demo { runs, seed } => {
            cmd::demo::run(&cmd::open(&data)?, runs, seed)?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
