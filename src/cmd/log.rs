//! `engram replay`, `verify`, `export`, `import`.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::ops::Range;
use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use engram_store::{jsonl, Store};
use serde_json::json;

use crate::table::Table;

/// Prints the events in `range` in order.
pub fn replay(store: &Store, range: Range<u64>, as_json: bool) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut table = Table::new(&["seq", "recorded_at", "type", "event"]);
    for record in store.read_range(range) {
        let record = record?;
        if as_json {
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
    if !as_json {
        if table.is_empty() {
            writeln!(out, "no events in that range")?;
        } else {
            write!(out, "{}", table.render())?;
        }
    }
    out.flush()?;
    Ok(())
}

/// Checks the whole log; exit code 1 if a record is bad.
pub fn verify(data: &Path, as_json: bool) -> anyhow::Result<ExitCode> {
    let store = Store::builder(data)
        .catch_up(false)
        .open()
        .with_context(|| format!("opening the event log in {}", data.display()))?;
    let report = store.verify()?;
    if as_json {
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

/// Writes the log as JSON lines, atomically (temporary file, then rename).
pub fn export(store: &Store, out: &Path, range: Range<u64>) -> anyhow::Result<()> {
    let tmp = out.with_extension("jsonl.partial");
    let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let n = jsonl::export(store, range, BufWriter::new(file))?;
    std::fs::rename(&tmp, out)
        .with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
    println!("exported {n} events to {}", out.display());
    Ok(())
}

/// Appends the events of a JSON-lines file.
pub fn import(store: &Store, file: &Path) -> anyhow::Result<()> {
    let input = File::open(file).with_context(|| format!("opening {}", file.display()))?;
    let range = jsonl::import(store, BufReader::new(input))
        .with_context(|| format!("importing {}", file.display()))?;
    println!(
        "imported {} events as seq {}..{}",
        range.end - range.start,
        range.start,
        range.end
    );
    Ok(())
}
