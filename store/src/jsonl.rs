//! The log as JSON lines, for analysis in pandas or R, and back.
//!
//! One record per line, keys in this order:
//! ```text
//! {"seq":12,"type":"trial_evaluated","schema":1,"recorded_at":"2026-12-14T16:07:32.123456Z","payload":{…}}
//! ```
//! A record replicated from another cell of the fleet also carries
//! `"origin":{"cell":"cell-2","seq":40,"recorded_at":"…"}` after `recorded_at`.
//! `type` is the snake_case event name, `schema` its payload version, `recorded_at`
//! RFC 3339 UTC with µs, `payload` the event's fields (trial payloads carry `run` and
//! `iteration`, run payloads carry `run`). This format is stable: fields are only added.

use std::io::{BufRead, Write};
use std::time::{Duration, UNIX_EPOCH};

use engram_events::{Event, EventType, Origin, Record};
use serde::{Deserialize, Serialize};

use crate::error::StoreError;
use crate::log::Store;

#[derive(Serialize)]
struct LineOut<'a> {
    seq: u64,
    #[serde(rename = "type")]
    ty: &'static str,
    schema: u16,
    recorded_at: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    origin: Option<OriginLine>,
    payload: Payload<'a>,
}

#[derive(Serialize, Deserialize)]
struct OriginLine {
    cell: String,
    seq: u64,
    recorded_at: String,
}

