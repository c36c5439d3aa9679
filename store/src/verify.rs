//! Whole-log integrity check.

use engram_events::Record;

use crate::error::StoreError;

/// The outcome of [`Store::verify`](crate::Store::verify).
#[derive(Debug)]
pub struct VerifyReport {
    /// Records that passed every check, from seq 0 on.
    pub good_records: u64,
    /// The first problem found, if any; nothing after it was examined.
    pub first_problem: Option<StoreError>,
}

impl VerifyReport {
    /// Whether every record passed.
    pub fn is_ok(&self) -> bool {
        self.first_problem.is_none()
    }

    /// The seq of the first bad record, if the problem is tied to one.
    pub fn first_bad_seq(&self) -> Option<u64> {
        match self.first_problem.as_ref()? {
            StoreError::Corrupt { seq, .. } => Some(*seq),
            StoreError::Gap { expected, .. } => Some(*expected),
            _ => Some(self.good_records),
        }
    }
}

pub(crate) fn verify(
    records: impl Iterator<Item = Result<Record, StoreError>>,
) -> Result<VerifyReport, StoreError> {
    let mut good_records = 0;
    for record in records {
        match record {
            Ok(_) => good_records += 1,
            Err(StoreError::Db(e)) => return Err(StoreError::Db(e)),
            Err(problem) => {
                return Ok(VerifyReport {
                    good_records,
                    first_problem: Some(problem),
                })
            }
        }
    }
    Ok(VerifyReport {
        good_records,
        first_problem: None,
    })
}
