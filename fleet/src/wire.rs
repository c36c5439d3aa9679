//! The records on the fleet's stream: subjects, headers, and the checks a received
//! message must pass before it may enter the log. Pure: no client, no I/O.
//!
//! A cell publishes each of its own records on `engram.<fleet>.events.<cell>` with
//! ```text
//! Nats-Msg-Id   <cell>.<seq>     JetStream stores a retried publish once
//! Engram-Cell   <cell>
//! Engram-Seq    <seq>            the record's seq in the cell's own log
//! Engram-Prev   <seq> | -        the seq of the cell's record before it: a gap shows
//! payload       the record's envelope exactly as the cell stores it (CRC over <seq>)
//! ```
//! Nothing on the stream is trusted: the subject and headers must agree, the payload
//! must be a valid envelope for the seq the headers name (its checksum covers it), of
//! at most [`MESSAGE_BYTES_MAX`], and must not itself carry an origin (a cell
//! publishes only what it recorded itself).

use engram_events::{envelope, DecodeError, Origin, Record};
use engram_store::Replicated;

/// Largest message a cell publishes or accepts, bytes: half of NATS's default
/// `max_payload` (a record of a 40 000-point cloud fits; a larger one stays local).
pub const MESSAGE_BYTES_MAX: usize = 512 << 10;
/// Header: the publishing cell.
pub const HEADER_CELL: &str = "Engram-Cell";
/// Header: the record's seq in the publishing cell's log.
pub const HEADER_SEQ: &str = "Engram-Seq";
/// Header: the seq of the publishing cell's previous record, or `-`.
pub const HEADER_PREV: &str = "Engram-Prev";

/// The subject cell `cell` of fleet `fleet` publishes its records on.
pub fn events_subject(fleet: &str, cell: &str) -> String {
    format!("engram.{fleet}.events.{cell}")
}

/// The subjects of every cell's records in fleet `fleet`.
pub fn events_wildcard(fleet: &str) -> String {
    format!("engram.{fleet}.events.*")
}

/// The NATS message id of record `seq` of `cell`: what JetStream de-duplicates on.
pub fn message_id(cell: &str, seq: u64) -> String {
    format!("{cell}.{seq}")
}

/// A message ready to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Outgoing {
    /// Its subject.
    pub subject: String,
    /// Its message id.
    pub id: String,
    /// Headers besides the id, as (name, value).
    pub headers: Vec<(&'static str, String)>,
    /// The record's envelope.
    pub payload: Vec<u8>,
}

/// Why a record was not published.
#[derive(Debug, thiserror::Error)]
pub enum PublishRefusal {
    /// The record is another cell's: a cell publishes only its own.
    #[error("record {0} came from another cell")]
    Foreign(u64),
    /// Its envelope is larger than a message may be.
    #[error("record {seq} is {len} bytes, more than a fleet message's {MESSAGE_BYTES_MAX}")]
    TooLarge {
        /// The record.
        seq: u64,
        /// Its size.
        len: usize,
    },
    /// The record could not be encoded.
    #[error("record {seq}: {source}")]
    Encode {
        /// The record.
        seq: u64,
        /// Why.
        source: engram_events::EncodeError,
    },
}

/// The message for this cell's own `record`, whose predecessor among its own records
/// was `prev`.
pub fn outgoing(
    fleet: &str,
    cell: &str,
    record: &Record,
    prev: Option<u64>,
) -> Result<Outgoing, PublishRefusal> {
    if record.origin.is_some() {
        return Err(PublishRefusal::Foreign(record.seq));
    }
    let payload =
        envelope::encode(record.seq, record.recorded_at_us, &record.event).map_err(|source| {
            PublishRefusal::Encode {
                seq: record.seq,
                source,
            }
        })?;
    if payload.len() > MESSAGE_BYTES_MAX {
        return Err(PublishRefusal::TooLarge {
            seq: record.seq,
            len: payload.len(),
        });
    }
    Ok(Outgoing {
        subject: events_subject(fleet, cell),
        id: message_id(cell, record.seq),
        headers: vec![
            (HEADER_CELL, cell.to_owned()),
            (HEADER_SEQ, record.seq.to_string()),
            (
                HEADER_PREV,
                prev.map_or_else(|| "-".into(), |p| p.to_string()),
            ),
        ],
        payload: payload.to_vec(),
    })
}

