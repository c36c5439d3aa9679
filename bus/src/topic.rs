//! The names of Engram's services.

/// One of Engram's pub-sub services.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// Point clouds of objects, from a camera or an external vision process.
    VisionCloud,
    /// The similarity actor's answer to a cloud: registered as what, nearest to what.
    SimilarityNearest,
    /// A parameter set to evaluate.
    TrialRequest,
    /// The score of an evaluated parameter set.
    TrialResult,
    /// The memory actor's announcement that events up to a seq are durable.
    MemoryCommitted,
}

impl Topic {
    /// Every topic, in the order of the table in the crate docs.
    pub const ALL: [Topic; 5] = [
        Topic::VisionCloud,
        Topic::SimilarityNearest,
        Topic::TrialRequest,
        Topic::TrialResult,
        Topic::MemoryCommitted,
    ];

    /// The iceoryx2 service name.
    pub fn service(self) -> &'static str {
        match self {
            Topic::VisionCloud => "engram/vision/cloud",
            Topic::SimilarityNearest => "engram/similarity/nearest",
            Topic::TrialRequest => "engram/trial/request",
            Topic::TrialResult => "engram/trial/result",
            Topic::MemoryCommitted => "engram/memory/committed",
        }
    }

    /// The companion event service publishers notify after sending.
    pub fn wake_service(self) -> String {
        format!("{}/wake", self.service())
    }

    /// How many samples a subscriber buffers before the oldest is dropped.
    pub fn buffer(self) -> usize {
        match self {
            Topic::VisionCloud => 4,
            Topic::SimilarityNearest => 16,
            Topic::TrialRequest | Topic::TrialResult => 64,
            Topic::MemoryCommitted => 256,
        }
    }
}
