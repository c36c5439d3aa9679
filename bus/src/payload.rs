//! The `#[repr(C)]` types that travel through shared memory.
//!
//! Their layout is the contract with other processes (the Python vision publisher
//! declares the same structures with `ctypes`), and each declares the type name the
//! other side must give, or iceoryx2 refuses to connect the two.

use engram_events::{Evaluation, Phase};
use iceoryx2::prelude::*;

/// Bytes of text a [`Text`] holds.
pub const TEXT_BYTES: usize = 124;
/// The most parameters a [`TrialRequest`] carries.
pub const MAX_PARAMS: usize = 16;
/// Bytes of an object name in a [`CloudHeader`].
pub const NAME_BYTES: usize = 64;

/// One point of a cloud, in metres (any consistent unit: clouds are normalised).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::Point")]
pub struct Point {
    /// x.
    pub x: f32,
    /// y.
    pub y: f32,
    /// z.
    pub z: f32,
}

/// The header in front of a cloud on `engram/vision/cloud`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::CloudHeader")]
pub struct CloudHeader {
    /// The sender's frame counter: echoed in the answer.
    pub frame: u64,
    /// How many points the sender says it wrote (must equal the slice's length).
    pub points: u32,
    /// Bytes of `name` in use.
    pub name_len: u32,
    /// The object's name, UTF-8.
    pub name: [u8; NAME_BYTES],
}

impl Default for CloudHeader {
    fn default() -> Self {
        CloudHeader {
            frame: 0,
            points: 0,
            name_len: 0,
            name: [0; NAME_BYTES],
        }
    }
}

impl CloudHeader {
    /// A header for `points` points of the object `name` (truncated to 64 bytes at a
    /// character boundary).
    pub fn new(frame: u64, points: usize, name: &str) -> CloudHeader {
        let mut h = CloudHeader {
            frame,
            points: u32::try_from(points).unwrap_or(u32::MAX),
            ..CloudHeader::default()
        };
        let bytes = truncated(name, NAME_BYTES);
        h.name[..bytes.len()].copy_from_slice(bytes);
        h.name_len = bytes.len() as u32;
        h
    }

    /// The object's name, if it is valid UTF-8 of a valid length.
    pub fn name(&self) -> Option<&str> {
        let n = self.name_len as usize;
        if n == 0 || n > NAME_BYTES {
            return None;
        }
        std::str::from_utf8(&self.name[..n]).ok()
    }
}

fn truncated(s: &str, max: usize) -> &[u8] {
    let mut end = s.len().min(max);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s.as_bytes()[..end]
}

/// A short UTF-8 string of fixed capacity (names, reasons).
#[derive(Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::Text")]
pub struct Text {
    len: u32,
    bytes: [u8; TEXT_BYTES],
}

impl Default for Text {
    fn default() -> Self {
        Text {
            len: 0,
            bytes: [0; TEXT_BYTES],
        }
    }
}

impl Text {
    /// `s`, truncated to 124 bytes at a character boundary.
    pub fn new(s: &str) -> Text {
        let b = truncated(s, TEXT_BYTES);
        let mut t = Text::default();
        t.bytes[..b.len()].copy_from_slice(b);
        t.len = b.len() as u32;
        t
    }

    /// The text; `None` when the bytes from shared memory are not a valid string.
    pub fn get(&self) -> Option<&str> {
        let n = self.len as usize;
        if n > TEXT_BYTES {
            return None;
        }
        std::str::from_utf8(&self.bytes[..n]).ok()
    }
}

impl std::fmt::Debug for Text {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.get() {
            Some(s) => write!(f, "{s:?}"),
            None => write!(f, "<invalid text, len {}>", self.len),
        }
    }
}

/// "Evaluate these parameters on this object": optimizer → evaluator.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::TrialRequest")]
pub struct TrialRequest {
    /// Who asked: a number the requester chose, echoed in the result, so an answer is
    /// never taken for another requester's (several lives may share a bus).
    pub request: u64,
    /// The run.
    pub run: u64,
    /// Seed of this evaluation (the heap, the camera noise).
    pub seed: u64,
    /// The iteration within the run.
    pub iteration: u32,
    /// The phase, by its wire number ([`Phase::code`]).
    pub phase: u32,
    /// Grasp attempts to make.
    pub attempts: u32,
    /// Parameters in use in `unit_params`.
    pub dim: u32,
    /// The parameters, each scaled to [0, 1].
    pub unit_params: [f64; MAX_PARAMS],
    /// The object to grasp.
    pub object: Text,
}

impl TrialRequest {
    /// The phase, if `phase` names one.
    pub fn phase(&self) -> Option<Phase> {
        u8::try_from(self.phase).ok().and_then(Phase::from_code)
    }

    /// The parameters in use.
    pub fn params(&self) -> Option<&[f64]> {
        self.unit_params.get(..self.dim as usize)
    }
}

/// The evaluation of one [`TrialRequest`]: evaluator → optimizer.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::TrialResult")]
pub struct TrialResult {
    /// The request's `request`.
    pub request: u64,
    /// The run.
    pub run: u64,
    /// Wall time of the whole evaluation, µs.
    pub wall_us: u64,
    /// Of which the robot's own work (physics, camera, planning), µs.
    pub robot_us: u64,
    /// The score (% of successful attempts) when `status` is [`TrialResult::OK`].
    pub score: f64,
    /// The iteration.
    pub iteration: u32,
    /// [`TrialResult::OK`] or [`TrialResult::FAILED`].
    pub status: u32,
    /// Attempts made.
    pub attempts: u32,
    /// Attempts that succeeded.
    pub successes: u32,
    /// Why the trial failed (empty when it did not).
    pub failure: Text,
}

