//! The envelope decoder against damaged, foreign and random input.

mod samples;

use engram_events::engine::Recommend;
use engram_events::*;
use proptest::prelude::*;

fn record(i: usize) -> Vec<u8> {
    envelope::encode(5, 99, &samples::samples()[i]).unwrap()
}

#[test]
fn truncated_records_are_rejected() {
    let bytes = record(2);
    for len in 0..bytes.len() {
        let err = envelope::decode(5, &bytes[..len]).unwrap_err();
        assert!(
            matches!(
                err,
                DecodeError::Truncated { .. } | DecodeError::LengthMismatch { .. }
            ),
            "len {len}: {err}"
        );
    }
}

#[test]
fn every_single_bit_flip_is_caught() {
    for i in 0..EventType::ALL.len() {
        let bytes = record(i);
        for bit in 0..bytes.len() * 8 {
            let mut bad = bytes.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            assert!(envelope::decode(5, &bad).is_err(), "event {i} bit {bit}");
        }
    }
}

#[test]
fn a_record_under_the_wrong_seq_fails_its_checksum() {
    let err = envelope::decode(6, &record(0)).unwrap_err();
    assert!(matches!(err, DecodeError::Checksum { .. }), "{err}");
}

#[test]
fn unknown_type_and_version_are_named() {
    // Re-checksum a record with a changed header so the header itself is what fails.
    let reseal = |mut bytes: Vec<u8>, at: usize, value: u8| {
        bytes[at] = value;
        let n = bytes.len() - 4;
        let crc = crc32c_of(5, &bytes[..n]);
        bytes[n..].copy_from_slice(&crc.to_le_bytes());
        bytes
    };
    let err = envelope::decode(5, &reseal(record(0), 1, 200)).unwrap_err();
    assert_eq!(err, DecodeError::UnknownType(200));
    let err = envelope::decode(5, &reseal(record(0), 0, 9)).unwrap_err();
    assert_eq!(err, DecodeError::UnknownFormat(9));
    let err = envelope::decode(5, &reseal(record(0), 2, 9)).unwrap_err();
    assert!(
        matches!(err, DecodeError::UnsupportedVersion { version: 9, .. }),
        "{err}"
    );
}