/// Why a message from the stream was refused. It names what was wrong; the cell acks
/// it (so it is not redelivered), counts it and goes on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// The subject is not `engram.<fleet>.events.<cell>`.
    #[error("subject {0:?} is not one of this fleet's record subjects")]
    Subject(String),
    /// A header is missing.
    #[error("header {0} is missing")]
    MissingHeader(&'static str),
    /// A header does not parse.
    #[error("header {name} = {value:?} is malformed")]
    BadHeader {
        /// The header.
        name: &'static str,
        /// Its value.
        value: String,
    },
    /// The subject and the cell header disagree.
    #[error("subject names cell {subject:?}, header {HEADER_CELL} names {header:?}")]
    CellMismatch {
        /// From the subject.
        subject: String,
        /// From the header.
        header: String,
    },
    /// The message is larger than [`MESSAGE_BYTES_MAX`].
    #[error("message of {len} bytes exceeds the limit of {MESSAGE_BYTES_MAX}")]
    TooLarge {
        /// Its size.
        len: usize,
    },
    /// The payload is not a valid record for the seq the headers name.
    #[error("payload is not a valid record {seq} of cell {cell:?}: {source}")]
    Record {
        /// The cell.
        cell: String,
        /// The seq.
        seq: u64,
        /// What failed.
        source: DecodeError,
    },
    /// The payload carries an origin: it is a relay of a third cell's record.
    #[error(
        "record {seq} of cell {cell:?} carries an origin: cells publish only their own records"
    )]
    Relayed {
        /// The cell.
        cell: String,
        /// The seq.
        seq: u64,
    },
}

/// What a received message is.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    /// This cell's own record, come back: nothing to do.
    Own,
    /// Another cell's record, to append.
    Record(Box<Replicated>),
}

fn parse_seq(name: &'static str, value: &str) -> Result<u64, Refusal> {
    value.parse().map_err(|_| Refusal::BadHeader {
        name,
        value: value.chars().take(64).collect(),
    })
}

/// Checks a message received on `subject` with headers `header(name)` and `payload`.
pub fn incoming<'a>(
    fleet: &str,
    own_cell: &str,
    subject: &str,
    header: impl Fn(&str) -> Option<&'a str>,
    payload: &[u8],
) -> Result<Incoming, Refusal> {
    if payload.len() > MESSAGE_BYTES_MAX {
        return Err(Refusal::TooLarge { len: payload.len() });
    }
    let prefix = format!("engram.{fleet}.events.");
    let subject_cell = subject
        .strip_prefix(&prefix)
        .filter(|c| engram_events::check_cell_name(c).is_ok())
        .ok_or_else(|| Refusal::Subject(subject.chars().take(200).collect()))?;
    let cell = header(HEADER_CELL).ok_or(Refusal::MissingHeader(HEADER_CELL))?;
    if cell != subject_cell {
        return Err(Refusal::CellMismatch {
            subject: subject_cell.to_owned(),
            header: cell.chars().take(64).collect(),
        });
    }
    if cell == own_cell {
        return Ok(Incoming::Own);
    }
    let seq = parse_seq(
        HEADER_SEQ,
        header(HEADER_SEQ).ok_or(Refusal::MissingHeader(HEADER_SEQ))?,
    )?;
    let prev = match header(HEADER_PREV).ok_or(Refusal::MissingHeader(HEADER_PREV))? {
        "-" => None,
        p => Some(parse_seq(HEADER_PREV, p)?),
    };
    let record = envelope::decode(seq, payload).map_err(|source| Refusal::Record {
        cell: cell.to_owned(),
        seq,
        source,
    })?;
    if record.origin.is_some() {
        return Err(Refusal::Relayed {
            cell: cell.to_owned(),
            seq,
        });
    }
    Ok(Incoming::Record(Box::new(Replicated {
        origin: Origin {
            cell: cell.to_owned(),
            seq,
            recorded_at_us: record.recorded_at_us,
        },
        prev,
        event: record.event,
    })))
}

