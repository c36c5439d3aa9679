//! `engram replay`, `verify`, `export`, `import`.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use engram_store::{jsonl, salvage, snapshot};
use serde_json::json;

use crate::table::Table;

/// Arguments of `engram replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// First seq to print.
    #[arg(long, default_value_t = 0, value_name = "SEQ")]
    from: u64,
    /// Stop before this seq.
    #[arg(long, value_name = "SEQ")]
    until: Option<u64>,
    /// One JSON object per line, in the export format.
    #[arg(long)]
    json: bool,
}

/// Arguments of `engram verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Read the database files as raw bytes, without sled, and report every record that
    /// can still be read and every seq that cannot (for a store sled cannot open).
    /// Never writes.
    #[arg(long)]
    salvage: bool,
}

/// Arguments of `engram export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Output file.
    #[arg(long, value_name = "FILE.jsonl")]
    out: PathBuf,
    /// First seq to export.
    #[arg(long, default_value_t = 0, value_name = "SEQ")]
    from: u64,
    /// Stop before this seq.
    #[arg(long, value_name = "SEQ")]
    until: Option<u64>,
    /// Export what can be read of a damaged store, read as raw bytes without sled (see
    /// `verify --salvage`); the seqs that cannot be read are named. Never writes the store.
    #[arg(long)]
    salvage: bool,
}

/// Arguments of `engram import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Input file.
    file: PathBuf,
}

/// The seqs from `from` up to (not including) `until`, or to the end of the log.
fn seqs(from: u64, until: Option<u64>) -> Range<u64> {
    from..until.unwrap_or(u64::MAX)
}

