//! The acknowledged high-water mark: how far the log had got, kept apart from sled.
//!
//! Every append is acknowledged only after sled has flushed it *and* this file records
//! the new end of the log (fdatasync). So if sled's recovery ever comes back with fewer
//! records than were acknowledged (a damaged byte makes it drop a whole suffix), the
//! store knows, and says so ([`StoreError::Lost`]) instead of quietly handing out the
//! lost sequence numbers again.
//!
//! Layout: two 16-byte slots, each `end: u64 LE | crc32c(end, slot) u32 LE | 0u32`,
//! written alternately in place, so a write torn by a crash damages at most the slot
//! being written and the other still holds the previous mark. Reading takes the larger
//! valid slot.

use std::fs::{File, OpenOptions};
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use crate::error::StoreError;

const SLOT_BYTES: usize = 16;

fn slot_bytes(end: u64, slot: u8) -> [u8; SLOT_BYTES] {
    let mut out = [0u8; SLOT_BYTES];
    out[..8].copy_from_slice(&end.to_le_bytes());
    let mut crc = crc32c::crc32c(&out[..8]);
    crc = crc32c::crc32c_append(crc, &[slot]);
    out[8..12].copy_from_slice(&crc.to_le_bytes());
    out
}

fn parse_slot(bytes: &[u8], slot: u8) -> Option<u64> {
    let end = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?);
    let crc = u32::from_le_bytes(bytes.get(8..12)?.try_into().ok()?);
    (slot_bytes(end, slot)[8..12] == crc.to_le_bytes()).then_some(end)
}

/// The mark recorded at `path`, read without opening it for writing (salvage).
pub(crate) fn peek(path: &Path) -> Option<u64> {
    let bytes = std::fs::read(path).ok()?;
    [0u8, 1]
        .iter()
        .filter_map(|&s| {
            let at = usize::from(s) * SLOT_BYTES;
            bytes
                .get(at..at + SLOT_BYTES)
                .and_then(|b| parse_slot(b, s))
        })
        .max()
}

/// The high-water mark file of one store.
#[derive(Debug)]
pub(crate) struct Acked {
    file: File,
    path: PathBuf,
    /// The mark in each slot (`None`: empty or damaged).
    slots: [Option<u64>; 2],
}

fn io(context: String) -> impl FnOnce(std::io::Error) -> StoreError {
    move |source| StoreError::Io { context, source }
}

impl Acked {
    /// Opens (creating) the mark at `path`; returns it with the mark it holds (`None`:
    /// a new file, or a store from before the mark existed).
    pub(crate) fn open(path: &Path) -> Result<(Acked, Option<u64>), StoreError> {
        let existed = path.exists();
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io(format!("opening {}", path.display())))?;
        let mut bytes = Vec::new();
        (&mut file)
            .take(2 * SLOT_BYTES as u64)
            .read_to_end(&mut bytes)
            .map_err(io(format!("reading {}", path.display())))?;
        let slots = [0u8, 1].map(|s| {
            let at = usize::from(s) * SLOT_BYTES;
            bytes
                .get(at..at + SLOT_BYTES)
                .and_then(|b| parse_slot(b, s))
        });
        if !existed {
            if let Some(dir) = path.parent() {
                // The file's name must survive a crash too.
                File::open(dir)
                    .and_then(|d| d.sync_all())
                    .map_err(io(format!("syncing {}", dir.display())))?;
            }
        }
        let mark = slots.iter().flatten().copied().max();
        Ok((
            Acked {
                file,
                path: path.to_path_buf(),
                slots,
            },
            mark,
        ))
    }

    /// Records `end` (the log's new end) durably before the append is acknowledged.
    pub(crate) fn advance(&mut self, end: u64) -> Result<(), StoreError> {
        // Overwrite the older (or damaged) slot; the newer one stays intact meanwhile.
        let slot = match self.slots {
            [None, _] => 0,
            [_, None] => 1,
            [Some(a), Some(b)] => usize::from(a > b),
        };
        let bytes = slot_bytes(end, slot as u8);
        self.file
            .write_all_at(&bytes, (slot * SLOT_BYTES) as u64)
            .and_then(|()| self.file.sync_data())
            .map_err(io(format!(
                "recording the acknowledged end in {}",
                self.path.display()
            )))?;
        self.slots[slot] = Some(end);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mark_survives_reopening_and_one_damaged_slot() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("acked");
        let (mut a, mark) = Acked::open(&path).unwrap();
        assert_eq!(mark, None);
        for end in [3, 7, 12] {
            a.advance(end).unwrap();
        }
        drop(a);
        assert_eq!(Acked::open(&path).unwrap().1, Some(12));
        // Damage the slot holding 12: the previous mark, 7, is what is left.
        let mut bytes = std::fs::read(&path).unwrap();
        let newest = if parse_slot(&bytes[..16], 0) == Some(12) {
            0
        } else {
            16
        };
        bytes[newest] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(Acked::open(&path).unwrap().1, Some(7));
    }
}
