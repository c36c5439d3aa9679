//! The report on a small synthetic log, against numbers computed by hand.

use engram_events::{
    Budget, Direction, Event, InfillKind, KernelKind, ParamSpace, ParamSpec, Phase, RunFinished,
    RunStarted, Termination, TransferredPoint, TrialEvaluated,
};
use engram_report::analysis::{self, fold};
use engram_report::plot;

fn started(run: u64, object: &str, from: Option<&str>) -> Event {
    Event::RunStarted(RunStarted {
        run,
        object: object.into(),
        space: ParamSpace {
            params: vec![ParamSpec {
                name: "x".into(),
                low: 0.0,
                high: 1.0,
                unit: String::new(),
            }],
        },
        budget: Budget {
            init: 3,
            infill: 2,
            final_evals: 2,
        },
        seed: run,
        beta: 0.7,
        infill: InfillKind::Eqi,
        kernel: KernelKind::Matern32,
        direction: Direction::Maximize,
        parallel: 1,
        transferred: from
            .map(|f| {
                vec![TransferredPoint {
                    from_object: f.into(),
                    from_run: 0,
                    unit_params: vec![0.5],
                    final_mean: 50.0,
                }]
            })
            .unwrap_or_default(),
        arm: String::new(),
        heap_seed: 0,
        prior: None,
        transferred_first: false,
        engine: None,
    })
}

fn trial(run: u64, iteration: u32, phase: Phase, score: Option<f64>) -> Event {
    Event::TrialEvaluated(TrialEvaluated {
        run,
        iteration,
        phase,
        unit_params: vec![0.5],
        params: vec![0.5],
        score,
        attempts: 15,
        successes: 0,
        wall_time_us: 2_000_000,
        failure: score.is_none().then(|| "boom".to_string()),
    })
}

fn finished(run: u64, object: &str, finals: &[f64]) -> Event {
    Event::RunFinished(RunFinished {
        run,
        object: object.into(),
        best_unit_params: vec![0.5],
        best_params: vec![0.5],
        predicted: Some(50.0),
        final_scores: finals.to_vec(),
        termination: Termination::Completed,
    })
}

/// Two cold runs of A, one of B with transfer from A, one unfinished run of A.
fn log() -> Vec<Event> {
    use Phase::*;
    let mut v = vec![started(0, "A", None)];
    for (i, (p, s)) in [
        (Init, 0.0),
        (Init, 40.0),
        (Init, 20.0),
        (Infill, 60.0),
        (Infill, 20.0),
    ]
    .iter()
    .enumerate()
    {
        v.push(trial(0, i as u32, *p, Some(*s)));
    }
    v.extend([
        trial(0, 5, Final, Some(60.0)),
        trial(0, 6, Final, Some(80.0)),
    ]);
    v.push(finished(0, "A", &[60.0, 80.0]));
    v.push(started(1, "A", None));
    let run1: [(Phase, Option<f64>); 5] = [
        (Init, Some(20.0)),
        (Init, None),
        (Init, Some(20.0)),
        (Infill, Some(100.0)),
        (Infill, Some(40.0)),
    ];
    for (i, (p, s)) in run1.into_iter().enumerate() {
        v.push(trial(1, i as u32, p, s));
    }
    v.extend([
        trial(1, 5, Final, Some(100.0)),
        trial(1, 6, Final, Some(100.0)),
    ]);
    v.push(finished(1, "A", &[100.0, 100.0]));
    v.push(started(2, "B", Some("A")));
    for i in 0..5 {
        let p = if i == 2 {
            Transfer
        } else if i < 3 {
            Init
        } else {
            Infill
        };
        v.push(trial(2, i, p, Some(f64::from(i) * 10.0)));
    }
    v.extend([
        trial(2, 5, Final, Some(40.0)),
        trial(2, 6, Final, Some(60.0)),
    ]);
    v.push(finished(2, "B", &[40.0, 60.0]));
    v.push(started(3, "A", None));
    v.push(trial(3, 0, Init, Some(90.0)));
    v
}

