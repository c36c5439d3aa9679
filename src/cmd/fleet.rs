//! `engram fleet join|status|sync|run|leave`: this cell's place in a fleet.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context;
use engram_fleet::status::status_blocking;
use engram_fleet::{FleetConfig, Replicator, StatsSnapshot};

use crate::progress;
use crate::table::Table;

/// `engram fleet …`.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Join a fleet: check the servers, create the fleet's stream if needed, and
    /// remember the fleet in the data directory (`fleet.json`).
    Join(JoinArgs),
    /// Each cell's records: on the stream, in this log, and how far behind.
    Status {
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Publish this cell's records and receive the others', until in sync; then exit.
    Sync {
        /// Give up after this long.
        #[arg(long, default_value = "2m", value_parser = humantime::parse_duration)]
        timeout: Duration,
    },
    /// Replicate until Ctrl-C (a cell that only shares what it has, or a fleet relay).
    Run,
    /// Forget the fleet (the log keeps every record received; the stream keeps ours).
    Leave,
}

/// Arguments of `engram fleet join`.
#[derive(Debug, clap::Args)]
pub struct JoinArgs {
    /// The fleet's NATS servers, comma-separated: nats://HOST:PORT, or tls://HOST:PORT.
    #[arg(long, value_name = "URL")]
    url: String,
    /// This cell's name: unique in the fleet, ASCII letters, digits, '-' and '_'.
    #[arg(long, value_name = "NAME")]
    cell: String,
    /// The fleet's name (several fleets can share servers).
    #[arg(long, value_name = "NAME", default_value = "engram")]
    fleet: String,
    /// A NATS credentials file (JWT + nkey seed), passed to the client.
    #[arg(long, value_name = "FILE")]
    creds: Option<PathBuf>,
    /// A PEM file of root certificates for the servers' TLS (implies TLS).
    #[arg(long, value_name = "FILE")]
    tls_ca: Option<PathBuf>,
    /// Replicas of the fleet's stream if this cell creates it (3 on a 3-server cluster).
    #[arg(long, default_value_t = 1)]
    replicas: usize,
}

/// `engram fleet`: dispatches the subcommand.
pub fn run(data: &Path, command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Join(args) => join(data, args),
        Command::Status { json } => status(data, json),
        Command::Sync { timeout } => {
            anyhow::ensure!(
                timeout <= Duration::from_secs(7 * 24 * 3600),
                "--timeout must be at most 7 days"
            );
            sync(data, timeout)
        }
        Command::Run => replicate_until_stopped(data),
        Command::Leave => leave(data),
    }
}

/// The fleet this data directory joined, or an error saying how to join one.
pub fn joined(data: &Path) -> anyhow::Result<FleetConfig> {
    FleetConfig::load(data)?.with_context(|| {
        format!(
            "{} has not joined a fleet: run `engram --data {} fleet join --url nats://HOST:4222 --cell NAME` first",
            data.display(),
            data.display()
        )
    })
}

/// An absolute path to an existing file (remembered in `fleet.json`, so it must not
/// depend on the directory a later command runs in).
fn existing_file(flag: &str, path: Option<PathBuf>) -> anyhow::Result<Option<PathBuf>> {
    path.map(|p| {
        anyhow::ensure!(p.is_file(), "{flag} {}: no such file", p.display());
        std::fs::canonicalize(&p).with_context(|| format!("{flag} {}", p.display()))
    })
    .transpose()
}

