//! The design, the criteria and the infill maximiser.

use engram_bo::acquisition::{eqi_moments, eqi_value};
use engram_bo::cmaes::{minimize, CmaesSettings};
use engram_bo::gp::Prediction;
use engram_bo::lhs::{maximin_lhs, min_distance, random_lhs};
use engram_bo::normal;
use engram_bo::rng::Rng;

#[test]
fn lhs_has_one_point_per_stratum() {
    let mut rng = Rng::new(4);
    for design in [random_lhs(18, 9, &mut rng), maximin_lhs(18, 9, &mut rng)] {
        for k in 0..9 {
            let mut strata: Vec<usize> = design
                .iter()
                .map(|p| (p[k] * 18.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..18).collect::<Vec<_>>());
        }
    }
}

#[test]
fn maximin_lhs_beats_random_lhs_on_min_distance() {
    let mut wins = 0;
    let mut ratios = Vec::new();
    for seed in 0..20 {
        let mut rng = Rng::new(seed);
        let random = min_distance(&random_lhs(18, 9, &mut rng));
        let maximin = min_distance(&maximin_lhs(18, 9, &mut rng));
        wins += usize::from(maximin > random);
        ratios.push(maximin / random);
    }
    ratios.sort_by(f64::total_cmp);
    assert!(wins >= 19, "maximin won {wins}/20");
    assert!(ratios[10] > 1.3, "median ratio {}", ratios[10]);
}

#[test]
fn normal_functions_match_known_values() {
    assert!((normal::cdf(0.0) - 0.5).abs() < 1e-15);
    assert!((normal::cdf(1.959_963_984_540_054) - 0.975).abs() < 1e-14);
    assert!((normal::quantile(0.7) - 0.524_400_512_708_041).abs() < 1e-13);
    assert!((normal::quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-13);
    for p in [1e-10, 0.01, 0.3, 0.5, 0.9, 0.999_999] {
        assert!((normal::cdf(normal::quantile(p)) - p).abs() < 1e-14 * p.max(1e-3) * 1e3);
    }
    // log EI kernel is continuous across its switch and matches the direct formula.
    let direct = |u: f64| (u * normal::cdf(u) + normal::pdf(u)).ln();
    for u in [-9.99, -5.0, 0.0, 2.0] {
        assert!((normal::log_ei_kernel(u) - direct(u)).abs() < 1e-9, "{u}");
    }
    let (a, b) = (
        normal::log_ei_kernel(-30.0 - 1e-9),
        normal::log_ei_kernel(-30.0 + 1e-9),
    );
    assert!((a - b).abs() < 1e-6, "{a} {b}");
    assert!(normal::log_ei_kernel(-1e3).is_finite());
}

#[test]
fn eqi_matches_hand_computed_values() {
    // m = 1.0, s = 0.5 (latent), τ = 0.3, β = 0.7, q_min = 1.2.
    let z = 0.524_400_512_708_041_f64; // Φ⁻¹(0.7)
    let p = Prediction { mean: 1.0, sd: 0.5 };
    // Correct form: m_Q = m + z √(τ²s²/(τ²+s²)), s_Q = s²/√(τ²+s²).
    let (m_q, s_q) = eqi_moments(p, 0.3, z, false);
    let expect_mq = 1.0 + z * (0.09f64 * 0.25 / 0.34).sqrt();
    let expect_sq = 0.25 / 0.34f64.sqrt();
    assert!((m_q - expect_mq).abs() < 1e-15 && (s_q - expect_sq).abs() < 1e-15);
    // m_Q = 1.134900918966..., s_Q = 0.428746462856...; u = (1.2 − m_Q)/s_Q.
    assert!((m_q - 1.134_900_918_966).abs() < 1e-11, "{m_q}");
    assert!((s_q - 0.428_746_462_856).abs() < 1e-11, "{s_q}");
    let u = (1.2 - m_q) / s_q;
    let eqi = eqi_value(1.2, m_q, s_q);
    let by_hand = (1.2 - m_q) * normal::cdf(u) + s_q * normal::pdf(u);
    assert!((eqi - by_hand).abs() < 1e-15);
    assert!((eqi - 0.205_562_500_288).abs() < 1e-11, "{eqi}");

    // mlrMBO variant: s' = √(s² + τ²); m_Q uses τ (not τ²): m + z √(τ s'²/(τ + s'²)).
    let (m_q, s_q) = eqi_moments(p, 0.3, z, true);
    let s2: f64 = 0.25 + 0.09;
    assert!((m_q - (1.0 + z * (0.3 * s2 / (0.3 + s2)).sqrt())).abs() < 1e-15);
    assert!((s_q - s2 / (0.09f64 + s2).sqrt()).abs() < 1e-15);
}

fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

#[test]
fn cmaes_solves_10d_rosenbrock() {
    let settings = CmaesSettings {
        sigma0: 0.1,
        evals_max: 60_000,
        restarts: 4,
        tol_x: 1e-12,
        tol_fun: 1e-14,
        popsize: None,
        screen: 0,
    };
    let mut f = |pop: &[Vec<f64>]| pop.iter().map(|x| rosenbrock(x)).collect::<Vec<_>>();
    let result = minimize(
        &mut f,
        &[-1.0; 10],
        &[-5.0; 10],
        &[5.0; 10],
        &settings,
        &mut Rng::new(5),
    );
    assert!(
        result.f < 1e-8,
        "f = {} after {} evals",
        result.f,
        result.evals
    );
    assert!(
        result.x.iter().all(|v| (v - 1.0).abs() < 1e-3),
        "{:?}",
        result.x
    );
}

#[test]
fn cmaes_respects_the_box() {
    // Unconstrained optimum at 2.0, box [0, 1]: the answer is the corner.
    let mut f = |pop: &[Vec<f64>]| {
        pop.iter()
            .map(|x| x.iter().map(|v| (v - 2.0).powi(2)).sum())
            .collect::<Vec<f64>>()
    };
    let result = minimize(
        &mut f,
        &[0.5; 4],
        &[0.0; 4],
        &[1.0; 4],
        &CmaesSettings::default(),
        &mut Rng::new(1),
    );
    assert!(
        result
            .x
            .iter()
            .all(|v| (0.0..=1.0).contains(v) && *v > 0.999),
        "{:?}",
        result.x
    );
}
