//! The engine settings a run records: every one survives the trip through the event,
//! and the engine of runs recorded before they were is pinned.

use engram_bo::cmaes::CmaesSettings;
use engram_bo::gp::{GpSettings, HyperPrior, Variance};
use engram_bo::schedule::ModelSchedule;
use engram_bo::warp::OutputWarp;
use engram_bo::{default_engine, BatchStrategy, BoConfig, ConfigError, Recommend};
use engram_events::{EngineSettings, InfillKind, KernelKind};

const EVERY_INFILL: [InfillKind; 5] = [
    InfillKind::Eqi,
    InfillKind::EqiPaperCompat,
    InfillKind::Ei,
    InfillKind::ConfidenceBound,
    InfillKind::NoisyEi,
];

#[test]
fn today_s_defaults_are_the_engine_of_runs_recorded_before_the_settings_were_but_for_its_changes() {
    // Each default changed since schema v3 (whose runs record no settings and resume
    // with `schema_v3`, which stays as it is) is listed here; every other setting is v3's.
    for infill in EVERY_INFILL {
        let mut expected = EngineSettings::schema_v3(infill);
        if infill == InfillKind::ConfidenceBound {
            // Since schema v4's runs record it: the box point unless a smooth model's
            // is better supported by the evaluations.
            expected.recommend = Recommend::Supported {
                sd_weight: 1.0,
                ratio: 0.5,
            };
        }
        assert_eq!(default_engine(infill), expected, "{infill:?}");
    }
}

#[test]
fn every_setting_survives_the_trip_through_the_event() {
    let config = BoConfig::builder(3)
        .infill(InfillKind::ConfidenceBound)
        .kernel(KernelKind::Matern52)
        .kappa(1.5)
        .batch(BatchStrategy::ConstantLiar)
        .recommend(Recommend::Box { sd_weight: 0.25 })
        .reported_noise(false)
        .gp(GpSettings {
            kernel: KernelKind::Matern52,
            theta_min: 0.02,
            theta_max: 5.0,
            alpha_min: 0.05,
            alpha_max: 0.999,
            screened: 20,
            starts: 3,
            iters_max: 40,
            prior: HyperPrior::DimensionScaledLogShare,
            variance: Variance::UnitSignal,
            noise_variance: None,
        })
        .cmaes(CmaesSettings {
            sigma0: 0.1,
            evals_max: 700,
            restarts: 1,
            tol_x: 1e-5,
            tol_fun: 1e-8,
            popsize: Some(9),
            screen: 64,
        })
        .schedule(ModelSchedule {
            anchor_growth: Some(1.5),
            refine_iters: 4,
            local_max: Some(120),
        })
        .warp(OutputWarp::YeoJohnson)
        .build()
        .unwrap();
    let engine = config.engine();
    assert_ne!(engine, default_engine(InfillKind::ConfidenceBound));
    let again = BoConfig::builder(3)
        .infill(InfillKind::ConfidenceBound)
        .kernel(KernelKind::Matern52)
        .engine(&engine)
        .build()
        .unwrap();
    assert_eq!(again.engine(), engine);
    assert_eq!(again.kernel(), KernelKind::Matern52);
}

#[test]
fn every_default_engine_passes_the_event_s_validation() {
    for infill in EVERY_INFILL {
        assert_eq!(default_engine(infill).validate(), Ok(()), "{infill:?}");
    }
}

#[test]
fn recorded_settings_the_engine_cannot_run_are_refused() {
    let mut engine = default_engine(InfillKind::ConfidenceBound);
    engine.kappa = f64::NAN;
    let built = BoConfig::builder(2).engine(&engine).build();
    assert!(matches!(built, Err(ConfigError::Kappa(_))), "{built:?}");
    // What the event refuses, the builder refuses too.
    let mut engine = default_engine(InfillKind::ConfidenceBound);
    engine.search.evals_max = 10_000_000;
    let built = BoConfig::builder(2).engine(&engine).build();
    assert!(
        matches!(&built, Err(ConfigError::Engine(e)) if e.to_string().contains("evals_max")),
        "{built:?}"
    );
}