#[test]
fn curves_table_iii_and_costs_are_the_hand_computed_ones() {
    let events = log();
    let facts = fold(&events);
    assert_eq!(facts.runs.len(), 3, "the unfinished run is left out");
    assert_eq!(facts.unfinished, vec![(3, "A".to_string(), 1)]);

    // Run 0, init step: scores 0, 40, 20 → Q3 0, 30, 30 → running max 0, 30, 30.
    let r0 = &facts.runs[0];
    let init = analysis::max_q3_curve(&r0.scores_in(&[Phase::Init, Phase::Transfer]));
    assert_eq!(init, vec![0.0, 30.0, 30.0]);
    // Infill restarts: 60, 20 → Q3 60, 50 → max 60, 60.
    assert_eq!(
        analysis::max_q3_curve(&r0.scores_in(&[Phase::Infill])),
        vec![60.0, 60.0]
    );
    // Run 1, init: 20, (failed), 20 → 20, 20; mean with run 0 position by position.
    let r1 = &facts.runs[1];
    let init1 = analysis::max_q3_curve(&r1.scores_in(&[Phase::Init]));
    assert_eq!(init1, vec![20.0, 20.0]);
    assert_eq!(analysis::mean_curve(&[init, init1]), vec![10.0, 25.0, 30.0]);

    // Table III: A (runs 0, 1): all finals 60, 80, 100, 100 → mean 85, sd 19.149, median 90;
    // best run 1: 100 ± 0, 100. B_TL_A... one point transferred → "B_TL1_A".
    let t = analysis::table_iii(&facts.runs);
    assert_eq!(t.len(), 2);
    assert_eq!(t[0].reference, "A");
    assert_eq!(t[0].runs, 2);
    assert_eq!(t[0].all.mean, 85.0);
    assert!((t[0].all.sd - 19.148_542).abs() < 1e-5);
    assert_eq!(t[0].all.median, 90.0);
    assert_eq!(
        (t[0].best_run, t[0].best.mean, t[0].best.sd),
        (1, 100.0, 0.0)
    );
    assert_eq!(t[1].reference, "B_TL1_A");
    assert_eq!((t[1].all.mean, t[1].all.median), (50.0, 50.0));

    // Trials to 90 %: run 0's curve over init+infill (not restarted): 0, 40→30, 30, 45, 40→…
    // scores 0,40,20,60,20 → Q3 0,30,30,45,40 → max 0,30,30,45,45; 90 % of 45 = 40.5 → trial 4.
    assert_eq!(analysis::trials_to_fraction(r0, 0.9), Some(4));

    let costs = analysis::cost_rows(&facts.runs);
    assert_eq!(costs[0].trials, 14);
    assert!((costs[0].seconds_per_trial - 2.0).abs() < 1e-12);
    assert!((costs[0].total_seconds - 28.0).abs() < 1e-9);

    let sim = analysis::similarity_rows(&facts);
    assert_eq!(sim.len(), 1);
    assert_eq!(
        (sim[0].requested.as_str(), sim[0].most_similar.as_str()),
        ("B", "A")
    );
    assert_eq!(sim[0].distance, None, "no embeddings in this log");
}

#[test]
fn figures_are_drawn_to_non_empty_svg_and_png() {
    let facts = fold(&log());
    let fig = plot::Figure::Boxes {
        title: "finals".into(),
        groups: analysis::groups(&facts.runs)
            .iter()
            .map(|(g, rs)| {
                (
                    g.clone(),
                    rs.iter().filter_map(|r| r.final_mean()).collect(),
                )
            })
            .collect(),
    };
    let svg = plot::svg(&fig).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("B_TL1_A"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    let png = plot::png(&fig).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(png.len() > 2000);
}