/// `engram replay`: prints the events of the log in `data` in order.
pub fn replay(data: &Path, args: ReplayArgs) -> anyhow::Result<ExitCode> {
    let store = super::open(data)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut table = Table::new(&["seq", "recorded_at", "type", "event"]);
    for record in store.read_range(seqs(args.from, args.until)) {
        let record = record?;
        if args.json {
            writeln!(out, "{}", jsonl::to_line(&record))?;
        } else {
            table.row(vec![
                record.seq.to_string(),
                jsonl::format_time(record.recorded_at_us),
                record.event.event_type().name().into(),
                super::memory::summary(&record.event),
            ]);
        }
    }
    if !args.json {
        if table.is_empty() {
            writeln!(out, "no events in that range")?;
        } else {
            write!(out, "{}", table.render())?;
        }
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// `engram verify`: checks every record of the log in `data`; exit code 1 if one is bad.
pub fn verify(data: &Path, args: VerifyArgs) -> anyhow::Result<ExitCode> {
    if args.salvage {
        return verify_salvage(data, args.json);
    }
    // A copy: sled's recovery rewrites a damaged file on open; verify never writes.
    let scratch = tempfile::tempdir().context("making a scratch folder")?;
    let store = match snapshot::open_copy(data, scratch.path()) {
        Ok(store) => store,
        Err(e @ engram_store::StoreError::Locked { .. }) => return Err(e.into()),
        Err(e) => {
            let hint = "the database cannot be opened; `engram verify --salvage` reads what it still holds";
            if args.json {
                println!(
                    "{}",
                    json!({"ok": false, "good_records": null, "first_bad_seq": null,
                           "problem": e.to_string(), "hint": hint})
                );
            } else {
                println!("log is damaged: {e}\n{hint}");
            }
            return Ok(ExitCode::FAILURE);
        }
    };
    let report = store.verify()?;
    if args.json {
        println!(
            "{}",
            json!({
                "ok": report.is_ok(),
                "good_records": report.good_records,
                "first_bad_seq": report.first_bad_seq(),
                "problem": report.first_problem.as_ref().map(|p| p.to_string()),
            })
        );
    } else if let Some(problem) = &report.first_problem {
        println!(
            "log is damaged: {} good records, first problem at seq {}: {problem}",
            report.good_records,
            report.first_bad_seq().unwrap_or(report.good_records)
        );
    } else {
        println!(
            "log ok: {} records, seq 0..{}, no gaps, every checksum holds",
            report.good_records, report.good_records
        );
    }
    Ok(if report.is_ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// `engram export`: writes the log in `data` as JSON lines, atomically (temporary
/// file, then rename).
pub fn export(data: &Path, args: ExportArgs) -> anyhow::Result<ExitCode> {
    let (out, range) = (&args.out, seqs(args.from, args.until));
    let (n, missing) = write_durably(out, |w| {
        if args.salvage {
            let found = salvage::salvage(data)?;
            let mut n = 0;
            for record in found.records.values().filter(|r| range.contains(&r.seq)) {
                writeln!(w, "{}", jsonl::to_line(record))?;
                n += 1;
            }
            Ok((n, found.missing()))
        } else {
            // A copy, as for verify: export never writes the store.
            let scratch = tempfile::tempdir().context("making a scratch folder")?;
            let store = snapshot::open_copy(data, scratch.path()).with_context(|| {
                format!(
                    "opening the event log in {} (if it is damaged, try `engram export --salvage`)",
                    data.display()
                )
            })?;
            Ok((jsonl::export(&store, range.clone(), w)?, Vec::new()))
        }
    })?;
    println!("exported {n} events to {}", out.display());
    if !missing.is_empty() {
        println!("unreadable seqs (not exported): {}", ranges(&missing));
    }
    Ok(ExitCode::SUCCESS)
}

/// Writes `out` through a temporary file that is flushed and fsynced before it is
/// renamed into place (and the folder fsynced after), so a crash leaves either the old
/// file or the whole new one.
fn write_durably<T>(
    out: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    let tmp = out.with_extension("jsonl.partial");
    let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = BufWriter::new(file);
    let value = write(&mut w)?;
    let file = w
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("writing {}", tmp.display()))?;
    file.sync_all()
        .with_context(|| format!("syncing {}", tmp.display()))?;
    std::fs::rename(&tmp, out)
        .with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing {}", dir.display()))?;
    Ok(value)
}

/// `a..b, c..d` for people.
fn ranges(r: &[Range<u64>]) -> String {
    r.iter()
        .map(|r| format!("{}..{}", r.start, r.end))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `engram verify --salvage`: what can be read of the store without sled.
fn verify_salvage(data: &Path, as_json: bool) -> anyhow::Result<ExitCode> {
    let found = salvage::salvage(data)?;
    let missing = found.missing();
    if as_json {
        println!(
            "{}",
            json!({
                "ok": missing.is_empty(),
                "readable_records": found.records.len(),
                "acknowledged": found.acknowledged,
                "missing": missing.iter().map(|r| [r.start, r.end]).collect::<Vec<_>>(),
                "files": found.files.iter().map(|(f, n)| json!({"file": f, "bytes": n})).collect::<Vec<_>>(),
            })
        );
    } else {
        println!(
            "salvage: {} readable records{}",
            found.records.len(),
            found
                .acknowledged
                .map(|a| format!(" of {a} acknowledged"))
                .unwrap_or_default()
        );
        if missing.is_empty() {
            println!("no seq is missing");
        } else {
            println!("unreadable seqs: {}", ranges(&missing));
        }
    }
    Ok(if missing.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// `engram import`: appends the events of a JSON-lines file to the log in `data`, all
/// or nothing.
pub fn import(data: &Path, args: ImportArgs) -> anyhow::Result<ExitCode> {
    let store = super::open(data)?;
    let file = &args.file;
    let input = File::open(file).with_context(|| format!("opening {}", file.display()))?;
    let range = jsonl::import(&store, BufReader::new(input))
        .with_context(|| format!("importing {}", file.display()))?;
    println!(
        "imported {} events as seq {}..{}",
        range.end - range.start,
        range.start,
        range.end
    );
    Ok(ExitCode::SUCCESS)
}