#[derive(Serialize)]
#[serde(untagged)]
enum Payload<'a> {
    ObjectObserved(&'a engram_events::ObjectObserved),
    RunStarted(&'a engram_events::RunStarted),
    TrialEvaluated(&'a engram_events::TrialEvaluated),
    RunFinished(&'a engram_events::RunFinished),
    EmbeddingComputed(&'a engram_events::EmbeddingComputed),
}

#[derive(Deserialize)]
struct LineIn {
    seq: u64,
    #[serde(rename = "type")]
    ty: String,
    schema: u16,
    recorded_at: String,
    #[serde(default)]
    origin: Option<OriginLine>,
    payload: serde_json::Value,
}

/// One parsed JSON line: the record's fields as exported.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// The seq in the exported log.
    pub seq: u64,
    /// When it was recorded there, µs since the epoch.
    pub recorded_at_us: u64,
    /// Its origin, if another cell recorded it first.
    pub origin: Option<Origin>,
    /// The (validated) event.
    pub event: Event,
}

/// Formats µs since the epoch as RFC 3339 UTC with µs precision.
pub fn format_time(us: u64) -> String {
    humantime::format_rfc3339_micros(UNIX_EPOCH + Duration::from_micros(us)).to_string()
}

fn parse_time(s: &str) -> Result<u64, String> {
    let t = humantime::parse_rfc3339(s).map_err(|e| format!("recorded_at {s:?}: {e}"))?;
    t.duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .map_err(|_| format!("recorded_at {s:?} is before 1970"))
}

/// One record as a JSON line (without the newline).
pub fn to_line(record: &Record) -> String {
    let payload = match &record.event {
        Event::ObjectObserved(e) => Payload::ObjectObserved(e),
        Event::RunStarted(e) => Payload::RunStarted(e),
        Event::TrialEvaluated(e) => Payload::TrialEvaluated(e),
        Event::RunFinished(e) => Payload::RunFinished(e),
        Event::EmbeddingComputed(e) => Payload::EmbeddingComputed(e),
    };
    let ty = record.event.event_type();
    let line = LineOut {
        seq: record.seq,
        ty: ty.name(),
        schema: ty.schema_version(),
        recorded_at: format_time(record.recorded_at_us),
        origin: record.origin.as_ref().map(|o| OriginLine {
            cell: o.cell.clone(),
            seq: o.seq,
            recorded_at: format_time(o.recorded_at_us),
        }),
        payload,
    };
    // Serialising plain structs of finite numbers and strings cannot fail.
    serde_json::to_string(&line).unwrap_or_default()
}

/// Parses one JSON line into its seq, recorded time, origin and (validated) event.
pub fn from_line(line: &str) -> Result<Line, String> {
    let raw: LineIn = serde_json::from_str(line).map_err(|e| e.to_string())?;
    let ty = EventType::from_name(&raw.ty).ok_or_else(|| format!("unknown type {:?}", raw.ty))?;
    if !ty.schema_versions().contains(&raw.schema) {
        return Err(format!("{} schema {} is not supported", raw.ty, raw.schema));
    }
    let bad = |e: serde_json::Error| format!("{} payload: {e}", raw.ty);
    let p = raw.payload;
    let event = match ty {
        EventType::ObjectObserved => Event::ObjectObserved(serde_json::from_value(p).map_err(bad)?),
        EventType::RunStarted => {
            let mut e: engram_events::RunStarted = serde_json::from_value(p).map_err(bad)?;
            if raw.schema == 1 {
                // As the binary v1 decoder does: no arm, the default heap seed.
                e.arm.clear();
                e.heap_seed = engram_events::RunStarted::default_heap_seed(e.seed);
            }
            if raw.schema < 3 {
                // As the binary decoders of schema ≤ 2 do: no prior, transferred last.
                e.prior = None;
                e.transferred_first = false;
            }
            if raw.schema < 4 {
                // As the binary decoders of schema ≤ 3 do: no engine settings recorded.
                e.engine = None;
            }
            Event::RunStarted(e)
        }
        EventType::TrialEvaluated => Event::TrialEvaluated(serde_json::from_value(p).map_err(bad)?),
        EventType::RunFinished => Event::RunFinished(serde_json::from_value(p).map_err(bad)?),
        EventType::EmbeddingComputed => {
            Event::EmbeddingComputed(serde_json::from_value(p).map_err(bad)?)
        }
    };
    event
        .validate()
        .map_err(|e| format!("invalid {} event: {e}", raw.ty))?;
    let origin = match raw.origin {
        None => None,
        Some(o) => {
            engram_events::check_cell_name(&o.cell).map_err(|e| format!("origin: {e}"))?;
            Some(Origin {
                cell: o.cell,
                seq: o.seq,
                recorded_at_us: parse_time(&o.recorded_at)?,
            })
        }
    };
    Ok(Line {
        seq: raw.seq,
        recorded_at_us: parse_time(&raw.recorded_at)?,
        origin,
        event,
    })
}

/// Writes the records in `range` as JSON lines; returns how many were written.
pub fn export(
    store: &Store,
    range: std::ops::Range<u64>,
    mut out: impl Write,
) -> Result<u64, StoreError> {
    let io = |source| StoreError::Io {
        context: "writing the export".into(),
        source,
    };
    let mut n = 0;
    for record in store.read_range(range) {
        writeln!(out, "{}", to_line(&record?)).map_err(io)?;
        n += 1;
    }
    out.flush().map_err(io)?;
    Ok(n)
}

/// Reads JSON lines and appends their events in one atomic batch, keeping each
/// `recorded_at`. The file's seqs must be contiguous and increasing; the events get the
/// store's next seqs (so importing a full export into an empty store reproduces it).
/// Any bad line aborts the import before anything is written — and so does an event
/// that would merge into what the log already holds: a run id the log already uses
/// (importing the same export twice), or an object the log knows with another cloud.
pub fn import(store: &Store, input: impl BufRead) -> Result<std::ops::Range<u64>, StoreError> {
    let (runs, objects, mut held) = store.with_memories(|m| {
        let runs: std::collections::BTreeSet<u64> = m.episodic().runs().keys().copied().collect();
        let objects: std::collections::BTreeMap<String, Option<u64>> = m
            .semantic()
            .objects()
            .iter()
            .map(|(name, e)| (name.clone(), e.cloud_digest))
            .collect();
        let held: std::collections::BTreeMap<String, u64> = m
            .replication()
            .cells()
            .iter()
            .map(|(cell, p)| (cell.clone(), p.last_seq))
            .collect();
        (runs, objects, held)
    })?;
    let mut events = Vec::new();
    let mut started_here = std::collections::BTreeSet::new();
    let mut previous: Option<u64> = None;
    for (i, line) in input.lines().enumerate() {
        let line_no = i as u64 + 1;
        let line = line.map_err(|source| StoreError::Io {
            context: format!("reading line {line_no}"),
            source,
        })?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |reason: String| StoreError::BadLine {
            line: line_no,
            reason,
        };
        let Line {
            seq,
            recorded_at_us: at,
            origin,
            event,
        } = from_line(&line).map_err(bad)?;
        if let Some(prev) = previous {
            if seq != prev + 1 {
                return Err(bad(format!("seq {seq} does not follow seq {prev}")));
            }
        }
        previous = Some(seq);
        if let Some(o) = &origin {
            if held.get(&o.cell).is_some_and(|last| o.seq <= *last) {
                return Err(bad(format!(
                    "record {} of cell {:?} is already in this log, or out of that cell's order; nothing was imported",
                    o.seq, o.cell
                )));
            }
            // Later records of the cell must follow this one, as on the stream.
            held.insert(o.cell.clone(), o.seq);
        }
        if let Some(run) = event.run().filter(|_| origin.is_none()) {
            if runs.contains(&run) {
                return Err(bad(format!(
                    "run {run} is already in this log (is this export imported already?); nothing was imported"
                )));
            }
        }
        if let Event::RunStarted(e) = &event {
            if !started_here.insert((origin.as_ref().map(|o| o.cell.clone()), e.run)) {
                return Err(bad(format!(
                    "run {} starts twice in this file; nothing was imported",
                    e.run
                )));
            }
        }
        if let Event::ObjectObserved(o) = &event {
            if let Some(Some(known)) = objects.get(&o.object) {
                if *known != o.cloud_digest {
                    return Err(bad(format!(
                        "object {:?} is already in this log with another cloud; nothing was imported",
                        o.object
                    )));
                }
            }
        }
        events.push((at, origin, event));
    }
    let records: Vec<(u64, Option<&Origin>, &Event)> = events
        .iter()
        .map(|(at, o, e)| (*at, o.as_ref(), e))
        .collect();
    store.append_records(&records)
}
