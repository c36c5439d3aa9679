//! Golden-byte fixtures: the records of today's events must decode forever.
//!
//! Each event type has `tests/golden/<type>.v<schema>.bin`. A change to an event's fields,
//! their order, an enum's variant order or the codec configuration changes these bytes
//! and fails here. If the change is deliberate, add a new schema version (keep the old
//! fixture and its decoder), then write the new fixture with `ENGRAM_BLESS=1 cargo test`.

mod samples;

use std::path::PathBuf;

use engram_events::{envelope, EventType};

const SEQ: u64 = 7;
const RECORDED_AT_US: u64 = 1_765_000_000_123_456;

fn fixture(ty: EventType) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{}.v{}.bin", ty.name(), ty.schema_version()))
}

#[test]
fn every_event_type_has_a_sample() {
    let types: Vec<_> = samples::samples().iter().map(|e| e.event_type()).collect();
    assert_eq!(types, EventType::ALL.to_vec());
}

#[test]
fn encoding_matches_the_golden_bytes() {
    let bless = std::env::var_os("ENGRAM_BLESS").is_some();
    for event in samples::samples() {
        let ty = event.event_type();
        let bytes = envelope::encode(SEQ, RECORDED_AT_US, &event).unwrap();
        let path = fixture(ty);
        if bless {
            std::fs::write(&path, &bytes).unwrap();
            continue;
        }
        let golden = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("missing fixture {}: {e}", path.display()));
        assert_eq!(
            bytes,
            golden,
            "{} encodes differently from {}",
            ty.name(),
            path.display()
        );
    }
}

#[test]
fn golden_bytes_decode_to_the_samples() {
    for event in samples::samples() {
        let path = fixture(event.event_type());
        let golden = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("missing fixture {}: {e}", path.display()));
        let record = envelope::decode(SEQ, &golden).unwrap();
        assert_eq!(record.seq, SEQ);
        assert_eq!(record.recorded_at_us, RECORDED_AT_US);
        assert_eq!(record.event, event);
    }
}

/// The event the schema-`version` fixture of `ty` decodes to, and today's sample of it.
fn old_and_sample(ty: EventType, version: u16) -> (engram_events::Event, engram_events::Event) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{}.v{version}.bin", ty.name()));
    let golden = std::fs::read(&path).unwrap();
    let record = envelope::decode(SEQ, &golden).unwrap();
    let sample = samples::samples()
        .into_iter()
        .find(|e| e.event_type() == ty)
        .unwrap();
    (record.event, sample)
}

/// The event a schema-v1 fixture decodes to, and today's sample of its type.
fn v1_and_sample(ty: EventType) -> (engram_events::Event, engram_events::Event) {
    old_and_sample(ty, 1)
}

#[test]
fn run_started_v1_decodes_with_no_arm_and_the_default_heap_seed() {
    let (decoded, mut expected) = v1_and_sample(EventType::RunStarted);
    if let engram_events::Event::RunStarted(s) = &mut expected {
        s.arm = String::new();
        s.heap_seed = engram_events::RunStarted::default_heap_seed(s.seed);
        s.prior = None;
        s.transferred_first = false;
        s.engine = None;
    }
    assert_eq!(decoded, expected);
}

#[test]
fn run_started_v2_decodes_without_a_prior_and_with_transferred_points_last() {
    let (decoded, mut expected) = old_and_sample(EventType::RunStarted, 2);
    if let engram_events::Event::RunStarted(s) = &mut expected {
        s.prior = None;
        s.transferred_first = false;
        s.engine = None;
    }
    assert_eq!(decoded, expected);
}

#[test]
fn run_started_v3_decodes_without_engine_settings() {
    let (decoded, mut expected) = old_and_sample(EventType::RunStarted, 3);
    if let engram_events::Event::RunStarted(s) = &mut expected {
        s.engine = None;
    }
    assert_eq!(decoded, expected);
}

#[test]
fn object_observed_v1_decodes_with_its_size_unknown() {
    let (decoded, mut expected) = v1_and_sample(EventType::ObjectObserved);
    if let engram_events::Event::ObjectObserved(o) = &mut expected {
        o.size_m = None;
    }
    assert_eq!(decoded, expected);
}