impl TrialResult {
    /// The trial was scored.
    pub const OK: u32 = 0;
    /// The trial failed; `failure` says why.
    pub const FAILED: u32 = 1;

    /// The answer to `request` carrying `evaluation`.
    pub fn answer(
        request: &TrialRequest,
        evaluation: &Evaluation,
        wall_us: u64,
        robot_us: u64,
    ) -> TrialResult {
        let base = TrialResult {
            request: request.request,
            run: request.run,
            iteration: request.iteration,
            wall_us,
            robot_us,
            ..TrialResult::default()
        };
        match evaluation {
            Evaluation::Score {
                score,
                attempts,
                successes,
            } => TrialResult {
                status: TrialResult::OK,
                score: *score,
                attempts: *attempts,
                successes: *successes,
                ..base
            },
            Evaluation::Failed(why) => TrialResult {
                status: TrialResult::FAILED,
                failure: Text::new(why),
                ..base
            },
        }
    }

    /// What this result says, checked field by field: it came from shared memory, so
    /// a score that is not finite, more successes than attempts, an unknown status or
    /// an unreadable reason becomes a failed evaluation naming the problem.
    pub fn evaluation(&self) -> Evaluation {
        match self.status {
            TrialResult::OK if !self.score.is_finite() => Evaluation::Failed(format!(
                "the evaluator returned a non-finite score {}",
                self.score
            )),
            TrialResult::OK if self.successes > self.attempts => Evaluation::Failed(format!(
                "the evaluator reported {} successes out of {} attempts",
                self.successes, self.attempts
            )),
            TrialResult::OK => Evaluation::Score {
                score: self.score,
                attempts: self.attempts,
                successes: self.successes,
            },
            TrialResult::FAILED => Evaluation::Failed(
                self.failure
                    .get()
                    .unwrap_or("the evaluator's failure reason is not valid text")
                    .to_string(),
            ),
            other => Evaluation::Failed(format!("the evaluator sent an unknown status {other}")),
        }
    }
}

/// "Events `first..=last` are durable": memory → anyone.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::Committed")]
pub struct Committed {
    /// The first sequence number of the append.
    pub first: u64,
    /// The last.
    pub last: u64,
    /// The event tag of the last event (see `engram_events::Event::tag`).
    pub tag: u32,
    /// Events in the append.
    pub events: u32,
}

/// The similarity actor's answer to a cloud.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("engram::NearestAnswer")]
pub struct NearestAnswer {
    /// The frame of the cloud this answers.
    pub frame: u64,
    /// The last sequence number of the registration events (0 when rejected).
    pub registered_seq: u64,
    /// Distance to the nearest known object (NaN when none).
    pub distance: f32,
    /// [`NearestAnswer::OK`] or [`NearestAnswer::REJECTED`].
    pub status: u32,
    /// The object the cloud was registered as.
    pub object: Text,
    /// The nearest known object (empty when none is known).
    pub nearest: Text,
    /// Why the cloud was rejected.
    pub reason: Text,
}

impl NearestAnswer {
    /// Registered and compared.
    pub const OK: u32 = 0;
    /// Not registered: `reason` says why.
    pub const REJECTED: u32 = 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_the_ones_the_python_side_declares() {
        assert_eq!(std::mem::size_of::<Point>(), 12);
        assert_eq!(std::mem::size_of::<CloudHeader>(), 80);
        assert_eq!(std::mem::align_of::<CloudHeader>(), 8);
        assert_eq!(std::mem::size_of::<Text>(), 128);
    }

    #[test]
    fn text_truncates_at_a_character_boundary_and_rejects_garbage() {
        let long = "é".repeat(100);
        let t = Text::new(&long);
        let s = t.get().expect("valid");
        assert_eq!(s.len(), 124);
        assert!(s.chars().all(|c| c == 'é'));
        let mut bad = Text::new("ok");
        bad.len = 999;
        assert_eq!(bad.get(), None);
        let h = CloudHeader::new(3, 10, "bracket");
        assert_eq!(h.name(), Some("bracket"));
        let mut h2 = h;
        h2.name[0] = 0xff;
        assert_eq!(h2.name(), None);
    }
}

#[cfg(test)]
mod forged {
    use super::*;

    #[test]
    fn a_forged_result_is_a_failed_trial_naming_the_problem() {
        // Regression: a forged TrialResult with successes > attempts stopped the life.
        let ok = |score, attempts, successes| TrialResult {
            status: TrialResult::OK,
            score,
            attempts,
            successes,
            ..TrialResult::default()
        };
        let why = |e: Evaluation| match e {
            Evaluation::Failed(w) => w,
            other => panic!("{other:?}"),
        };
        assert!(why(ok(100.0, 6, 7).evaluation()).contains("7 successes out of 6"));
        assert!(why(ok(f64::NAN, 6, 3).evaluation()).contains("non-finite"));
        let unknown = TrialResult {
            status: 9,
            ..ok(1.0, 1, 1)
        };
        assert!(why(unknown.evaluation()).contains("unknown status 9"));
        assert_eq!(ok(50.0, 6, 3).evaluation().value(), Some(50.0));
        // The answer carries the evaluation back unchanged.
        let request = TrialRequest {
            request: 7,
            run: 2,
            iteration: 5,
            ..TrialRequest::default()
        };
        let e = Evaluation::Score {
            score: 40.0,
            attempts: 15,
            successes: 6,
        };
        let a = TrialResult::answer(&request, &e, 10, 5);
        assert_eq!((a.request, a.run, a.iteration), (7, 2, 5));
        assert_eq!(a.evaluation(), e);
    }
}
