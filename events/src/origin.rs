//! Where a replicated record came from: the cell that first recorded it, and its seq there.

/// Longest cell name, bytes.
pub const CELL_NAME_BYTES_MAX: usize = 64;

/// The origin of a record that another cell of the fleet recorded first.
///
/// A cell's own records carry none; a record replicated from cell `c`'s log carries
/// `(c, seq in c's log, when c recorded it)`, so that the fleet can tell every record
/// apart by `(cell, seq)` and each cell keeps the others' records in their order.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Origin {
    /// The name of the cell whose log the record came from.
    pub cell: String,
    /// The record's seq in that cell's log.
    pub seq: u64,
    /// When that cell recorded it, µs since the Unix epoch.
    pub recorded_at_us: u64,
}

/// Why a name cannot be a cell's name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CellNameError {
    /// The name is empty.
    #[error("a cell name must not be empty")]
    Empty,
    /// The name is longer than [`CELL_NAME_BYTES_MAX`].
    #[error("cell name of {0} bytes exceeds the limit of {CELL_NAME_BYTES_MAX}")]
    TooLong(usize),
    /// The name holds a character other than ASCII letters, digits, `-` and `_`.
    #[error(
        "cell name {name:?} holds {bad:?}: only ASCII letters, digits, '-' and '_' are allowed"
    )]
    BadChar {
        /// The name.
        name: String,
        /// The first character not allowed.
        bad: char,
    },
}

/// Checks that `name` can name a cell: 1 to 64 ASCII letters, digits, `-` or `_`
/// (so that it is one token of a NATS subject and one path component).
pub fn check_cell_name(name: &str) -> Result<(), CellNameError> {
    if name.is_empty() {
        return Err(CellNameError::Empty);
    }
    if name.len() > CELL_NAME_BYTES_MAX {
        return Err(CellNameError::TooLong(name.len()));
    }
    if let Some(bad) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
    {
        return Err(CellNameError::BadChar {
            name: name.to_owned(),
            bad,
        });
    }
    Ok(())
}

impl Origin {
    /// Bytes of the origin block in an envelope.
    pub(crate) fn encoded_len(&self) -> usize {
        1 + self.cell.len() + 16
    }

    /// Appends the origin block: cell length u8, cell bytes, seq u64 LE, recorded_at u64 LE.
    pub(crate) fn encode(&self, out: &mut Vec<u8>) {
        out.push(self.cell.len() as u8);
        out.extend_from_slice(self.cell.as_bytes());
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.recorded_at_us.to_le_bytes());
    }

    /// Reads an origin block from the start of `body`; returns it and its length.
    pub(crate) fn decode(body: &[u8]) -> Option<(Origin, usize)> {
        let n = *body.first()? as usize;
        let end = 1 + n + 16;
        if body.len() < end {
            return None;
        }
        let cell = std::str::from_utf8(&body[1..1 + n]).ok()?;
        check_cell_name(cell).ok()?;
        let mut seq = [0u8; 8];
        seq.copy_from_slice(&body[1 + n..9 + n]);
        let mut at = [0u8; 8];
        at.copy_from_slice(&body[9 + n..end]);
        Some((
            Origin {
                cell: cell.to_owned(),
                seq: u64::from_le_bytes(seq),
                recorded_at_us: u64::from_le_bytes(at),
            },
            end,
        ))
    }
}