fn crc32c_of(seq: u64, body: &[u8]) -> u32 {
    // Independent CRC-32C (Castagnoli, reflected 0x82F63B78) so the test does not
    // trust the implementation it checks.
    let mut crc = !0u32;
    for &byte in seq.to_be_bytes().iter().chain(body) {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn invalid_events_are_refused_before_encoding() {
    let Event::TrialEvaluated(mut trial) = samples::samples()[2].clone() else {
        unreachable!()
    };
    trial.score = Some(f64::NAN);
    let err = envelope::encode(0, 0, &Event::TrialEvaluated(trial.clone())).unwrap_err();
    assert!(err.to_string().contains("score"), "{err}");
    trial.score = Some(1.0);
    trial.unit_params[1] = 1.5;
    let err = envelope::encode(0, 0, &Event::TrialEvaluated(trial.clone())).unwrap_err();
    assert!(err.to_string().contains("outside [0, 1]"), "{err}");
    trial.unit_params[1] = 0.5;
    trial.failure = Some("evaluator died".into());
    let err = envelope::encode(0, 0, &Event::TrialEvaluated(trial)).unwrap_err();
    assert!(err.to_string().contains("exactly one"), "{err}");
}

#[test]
fn names_with_control_characters_are_refused() {
    // Regression: names with escape sequences were printed raw into terminals.
    let Event::ObjectObserved(mut o) = samples::samples()[0].clone() else {
        unreachable!()
    };
    o.object = "peg\u{1b}[2J".into();
    let err = envelope::encode(0, 0, &Event::ObjectObserved(o)).unwrap_err();
    assert!(err.to_string().contains("control"), "{err}");
}

#[test]
fn engine_settings_a_proposal_cannot_run_on_are_refused_by_name() {
    let run_started = || {
        samples::samples()
            .into_iter()
            .find_map(|e| match e {
                Event::RunStarted(s) => Some(s),
                _ => None,
            })
            .unwrap()
    };
    type Spoil = fn(&mut engram_events::EngineSettings);
    let cases: [(&str, Spoil); 7] = [
        ("engine.kappa", |e| e.kappa = f64::NAN),
        ("engine.recommend.ratio", |e| {
            e.recommend = Recommend::Supported {
                sd_weight: 1.0,
                ratio: f64::NAN,
            }
        }),
        ("engine.recommend.ratio", |e| {
            e.recommend = Recommend::Supported {
                sd_weight: 1.0,
                ratio: 1.5,
            }
        }),
        ("engine.fit.theta_max", |e| {
            e.fit.theta_max = e.fit.theta_min / 2.0
        }),
        ("engine.fit.starts", |e| e.fit.starts = 0),
        ("engine.search.popsize", |e| e.search.popsize = Some(1)),
        ("engine.schedule.anchor_growth", |e| {
            e.schedule.anchor_growth = Some(1.0)
        }),
    ];
    for (field, spoil) in cases {
        let mut started = run_started();
        spoil(started.engine.as_mut().unwrap());
        let err = envelope::encode(0, 0, &Event::RunStarted(started)).unwrap_err();
        assert!(err.to_string().contains(field), "{field}: {err}");
    }
}

#[test]
fn bad_spaces_name_the_problem() {
    let mut space = samples::space();
    space.params[1].low = 50.0;
    assert!(matches!(
        space.validate(),
        Err(ValidationError::EmptyRange { .. })
    ));
    let mut space = samples::space();
    space.params[1].name = "grasp_depth".into();
    assert_eq!(
        space.validate(),
        Err(ValidationError::DuplicateParam("grasp_depth".into()))
    );
}

fn arb_trial() -> impl Strategy<Value = Event> {
    (
        0..=engram_events::RUN_ID_MAX,
        any::<u32>(),
        prop::collection::vec(0.0f64..=1.0, 1..12),
        prop::option::of(-1e6f64..1e6),
        any::<u64>(),
    )
        .prop_map(|(run, iteration, unit, score, wall)| {
            let failure = score.is_none().then(|| "no grasp found".to_string());
            Event::TrialEvaluated(TrialEvaluated {
                run,
                iteration,
                phase: Phase::Infill,
                params: unit.iter().map(|u| u * 3.0 - 1.0).collect(),
                unit_params: unit,
                score,
                attempts: 15,
                successes: 3,
                wall_time_us: wall,
                failure,
            })
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Random bytes never panic the decoder and never decode (the CRC guards them).
    #[test]
    fn random_bytes_are_rejected(seq in any::<u64>(), bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        prop_assert!(envelope::decode(seq, &bytes).is_err());
    }

    /// Random damage to a valid record never panics and never yields a different event.
    #[test]
    fn mutated_records_never_decode_to_garbage(
        i in 0usize..5,
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let original = record(i);
        let mut bytes = original.clone();
        for (at, value) in edits {
            let at = at.index(bytes.len());
            bytes[at] = value;
        }
        if let Ok(rec) = envelope::decode(5, &bytes) {
            prop_assert_eq!(bytes, original, "decoded {:?}", rec.event);
        }
    }

    /// A run id beyond `RUN_ID_MAX` is refused before anything is written.
    #[test]
    fn run_ids_beyond_the_limit_are_refused(event in arb_trial(), extra in 1..=engram_events::RUN_ID_MAX) {
        let Event::TrialEvaluated(mut t) = event else { unreachable!() };
        t.run = engram_events::RUN_ID_MAX + extra;
        prop_assert!(envelope::encode(0, 0, &Event::TrialEvaluated(t)).is_err());
    }

    /// Any valid trial survives the round trip exactly.
    #[test]
    fn trials_round_trip(event in arb_trial(), seq in any::<u64>(), at in any::<u64>()) {
        let bytes = envelope::encode(seq, at, &event).unwrap();
        let rec = envelope::decode(seq, &bytes).unwrap();
        prop_assert_eq!(rec, Record { seq, recorded_at_us: at, origin: None, event });
    }
}

proptest! {
    /// Any origin with a valid cell name survives the round trip; an invalid name is
    /// refused before anything is encoded.
    #[test]
    fn replicated_records_round_trip(seq in any::<u64>(), oseq in any::<u64>(), at in any::<u64>(), name in "[A-Za-z0-9_-]{1,64}") {
        let origin = engram_events::Origin { cell: name, seq: oseq, recorded_at_us: at };
        let event = engram_events::Event::EmbeddingComputed(engram_events::EmbeddingComputed {
            object: "peg".into(),
            model_id: "m".into(),
            vector: vec![1.0],
        });
        let bytes = envelope::encode_replicated(seq, at, &origin, &event).unwrap();
        let rec = envelope::decode(seq, &bytes).unwrap();
        prop_assert_eq!(rec.origin, Some(origin.clone()));
        let bad = engram_events::Origin { cell: format!("{}.x", origin.cell), ..origin };
        prop_assert!(envelope::encode_replicated(seq, at, &bad, &event).is_err());
    }
}
