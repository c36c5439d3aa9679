//! The payload codec: how one event's fields become bytes. Swappable behind [`Codec`].

use bincode::{Decode, Encode};

use crate::envelope::{DecodeError, EncodeError, EVENT_BYTES_MAX};
use crate::event::{Event, EventType, ObjectObservedV1, RunStartedV1, RunStartedV2, RunStartedV3};

/// Turns an event's payload into bytes and back. The envelope around it (format, tag,
/// version, length, checksum) is the same whatever the codec.
pub trait Codec {
    /// The envelope's format byte that names this codec. Frozen once logs exist.
    const FORMAT: u8;

    /// Appends the payload of `event` to `out`.
    fn encode(event: &Event, out: &mut Vec<u8>) -> Result<(), EncodeError>;

    /// Decodes a payload of type `ty` written with schema `version`; the whole slice
    /// must be consumed.
    fn decode(ty: EventType, version: u16, payload: &[u8]) -> Result<Event, DecodeError>;
}

/// bincode 2.0.1 with one frozen configuration (little-endian, varint, size-limited).
#[derive(Debug, Clone, Copy, Default)]
pub struct BincodeCodec;

/// The frozen bincode configuration: little-endian, variable-length integers, and a
/// decode limit so a corrupt length can never allocate more than one event may hold.
const CONFIG: bincode::config::Configuration<
    bincode::config::LittleEndian,
    bincode::config::Varint,
    bincode::config::Limit<EVENT_BYTES_MAX>,
> = bincode::config::standard()
    .with_little_endian()
    .with_variable_int_encoding()
    .with_limit::<EVENT_BYTES_MAX>();

fn put<T: Encode>(value: &T, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    bincode::encode_into_std_write(value, out, CONFIG)
        .map(|_| ())
        .map_err(|e| EncodeError::Codec(e.to_string()))
}

fn take<T: Decode<()>>(ty: EventType, payload: &[u8]) -> Result<T, DecodeError> {
    let (value, used) =
        bincode::decode_from_slice(payload, CONFIG).map_err(|e| DecodeError::Payload {
            event_type: ty.name(),
            reason: e.to_string(),
        })?;
    if used != payload.len() {
        return Err(DecodeError::TrailingBytes {
            event_type: ty.name(),
            extra: payload.len() - used,
        });
    }
    Ok(value)
}

impl Codec for BincodeCodec {
    const FORMAT: u8 = 1;

    fn encode(event: &Event, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        match event {
            Event::ObjectObserved(e) => put(e, out),
            Event::RunStarted(e) => put(e, out),
            Event::TrialEvaluated(e) => put(e, out),
            Event::RunFinished(e) => put(e, out),
            Event::EmbeddingComputed(e) => put(e, out),
        }
    }

    fn decode(ty: EventType, version: u16, payload: &[u8]) -> Result<Event, DecodeError> {
        if ty == EventType::RunStarted && version == 1 {
            let v1: RunStartedV1 = take(ty, payload)?;
            return Ok(Event::RunStarted(v1.upgrade()));
        }
        if ty == EventType::RunStarted && version == 2 {
            let v2: RunStartedV2 = take(ty, payload)?;
            return Ok(Event::RunStarted(v2.upgrade()));
        }
        if ty == EventType::RunStarted && version == 3 {
            let v3: RunStartedV3 = take(ty, payload)?;
            return Ok(Event::RunStarted(v3.upgrade()));
        }
        if ty == EventType::ObjectObserved && version == 1 {
            let v1: ObjectObservedV1 = take(ty, payload)?;
            return Ok(Event::ObjectObserved(v1.upgrade()));
        }
        if version != ty.schema_version() {
            return Err(DecodeError::UnsupportedVersion {
                event_type: ty.name(),
                version,
            });
        }
        Ok(match ty {
            EventType::ObjectObserved => Event::ObjectObserved(take(ty, payload)?),
            EventType::RunStarted => Event::RunStarted(take(ty, payload)?),
            EventType::TrialEvaluated => Event::TrialEvaluated(take(ty, payload)?),
            EventType::RunFinished => Event::RunFinished(take(ty, payload)?),
            EventType::EmbeddingComputed => Event::EmbeddingComputed(take(ty, payload)?),
        })
    }
}
