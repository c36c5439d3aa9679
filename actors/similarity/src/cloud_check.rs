//! Checking a cloud that arrived through shared memory before anyone uses it.

use engram_bus::payload::CloudHeader;

/// Why a cloud from the bus was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudRejected {
    /// The header's name is empty, too long or not UTF-8.
    #[error("the header's object name is empty or not valid UTF-8")]
    BadName,
    /// The header says one length, the slice has another.
    #[error("the header declares {declared} points but the payload holds {actual}")]
    WrongLength {
        /// What the header says.
        declared: u32,
        /// What arrived.
        actual: usize,
    },
    /// More points than this subscriber accepts.
    #[error("{points} points is more than the limit of {max}")]
    TooMany {
        /// What arrived.
        points: usize,
        /// The limit.
        max: usize,
    },
    /// Too few points to describe a shape.
    #[error("{points} points is fewer than the {min} needed")]
    TooFew {
        /// What arrived.
        points: usize,
        /// The minimum.
        min: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("point {index} has a non-finite coordinate")]
    NonFinite {
        /// Its index.
        index: usize,
    },
}

/// Limits a subscriber applies to incoming clouds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CloudLimits {
    /// Fewest points accepted.
    pub min_points: usize,
    /// Most points accepted.
    pub max_points: usize,
}

impl Default for CloudLimits {
    fn default() -> Self {
        CloudLimits {
            min_points: 16,
            max_points: 1_000_000,
        }
    }
}

/// Checks a cloud read in place: the name, the declared length, the limits and every
/// coordinate. Returns the object's name.
pub fn check<'a>(
    header: &'a CloudHeader,
    points: &[[f32; 3]],
    limits: CloudLimits,
) -> Result<&'a str, CloudRejected> {
    let name = header.name().ok_or(CloudRejected::BadName)?;
    if header.points as usize != points.len() {
        return Err(CloudRejected::WrongLength {
            declared: header.points,
            actual: points.len(),
        });
    }
    if points.len() > limits.max_points {
        return Err(CloudRejected::TooMany {
            points: points.len(),
            max: limits.max_points,
        });
    }
    if points.len() < limits.min_points {
        return Err(CloudRejected::TooFew {
            points: points.len(),
            min: limits.min_points,
        });
    }
    if let Some(index) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(CloudRejected::NonFinite { index });
    }
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> Vec<[f32; 3]> {
        (0..n).map(|i| [i as f32, 0.0, 1.0]).collect()
    }

    #[test]
    fn every_kind_of_bad_cloud_is_named() {
        let limits = CloudLimits {
            min_points: 4,
            max_points: 100,
        };
        let ok = CloudHeader::new(1, 10, "peg");
        assert_eq!(check(&ok, &cloud(10), limits), Ok("peg"));
        assert_eq!(
            check(&ok, &cloud(9), limits),
            Err(CloudRejected::WrongLength {
                declared: 10,
                actual: 9
            })
        );
        let big = CloudHeader::new(1, 101, "peg");
        assert!(matches!(
            check(&big, &cloud(101), limits),
            Err(CloudRejected::TooMany { .. })
        ));
        let tiny = CloudHeader::new(1, 3, "peg");
        assert!(matches!(
            check(&tiny, &cloud(3), limits),
            Err(CloudRejected::TooFew { .. })
        ));
        let mut nan = cloud(10);
        nan[7][2] = f32::NAN;
        assert_eq!(
            check(&ok, &nan, limits),
            Err(CloudRejected::NonFinite { index: 7 })
        );
        let nameless = CloudHeader::new(1, 10, "");
        assert_eq!(
            check(&nameless, &cloud(10), limits),
            Err(CloudRejected::BadName)
        );
    }
}