/// A record replicated from another cell: the origin block's bytes are frozen too.
#[test]
fn a_replicated_record_matches_its_golden_bytes_and_keeps_its_origin() {
    let origin = engram_events::Origin {
        cell: "cell-2".into(),
        seq: 40,
        recorded_at_us: RECORDED_AT_US - 1_000,
    };
    let event = samples::samples()
        .into_iter()
        .find(|e| e.event_type() == EventType::TrialEvaluated)
        .unwrap();
    let bytes = envelope::encode_replicated(SEQ, RECORDED_AT_US, &origin, &event).unwrap();
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden/replicated.trial_evaluated.v1.bin");
    if std::env::var_os("ENGRAM_BLESS").is_some() {
        std::fs::write(&path, &bytes).unwrap();
    }
    let golden =
        std::fs::read(&path).unwrap_or_else(|e| panic!("missing fixture {}: {e}", path.display()));
    assert_eq!(bytes, golden);
    assert_eq!(golden[0], 1 | envelope::ORIGIN_FLAG);
    let record = envelope::decode(SEQ, &golden).unwrap();
    assert_eq!(record.origin, Some(origin));
    assert_eq!(record.event, event);
    // A damaged origin block fails the checksum, like any other byte.
    let mut bad = golden.clone();
    bad[17] ^= 0x01;
    assert!(envelope::decode(SEQ, &bad).is_err());
}

#[test]
fn kernel_variants_keep_their_numbers() {
    // Old logs hold these indices; a new kernel goes last.
    use engram_events::KernelKind;
    let config = bincode::config::standard();
    for (kernel, index) in [
        (KernelKind::Matern32, 0u8),
        (KernelKind::Matern52, 1),
        (KernelKind::SquaredExponential, 2),
        (KernelKind::Selected, 3),
    ] {
        assert_eq!(
            bincode::encode_to_vec(kernel, config).unwrap(),
            [index],
            "{kernel:?}"
        );
    }
}

#[test]
fn engine_setting_variants_keep_their_numbers() {
    // Runs of schema v4 hold these indices; a new variant goes last.
    use engram_events::engine::{BatchStrategy, HyperPrior, OutputWarp, Recommend, Variance};
    fn index(value: impl bincode::Encode) -> u8 {
        bincode::encode_to_vec(value, bincode::config::standard()).unwrap()[0]
    }
    let priors = [
        HyperPrior::Flat,
        HyperPrior::DimensionScaled,
        HyperPrior::DimensionScaledLogShare,
    ];
    assert_eq!(priors.map(index), [0, 1, 2]);
    assert_eq!(
        [Variance::Profiled, Variance::UnitSignal].map(index),
        [0, 1]
    );
    let recommend = [
        Recommend::Evaluated,
        Recommend::Box { sd_weight: 1.0 },
        Recommend::Supported {
            sd_weight: 1.0,
            ratio: 0.5,
        },
    ];
    assert_eq!(recommend.map(index), [0, 1, 2]);
    // A variant's fields keep their order too: sd weight, then ratio.
    let supported = recommend[2];
    let bytes = bincode::encode_to_vec(supported, bincode::config::standard()).unwrap();
    let expected: Vec<u8> = [
        vec![2],
        1.0f64.to_le_bytes().to_vec(),
        0.5f64.to_le_bytes().to_vec(),
    ]
    .concat();
    assert_eq!(bytes, expected);
    let json = serde_json::to_string(&supported).unwrap();
    assert_eq!(json, r#"{"supported":{"sd_weight":1.0,"ratio":0.5}}"#);
    assert_eq!(serde_json::from_str::<Recommend>(&json).unwrap(), supported);
    let batch = [BatchStrategy::KrigingBeliever, BatchStrategy::ConstantLiar];
    assert_eq!(batch.map(index), [0, 1]);
    assert_eq!(
        [OutputWarp::None, OutputWarp::YeoJohnson].map(index),
        [0, 1]
    );
}
