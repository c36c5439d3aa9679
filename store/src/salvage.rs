//! Salvage: the records that can still be read from a damaged store, without sled.
//!
//! When sled's files are damaged, sled may refuse to open at all, and every record with
//! it. But each record is self-describing and checksummed (see `engram_events::envelope`),
//! and its checksum covers its sequence number: so the raw bytes of the store's files
//! can be scanned for envelopes, each one's seq recovered from its checksum, and each
//! one decoded and validated as on a normal read. Nothing is written; what cannot be
//! read is named (the missing seqs), what can is returned in seq order.

use std::collections::BTreeMap;
use std::path::Path;

use engram_events::envelope::{self, EVENT_BYTES_MAX, HEADER_BYTES, TRAILER_BYTES};
use engram_events::{EventType, Record};

use crate::error::StoreError;

/// Largest file of the store that salvage reads, bytes.
pub const FILE_BYTES_MAX: u64 = 4 << 30;
/// How far from the last seq found a record's seq is looked for first.
const SEQ_WINDOW: u64 = 4096;

/// What salvage found.
#[derive(Debug, Default)]
pub struct Salvage {
    /// Every record that passed its checks, by seq (one per seq).
    pub records: BTreeMap<u64, Record>,
    /// The acknowledged end of the log, from the high-water mark, if readable.
    pub acknowledged: Option<u64>,
    /// Files read, and their sizes.
    pub files: Vec<(String, u64)>,
}

impl Salvage {
    /// The seqs below the end (the acknowledged end, or one past the last record found)
    /// that no readable record holds, as ranges.
    pub fn missing(&self) -> Vec<std::ops::Range<u64>> {
        let end = self
            .acknowledged
            .unwrap_or(0)
            .max(self.records.keys().next_back().map_or(0, |s| s + 1));
        let mut out = Vec::new();
        let mut next = 0;
        for &seq in self.records.keys() {
            if seq > next {
                out.push(next..seq);
            }
            next = seq + 1;
        }
        if next < end {
            out.push(next..end);
        }
        out
    }
}

fn seq_of_crc(crc_body: u32, body_len: usize, stored: u32, guess: u64, bound: u64) -> Option<u64> {
    let matches = |seq: u64| {
        crc32c::crc32c_combine(crc32c::crc32c(&seq.to_be_bytes()), crc_body, body_len) == stored
    };
    let lo = guess.saturating_sub(SEQ_WINDOW);
    let near = (guess..guess.saturating_add(SEQ_WINDOW)).chain((lo..guess).rev());
    near.chain((0..bound).filter(|s| !(lo..guess.saturating_add(SEQ_WINDOW)).contains(s)))
        .find(|&seq| matches(seq))
}

/// Scans `bytes` for valid records, adding them to `out`.
fn scan(bytes: &[u8], bound: u64, out: &mut BTreeMap<u64, Record>) {
    let mut guess = out.keys().next_back().map_or(0, |s| s + 1);
    let mut i = 0;
    while i + HEADER_BYTES + TRAILER_BYTES <= bytes.len() {
        let plausible = bytes[i] & !envelope::ORIGIN_FLAG == 1
            && EventType::from_tag(bytes[i + 1]).is_some_and(|t| {
                t.schema_versions()
                    .contains(&u16::from_le_bytes([bytes[i + 2], bytes[i + 3]]))
            });
        if !plausible {
            i += 1;
            continue;
        }
        let len = u32::from_le_bytes([bytes[i + 12], bytes[i + 13], bytes[i + 14], bytes[i + 15]])
            as usize;
        let total = HEADER_BYTES + len + TRAILER_BYTES;
        if len > EVENT_BYTES_MAX || i + total > bytes.len() {
            i += 1;
            continue;
        }
        let record = &bytes[i..i + total];
        let body = &record[..HEADER_BYTES + len];
        let stored = u32::from_le_bytes([
            record[total - 4],
            record[total - 3],
            record[total - 2],
            record[total - 1],
        ]);
        let found = seq_of_crc(crc32c::crc32c(body), body.len(), stored, guess, bound)
            .and_then(|seq| envelope::decode(seq, record).ok());
        match found {
            Some(r) => {
                guess = r.seq + 1;
                out.entry(r.seq).or_insert(r);
                i += total;
            }
            None => i += 1,
        }
    }
}

/// Salvages the store of the data directory `data_dir`: reads every file of its sled
/// database as raw bytes and keeps each record that passes its checks. Never writes.
pub fn salvage(data_dir: &Path) -> Result<Salvage, StoreError> {
    let mut found = Salvage::default();
    let acked = data_dir.join("acked");
    if acked.exists() {
        found.acknowledged = crate::acked::peek(&acked);
    }
    let db_dir = data_dir.join("store");
    let mut paths = Vec::new();
    files_under(&db_dir, &mut paths)?;
    paths.sort();
    for path in paths {
        let bytes = read_capped(&path)?;
        found
            .files
            .push((path.display().to_string(), bytes.len() as u64));
        // Seqs are looked for up to twice what is known to exist, at least 2^16.
        let bound = found
            .acknowledged
            .unwrap_or(0)
            .max(found.records.len() as u64)
            .saturating_mul(2)
            .max(1 << 16);
        scan(&bytes, bound, &mut found.records);
    }
    Ok(found)
}

/// Every file below `dir` (sled keeps large values apart, in `blobs/`).
fn files_under(dir: &Path, out: &mut Vec<std::path::PathBuf>) -> Result<(), StoreError> {
    let entries = std::fs::read_dir(dir).map_err(|source| StoreError::Io {
        context: format!("listing {}", dir.display()),
        source,
    })?;
    for entry in entries.flatten() {
        match entry.file_type() {
            Ok(t) if t.is_dir() => files_under(&entry.path(), out)?,
            Ok(t) if t.is_file() => out.push(entry.path()),
            _ => {}
        }
    }
    Ok(())
}

fn read_capped(path: &Path) -> Result<Vec<u8>, StoreError> {
    use std::io::Read;
    let io = |source| StoreError::Io {
        context: format!("reading {}", path.display()),
        source,
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(FILE_BYTES_MAX)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    Ok(bytes)
}
