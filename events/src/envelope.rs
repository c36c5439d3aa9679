//! The self-describing, checksummed record every event is stored as.
//!
//! ```text
//! offset  size  field
//!      0     1  format        codec of the payload (1 = bincode 2, frozen config)
//!      1     1  type tag      EventType::tag
//!      2     2  schema        payload schema version, LE u16
//!      4     8  recorded_at   wall clock at append, µs since the Unix epoch, LE u64
//!     12     4  length        payload length n, LE u32
//!     16     n  payload
//!   16+n     4  crc           CRC-32C (LE) of seq as BE u64, then bytes 0..16+n
//! ```
//! A record replicated from another cell sets the format's high bit ([`ORIGIN_FLAG`]):
//! its `n` bytes then start with the origin block — cell name length u8, the name,
//! the seq in that cell's log u64 LE, that cell's recorded_at µs u64 LE — before the
//! payload. A cell's own records never carry one, so every older log reads unchanged.
//! The checksum covers the record's sequence number, so a record that is valid but
//! stored under the wrong key is caught too.

use crate::codec::{BincodeCodec, Codec};
use crate::event::{Event, EventType};
use crate::origin::Origin;
use crate::validate::ValidationError;

/// The format byte's flag for a record that carries an [`Origin`] block.
pub const ORIGIN_FLAG: u8 = 0x80;

/// Largest payload an event may have, bytes (a 1 M-point cloud fits).
pub const EVENT_BYTES_MAX: usize = 32 << 20;
/// Bytes before the payload.
pub const HEADER_BYTES: usize = 16;
/// Bytes after the payload.
pub const TRAILER_BYTES: usize = 4;

/// One decoded log record: its position, when it was appended, and the event.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// Sequence number, the record's key in the log.
    pub seq: u64,
    /// Wall clock when the writer appended it, µs since the Unix epoch.
    pub recorded_at_us: u64,
    /// Where it came from, if another cell of the fleet recorded it first.
    pub origin: Option<Origin>,
    /// The event.
    pub event: Event,
}

/// Why an event could not be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// The event is ill-formed and was not encoded.
    #[error("invalid {event_type} event: {source}")]
    Invalid {
        /// The type of the event.
        event_type: &'static str,
        /// What is wrong.
        source: ValidationError,
    },
    /// The payload exceeds [`EVENT_BYTES_MAX`].
    #[error("payload of {len} bytes exceeds the limit of {EVENT_BYTES_MAX}")]
    TooLarge {
        /// Payload size.
        len: usize,
    },
    /// The codec failed.
    #[error("codec: {0}")]
    Codec(String),
    /// The origin names no valid cell.
    #[error("origin: {0}")]
    Origin(#[from] crate::origin::CellNameError),
}

/// Why bytes are not a valid record. Decoding never panics and never returns garbage.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than a header and trailer.
    #[error("record of {len} bytes is shorter than the {} bytes of header and trailer", HEADER_BYTES + TRAILER_BYTES)]
    Truncated {
        /// Bytes present.
        len: usize,
    },
    /// The length field disagrees with the record's size.
    #[error("length field says {declared} payload bytes, record holds {actual}")]
    LengthMismatch {
        /// Length field.
        declared: usize,
        /// Bytes actually there.
        actual: usize,
    },
    /// The checksum does not match: the record was damaged or belongs to another seq.
    #[error("checksum mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    Checksum {
        /// CRC in the record.
        stored: u32,
        /// CRC of its bytes.
        computed: u32,
    },
    /// The format byte names no known codec.
    #[error("unknown format byte {0}")]
    UnknownFormat(u8),
    /// The format says the record carries an origin, but its origin block is malformed.
    #[error("malformed origin block")]
    BadOrigin,
    /// The type tag names no known event type.
    #[error("unknown event type tag {0}")]
    UnknownType(u8),
    /// The schema version is not one this build reads.
    #[error("{event_type} schema version {version} is not supported")]
    UnsupportedVersion {
        /// The type.
        event_type: &'static str,
        /// The version found.
        version: u16,
    },
    /// The codec could not decode the payload.
    #[error("{event_type} payload: {reason}")]
    Payload {
        /// The type.
        event_type: &'static str,
        /// The codec's message.
        reason: String,
    },
    /// The codec finished before the payload did.
    #[error("{event_type} payload has {extra} trailing bytes")]
    TrailingBytes {
        /// The type.
        event_type: &'static str,
        /// Bytes left over.
        extra: usize,
    },
    /// The payload decoded to an ill-formed event.
    #[error("decoded {event_type} event is invalid: {source}")]
    Invalid {
        /// The type.
        event_type: &'static str,
        /// What is wrong.
        source: ValidationError,
    },
}

fn checksum(seq: u64, body: &[u8]) -> u32 {
    crc32c::crc32c_append(crc32c::crc32c(&seq.to_be_bytes()), body)
}

/// Encodes `event` as the record at `seq`, with the default codec. Validates first.
pub fn encode(seq: u64, recorded_at_us: u64, event: &Event) -> Result<Vec<u8>, EncodeError> {
    encode_with::<BincodeCodec>(seq, recorded_at_us, event)
}

