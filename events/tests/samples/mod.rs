//! One canonical instance of every event type, shared by the event tests.

use engram_events::*;

pub fn space() -> ParamSpace {
    ParamSpace {
        params: vec![
            ParamSpec {
                name: "grasp_depth".into(),
                low: 0.0,
                high: 0.03,
                unit: "m".into(),
            },
            ParamSpec {
                name: "cone_half_angle".into(),
                low: 5.0,
                high: 45.0,
                unit: "deg".into(),
            },
        ],
    }
}

pub fn samples() -> Vec<Event> {
    let cloud = vec![[0.0, 0.5, -0.25], [1.0, 2.0, 3.0]];
    vec![
        Event::ObjectObserved(ObjectObserved {
            object: "hex-nut".into(),
            source: ObjectSource::File {
                path: "parts/nut.ply".into(),
            },
            cloud_digest: cloud_digest(&cloud),
            cloud,
            size_m: Some(0.0125),
        }),
        Event::RunStarted(RunStarted {
            run: 3,
            object: "hex-nut".into(),
            space: space(),
            budget: Budget::PAPER,
            seed: 42,
            beta: 0.7,
            infill: InfillKind::Eqi,
            kernel: KernelKind::Matern32,
            direction: Direction::Maximize,
            parallel: 1,
            transferred: vec![TransferredPoint {
                from_object: "washer".into(),
                from_run: 1,
                unit_params: vec![0.25, 0.75],
                final_mean: 66.5,
            }],
            arm: "transfer".into(),
            heap_seed: 99,
            prior: Some(TransferPrior {
                from_object: "washer".into(),
                similarity_weight: 0.8,
                points: vec![
                    PriorPoint {
                        unit_params: vec![0.25, 0.75],
                        score: 60.0,
                    },
                    PriorPoint {
                        unit_params: vec![0.5, 0.125],
                        score: 13.5,
                    },
                ],
            }),
            transferred_first: true,
            engine: Some(Box::new(EngineSettings {
                kappa: 2.5,
                warp: engine::OutputWarp::YeoJohnson,
                ..EngineSettings::schema_v3(InfillKind::ConfidenceBound)
            })),
        }),
        Event::TrialEvaluated(TrialEvaluated {
            run: 3,
            iteration: 17,
            phase: Phase::Transfer,
            unit_params: vec![0.25, 0.75],
            params: vec![0.0075, 35.0],
            score: Some(60.0),
            attempts: 15,
            successes: 9,
            wall_time_us: 1_234_567,
            failure: None,
        }),
        Event::RunFinished(RunFinished {
            run: 3,
            object: "hex-nut".into(),
            best_unit_params: vec![0.5, 0.5],
            best_params: vec![0.015, 25.0],
            predicted: Some(71.25),
            final_scores: vec![66.0, 73.0, 80.0],
            termination: Termination::Completed,
        }),
        Event::EmbeddingComputed(EmbeddingComputed {
            object: "hex-nut".into(),
            model_id: "pointnet-v1".into(),
            vector: vec![0.0, 1.5, -2.25, 1e-3],
        }),
    ]
}