fn join(data: &Path, args: JoinArgs) -> anyhow::Result<ExitCode> {
    let config = FleetConfig {
        url: args.url,
        cell: args.cell,
        fleet: args.fleet,
        creds: existing_file("--creds", args.creds)?,
        tls_ca: existing_file("--tls-ca", args.tls_ca)?,
        replicas: args.replicas,
    };
    config.validate()?;
    if let Some(old) = FleetConfig::load(data)? {
        anyhow::ensure!(
            old.cell == config.cell,
            "this log is cell {:?} of fleet {:?}; a cell keeps its name (its records are known by it): `engram fleet leave` first to join as another cell",
            old.cell,
            old.fleet
        );
    }
    // Open the store first: it must be ours to write, and readable.
    let store = super::open(data)?;
    let status = status_blocking(&config, &store)
        .with_context(|| format!("checking the fleet at {}", config.url))?;
    if let Some(on_stream) = status.published_last_seq {
        anyhow::ensure!(
            status.own_last_seq.is_some_and(|own| own >= on_stream),
            "the stream already holds records of a cell {:?} up to seq {on_stream}, beyond this log's own ({:?}): another data directory uses this name; choose another --cell",
            config.cell,
            status.own_last_seq
        );
    }
    config.save(data)?;
    println!(
        "joined fleet {} as cell {} ({} other cells on the stream); `engram fleet sync` or `engram life --fleet` to take part",
        config.fleet,
        config.cell,
        status.cells.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn status(data: &Path, json: bool) -> anyhow::Result<ExitCode> {
    let config = joined(data)?;
    let store = super::open(data)?;
    let s = status_blocking(&config, &store)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "cell {} of fleet {} at {}: {} own records (last seq {}), {} on the stream, {} not yet",
        s.cell,
        s.fleet,
        s.url,
        s.own_records,
        s.own_last_seq.map_or("-".into(), |x| x.to_string()),
        s.published,
        s.unpublished
    );
    let mut t = Table::new(&[
        "cell",
        "on stream",
        "last seq",
        "received",
        "received up to",
        "lag",
    ]);
    let opt = |x: Option<u64>| x.map_or("-".into(), |x| x.to_string());
    for c in &s.cells {
        t.row(vec![
            c.cell.clone(),
            c.on_stream.to_string(),
            opt(c.last_seq),
            c.received.to_string(),
            opt(c.received_last_seq),
            c.lag.to_string(),
        ]);
    }
    if !t.is_empty() {
        print!("{}", t.render());
    }
    Ok(ExitCode::SUCCESS)
}

fn print_counters(s: &StatsSnapshot) {
    println!(
        "published {}, received {} ({} duplicates skipped, {} refused, {} too large to publish)",
        s.published, s.received, s.duplicates, s.refused, s.too_large
    );
}

fn sync(data: &Path, timeout: Duration) -> anyhow::Result<ExitCode> {
    let config = joined(data)?;
    let store = super::open(data)?;
    let replicator = Replicator::start(config.clone(), store.clone())?;
    let in_sync = replicator.wait_in_sync(&store, timeout);
    let last_error = replicator.stats().last_error;
    let stats = replicator.stop()?;
    print_counters(&stats);
    if !in_sync {
        anyhow::bail!(
            "not in sync with fleet {} after {} (last error: {}); run it again to go on",
            config.fleet,
            humantime::format_duration(timeout),
            last_error.as_deref().unwrap_or("none")
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn replicate_until_stopped(data: &Path) -> anyhow::Result<ExitCode> {
    let config = joined(data)?;
    let store = super::open(data)?;
    let replicator = Replicator::start(config.clone(), store)?;
    eprintln!(
        "cell {} replicating with fleet {} at {}; Ctrl-C to stop",
        config.cell, config.fleet, config.url
    );
    let stop = progress::stop_flag();
    let mut last = Instant::now();
    while !stop.load(Ordering::SeqCst) && !replicator.is_finished() {
        std::thread::sleep(Duration::from_millis(100));
        if last.elapsed() > Duration::from_secs(30) {
            last = Instant::now();
            let s = replicator.stats();
            tracing::info!(published = s.published, received = s.received, "fleet");
        }
    }
    let stats = replicator.stop()?;
    print_counters(&stats);
    Ok(ExitCode::SUCCESS)
}

fn leave(data: &Path) -> anyhow::Result<ExitCode> {
    match FleetConfig::load(data)? {
        None => println!("{} is in no fleet", data.display()),
        Some(old) => {
            FleetConfig::remove(data)?;
            println!(
                "cell {} left fleet {}: its log keeps every record received, the stream keeps its records",
                old.cell, old.fleet
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Starts replicating for `engram life --fleet` and friends.
pub fn start_for(data: &Path, store: &engram_store::Store) -> anyhow::Result<Replicator> {
    let config = joined(data)?;
    Ok(Replicator::start(config, store.clone())?)
}