/// Encodes `event` as the record at `seq` with codec `C`. Validates first.
pub fn encode_with<C: Codec>(
    seq: u64,
    recorded_at_us: u64,
    event: &Event,
) -> Result<Vec<u8>, EncodeError> {
    encode_full::<C>(seq, recorded_at_us, None, event)
}

/// Encodes `event` as the record at `seq`, replicated from `origin`. Validates first.
pub fn encode_replicated(
    seq: u64,
    recorded_at_us: u64,
    origin: &Origin,
    event: &Event,
) -> Result<Vec<u8>, EncodeError> {
    encode_full::<BincodeCodec>(seq, recorded_at_us, Some(origin), event)
}

fn encode_full<C: Codec>(
    seq: u64,
    recorded_at_us: u64,
    origin: Option<&Origin>,
    event: &Event,
) -> Result<Vec<u8>, EncodeError> {
    let ty = event.event_type();
    event.validate().map_err(|source| EncodeError::Invalid {
        event_type: ty.name(),
        source,
    })?;
    let mut out = Vec::with_capacity(256);
    out.push(C::FORMAT | if origin.is_some() { ORIGIN_FLAG } else { 0 });
    out.push(ty.tag());
    out.extend_from_slice(&ty.schema_version().to_le_bytes());
    out.extend_from_slice(&recorded_at_us.to_le_bytes());
    out.extend_from_slice(&[0; 4]);
    if let Some(origin) = origin {
        crate::origin::check_cell_name(&origin.cell)?;
        out.reserve(origin.encoded_len());
        origin.encode(&mut out);
    }
    C::encode(event, &mut out)?;
    let len = out.len() - HEADER_BYTES;
    if len > EVENT_BYTES_MAX {
        return Err(EncodeError::TooLarge { len });
    }
    out[12..16].copy_from_slice(&(len as u32).to_le_bytes());
    let crc = checksum(seq, &out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Decodes the record stored at `seq`: checks size, length, checksum, format, type and
/// version, decodes the payload with the default codec and validates the event.
pub fn decode(seq: u64, bytes: &[u8]) -> Result<Record, DecodeError> {
    decode_with::<BincodeCodec>(seq, bytes)
}

fn le_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

fn le_u32(b: &[u8]) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[..4]);
    u32::from_le_bytes(a)
}

/// The size in bytes of the record at the start of `bytes`, from its length field, so
/// records can be stored back to back. Fails if `bytes` is shorter than that record.
pub fn record_len(bytes: &[u8]) -> Result<usize, DecodeError> {
    if bytes.len() < HEADER_BYTES + TRAILER_BYTES {
        return Err(DecodeError::Truncated { len: bytes.len() });
    }
    let declared = le_u32(&bytes[12..16]) as usize;
    if declared > EVENT_BYTES_MAX {
        return Err(DecodeError::LengthMismatch {
            declared,
            actual: bytes.len() - HEADER_BYTES - TRAILER_BYTES,
        });
    }
    let total = HEADER_BYTES + declared + TRAILER_BYTES;
    if bytes.len() < total {
        return Err(DecodeError::LengthMismatch {
            declared,
            actual: bytes.len() - HEADER_BYTES - TRAILER_BYTES,
        });
    }
    Ok(total)
}

/// [`decode`] with codec `C`.
pub fn decode_with<C: Codec>(seq: u64, bytes: &[u8]) -> Result<Record, DecodeError> {
    if bytes.len() < HEADER_BYTES + TRAILER_BYTES {
        return Err(DecodeError::Truncated { len: bytes.len() });
    }
    let declared = le_u32(&bytes[12..16]) as usize;
    let actual = bytes.len() - HEADER_BYTES - TRAILER_BYTES;
    if declared != actual {
        return Err(DecodeError::LengthMismatch { declared, actual });
    }
    let body = &bytes[..HEADER_BYTES + actual];
    let stored = le_u32(&bytes[HEADER_BYTES + actual..]);
    let computed = checksum(seq, body);
    if stored != computed {
        return Err(DecodeError::Checksum { stored, computed });
    }
    if bytes[0] & !ORIGIN_FLAG != C::FORMAT {
        return Err(DecodeError::UnknownFormat(bytes[0]));
    }
    let ty = EventType::from_tag(bytes[1]).ok_or(DecodeError::UnknownType(bytes[1]))?;
    let version = u16::from_le_bytes([bytes[2], bytes[3]]);
    let recorded_at_us = le_u64(&bytes[4..12]);
    let (origin, payload) = if bytes[0] & ORIGIN_FLAG != 0 {
        let (origin, used) = Origin::decode(&body[HEADER_BYTES..]).ok_or(DecodeError::BadOrigin)?;
        (Some(origin), &body[HEADER_BYTES + used..])
    } else {
        (None, &body[HEADER_BYTES..])
    };
    let event = C::decode(ty, version, payload)?;
    event.validate().map_err(|source| DecodeError::Invalid {
        event_type: ty.name(),
        source,
    })?;
    Ok(Record {
        seq,
        recorded_at_us,
        origin,
        event,
    })
}