#[cfg(test)]
mod tests {
    use super::*;
    use engram_events::{EmbeddingComputed, Event};

    fn record(seq: u64) -> Record {
        Record {
            seq,
            recorded_at_us: 1_700_000_000_000_000 + seq,
            origin: None,
            event: Event::EmbeddingComputed(EmbeddingComputed {
                object: "peg".into(),
                model_id: "m".into(),
                vector: vec![seq as f32],
            }),
        }
    }

    fn receive(out: &Outgoing, own: &str) -> Result<Incoming, Refusal> {
        let headers = out.headers.clone();
        incoming(
            "lab",
            own,
            &out.subject,
            |name| {
                headers
                    .iter()
                    .find(|(n, _)| *n == name)
                    .map(|(_, v)| v.as_str())
            },
            &out.payload,
        )
    }

    #[test]
    fn a_record_crosses_intact_with_its_origin_and_predecessor() {
        let out = outgoing("lab", "cell-a", &record(7), Some(3)).unwrap();
        assert_eq!(out.subject, "engram.lab.events.cell-a");
        assert_eq!(out.id, "cell-a.7");
        let Incoming::Record(r) = receive(&out, "cell-b").unwrap() else {
            panic!("not a record")
        };
        assert_eq!(r.origin.cell, "cell-a");
        assert_eq!(r.origin.seq, 7);
        assert_eq!(r.prev, Some(3));
        assert_eq!(r.event, record(7).event);
        assert_eq!(receive(&out, "cell-a").unwrap(), Incoming::Own);
    }

    #[test]
    fn lies_and_damage_are_refused_by_name() {
        let out = outgoing("lab", "cell-a", &record(7), None).unwrap();
        // The seq header lies: the checksum covers the seq, so the record fails.
        let mut lie = out.clone();
        lie.headers[1].1 = "8".into();
        assert!(matches!(
            receive(&lie, "b"),
            Err(Refusal::Record { seq: 8, .. })
        ));
        let mut flipped = out.clone();
        let n = flipped.payload.len();
        flipped.payload[n / 2] ^= 1;
        assert!(matches!(
            receive(&flipped, "b"),
            Err(Refusal::Record { .. })
        ));
        let mut other = out.clone();
        other.headers[0].1 = "cell-c".into();
        assert!(matches!(
            receive(&other, "b"),
            Err(Refusal::CellMismatch { .. })
        ));
        let mut subject = out.clone();
        subject.subject = "engram.lab.events.a.b".into();
        assert!(matches!(receive(&subject, "b"), Err(Refusal::Subject(_))));
        let mut prev = out.clone();
        prev.headers[2].1 = "x".into();
        assert!(matches!(
            receive(&prev, "b"),
            Err(Refusal::BadHeader { .. })
        ));
        let mut missing = out.clone();
        missing.headers.remove(1);
        assert_eq!(
            receive(&missing, "b"),
            Err(Refusal::MissingHeader(HEADER_SEQ))
        );
        let mut big = out.clone();
        big.payload = vec![0; MESSAGE_BYTES_MAX + 1];
        assert!(matches!(receive(&big, "b"), Err(Refusal::TooLarge { .. })));
    }

    #[test]
    fn a_relayed_record_is_refused() {
        let origin = Origin {
            cell: "cell-c".into(),
            seq: 1,
            recorded_at_us: 5,
        };
        let bytes = envelope::encode_replicated(7, 9, &origin, &record(7).event).unwrap();
        let mut out = outgoing("lab", "cell-a", &record(7), None).unwrap();
        out.payload = bytes;
        assert!(matches!(receive(&out, "b"), Err(Refusal::Relayed { .. })));
        let foreign = Record {
            origin: Some(origin),
            ..record(7)
        };
        assert!(matches!(
            outgoing("lab", "cell-a", &foreign, None),
            Err(PublishRefusal::Foreign(7))
        ));
    }
}
