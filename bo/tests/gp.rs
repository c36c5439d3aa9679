//! The Gaussian process against closed forms and finite differences.

use engram_bo::gp::{
    log_likelihood_with, log_prior, Gp, GpError, GpSettings, Hyper, Variance, SELECTED_AMONG,
};
use engram_bo::kernel::Kernel;
use engram_bo::rng::Rng;
use engram_events::KernelKind;

/// `n` points drawn uniformly in the unit cube of dimension `d`.
fn uniform_points(rng: &mut Rng, n: usize, d: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| (0..d).map(|_| rng.uniform()).collect())
        .collect()
}

fn matern32(h: f64, theta: f64) -> f64 {
    let r = 3f64.sqrt() * h / theta;
    (1.0 + r) * (-r).exp()
}

#[test]
fn two_point_posterior_matches_the_closed_form() {
    // 1-D, points 0.2 and 0.7, values 1 and 3, θ = 0.5, α = 0.8.
    let x = vec![vec![0.2], vec![0.7]];
    let y = [1.0, 3.0];
    let (theta, alpha) = (0.5, 0.8);
    let gp = Gp::with_hyper(
        &x,
        &y,
        KernelKind::Matern32,
        Hyper {
            theta: vec![theta],
            alpha,
        },
    )
    .unwrap();

    // By hand, in standardised units: ys = ±1/√2 (mean 2, sd √2).
    let sd = 2f64.sqrt();
    let ys = [-1.0 / sd, 1.0 / sd];
    let r12 = matern32(0.5, theta);
    let m12 = alpha * r12; // M = [[1, m12], [m12, 1]]
    let det = 1.0 - m12 * m12;
    let minv = [[1.0 / det, -m12 / det], [-m12 / det, 1.0 / det]];
    let minv_one = [minv[0][0] + minv[0][1], minv[1][0] + minv[1][1]];
    let one_minv_one = minv_one[0] + minv_one[1];
    let mu = (minv_one[0] * ys[0] + minv_one[1] * ys[1]) / one_minv_one;
    let z = [ys[0] - mu, ys[1] - mu];
    let w = [
        minv[0][0] * z[0] + minv[0][1] * z[1],
        minv[1][0] * z[0] + minv[1][1] * z[1],
    ];
    let v = (z[0] * w[0] + z[1] * w[1]) / 2.0;

    for xs in [0.0, 0.2, 0.45, 0.9] {
        let r = [
            alpha * matern32((xs - 0.2f64).abs(), theta),
            alpha * matern32((xs - 0.7f64).abs(), theta),
        ];
        let mean = mu + r[0] * w[0] + r[1] * w[1];
        let rmr = r[0] * (minv[0][0] * r[0] + minv[0][1] * r[1])
            + r[1] * (minv[1][0] * r[0] + minv[1][1] * r[1]);
        let trend = 1.0 - (minv_one[0] * r[0] + minv_one[1] * r[1]);
        let var = v * (alpha - rmr + trend * trend / one_minv_one);
        let p = gp.predict(&[xs]);
        assert!(
            (p.mean - (2.0 + sd * mean)).abs() < 1e-12,
            "mean at {xs}: {} vs {}",
            p.mean,
            2.0 + sd * mean
        );
        assert!((p.sd - sd * var.sqrt()).abs() < 1e-12, "sd at {xs}");
    }
    assert!((gp.noise_sd() - sd * (v * (1.0 - alpha)).sqrt()).abs() < 1e-12);
}

#[test]
fn a_noise_free_model_interpolates() {
    let x: Vec<Vec<f64>> = (0..6)
        .map(|i| vec![i as f64 / 5.0, (i * 7 % 6) as f64 / 5.0])
        .collect();
    let y: Vec<f64> = x.iter().map(|p| (3.0 * p[0]).sin() + p[1]).collect();
    for kernel in [
        KernelKind::Matern32,
        KernelKind::Matern52,
        KernelKind::SquaredExponential,
    ] {
        let gp = Gp::with_hyper(
            &x,
            &y,
            kernel,
            Hyper {
                theta: vec![0.4, 0.6],
                alpha: 1.0 - 1e-10,
            },
        )
        .unwrap();
        for (p, v) in x.iter().zip(&y) {
            let pred = gp.predict(p);
            assert!(
                (pred.mean - v).abs() < 1e-4,
                "{kernel:?} at {p:?}: {} vs {v}",
                pred.mean
            );
            assert!(pred.sd < 1e-3, "{kernel:?} sd at data {}", pred.sd);
        }
    }
}

#[test]
fn likelihood_gradient_matches_finite_differences() {
    let mut rng = Rng::new(3);
    let x = uniform_points(&mut rng, 15, 3);
    let y: Vec<f64> = x
        .iter()
        .map(|p| (4.0 * p[0]).cos() + p[1] * p[2] + 0.1 * rng.normal())
        .collect();
    for kernel in [
        KernelKind::Matern32,
        KernelKind::Matern52,
        KernelKind::SquaredExponential,
    ] {
        let hyper = Hyper {
            theta: vec![0.3, 0.8, 0.5],
            alpha: 0.85,
        };
        for variance in [Variance::Profiled, Variance::UnitSignal] {
            let settings = GpSettings {
                kernel,
                variance,
                ..GpSettings::default()
            };
            let (_, g_theta, g_alpha) = log_likelihood_with(&x, &y, &settings, &hyper).unwrap();
            let f = |h: &Hyper| log_likelihood_with(&x, &y, &settings, h).unwrap().0;
            let eps = 1e-6;
            for (k, g) in g_theta.iter().enumerate() {
                let (mut up, mut dn) = (hyper.clone(), hyper.clone());
                up.theta[k] += eps;
                dn.theta[k] -= eps;
                let fd = (f(&up) - f(&dn)) / (2.0 * eps);
                assert!(
                    (fd - g).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{kernel:?} {variance:?} θ{k}: {fd} vs {g}"
                );
            }
            let (mut up, mut dn) = (hyper.clone(), hyper.clone());
            up.alpha += eps;
            dn.alpha -= eps;
            let fd = (f(&up) - f(&dn)) / (2.0 * eps);
            assert!(
                (fd - g_alpha).abs() < 1e-5 * (1.0 + fd.abs()),
                "{kernel:?} {variance:?} α: {fd} vs {g_alpha}"
            );
        }
    }
}

#[test]
fn mle_finds_short_length_scales_for_relevant_inputs_and_the_noise_level() {
    let mut rng = Rng::new(11);
    let x = uniform_points(&mut rng, 60, 3);
    // Depends strongly on x0, weakly on x1, not at all on x2; noise sd 0.05.
    let y: Vec<f64> = x
        .iter()
        .map(|p| (6.0 * p[0]).sin() + 0.3 * p[1] + 0.05 * rng.normal())
        .collect();
    let gp = Gp::fit(&x, &y, &GpSettings::default(), &mut Rng::new(1)).unwrap();
    let theta = &gp.hyper().theta;
    assert!(theta[0] < theta[1] && theta[0] < theta[2], "θ = {theta:?}");
    assert!(
        theta[2] > 1.0,
        "irrelevant input should get a long length-scale: {theta:?}"
    );
    let tau = gp.noise_sd();
    assert!(tau > 0.02 && tau < 0.12, "noise sd {tau}");
    // The fitted likelihood beats the starting centre.
    let centre = Hyper {
        theta: vec![(0.01f64 * 2.0).sqrt(); 3],
        alpha: 0.9,
    };
    let settings = GpSettings::default().with_kernel(KernelKind::Matern32);
    let at_centre = log_likelihood_with(&x, &y, &settings, &centre).unwrap().0;
    assert!(gp.log_likelihood() > at_centre);
}

#[test]
fn bad_data_is_a_typed_error() {
    let settings = GpSettings::default();
    let err = Gp::fit(&[vec![0.1]], &[1.0], &settings, &mut Rng::new(0)).unwrap_err();
    assert!(err.to_string().contains("at least 2"), "{err}");
    let err = Gp::fit(
        &[vec![0.1], vec![0.2, 0.3]],
        &[1.0, 2.0],
        &settings,
        &mut Rng::new(0),
    )
    .unwrap_err();
    assert!(err.to_string().contains("coordinates"), "{err}");
    let err = Gp::fit(
        &[vec![0.1], vec![0.2]],
        &[1.0, f64::NAN],
        &settings,
        &mut Rng::new(0),
    )
    .unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
}

#[test]
fn the_covariance_against_a_reference_is_the_posterior_covariance() {
    // At the reference itself it is the posterior variance; between two far points of
    // a short-length-scale model it vanishes; and it is symmetric.
    let mut rng = Rng::new(5);
    let x = uniform_points(&mut rng, 20, 2);
    let y: Vec<f64> = x.iter().map(|p| (5.0 * p[0]).sin() + p[1]).collect();
    let gp = Gp::with_hyper(
        &x,
        &y,
        KernelKind::Matern32,
        Hyper {
            theta: vec![0.2, 0.3],
            alpha: 0.95,
        },
    )
    .unwrap();
    let (a, b) = (vec![0.31, 0.72], vec![0.64, 0.18]);
    let ra = gp.reference(&a);
    let rb = gp.reference(&b);
    let (p, cov) = gp.predict_against(std::slice::from_ref(&a), &ra)[0];
    assert!(
        (cov - p.sd * p.sd).abs() < 1e-10 * (1.0 + cov.abs()),
        "{cov} vs {}",
        p.sd * p.sd
    );
    let ab = gp.predict_against(std::slice::from_ref(&b), &ra)[0].1;
    let ba = gp.predict_against(std::slice::from_ref(&a), &rb)[0].1;
    assert!((ab - ba).abs() < 1e-10 * (1.0 + ab.abs()), "{ab} vs {ba}");
    assert!(ab.abs() < p.sd * p.sd, "{ab}");
}

#[test]
fn noisy_ei_never_asks_again_at_the_incumbent() {
    use engram_bo::acquisition::{Acquisition, Criterion};
    let mut rng = Rng::new(8);
    let x = uniform_points(&mut rng, 15, 2);
    let y: Vec<f64> = x
        .iter()
        .map(|p| (p[0] - 0.4).powi(2) + (p[1] - 0.6).powi(2) + 0.05 * rng.normal())
        .collect();
    let gp = Gp::fit(&x, &y, &GpSettings::default(), &mut Rng::new(2)).unwrap();
    let means = gp.predict_many(&x);
    let best = (0..x.len())
        .min_by(|&a, &b| means[a].mean.total_cmp(&means[b].mean))
        .unwrap();
    let nei = Acquisition::new(&gp, Criterion::NoisyEi, &x);
    let ei = Acquisition::new(&gp, Criterion::Ei, &x);
    let near: Vec<f64> = x[best].iter().map(|v| (v + 0.03).min(1.0)).collect();
    let at = nei.rank_many(&[x[best].clone(), near.clone()]);
    assert!(
        at[0] < at[1] - 3.0,
        "incumbent {} vs nearby {}",
        at[0],
        at[1]
    );
    // EI over the best mean, blind to the incumbent's own uncertainty, does not see it.
    let plain = ei.rank_many(&[x[best].clone()])[0];
    assert!(plain > at[0] + 3.0, "EI {plain} vs noisy EI {}", at[0]);
}

/// Log posterior of `hyper` under `settings` (likelihood times the settings' prior).
fn log_posterior(x: &[Vec<f64>], y: &[f64], settings: &GpSettings, hyper: &Hyper) -> f64 {
    log_likelihood_with(x, y, settings, hyper).unwrap().0 + log_prior(settings.prior, hyper).0
}

#[test]
fn a_selected_kernel_is_the_fit_of_highest_posterior() {
    // Two data sets, a smooth function without noise and a kinked one (|x − ½|) with
    // noise: on each the selection must keep the best of the three fits.
    let mut rng = Rng::new(11);
    let x = uniform_points(&mut rng, 24, 2);
    let smooth: Vec<f64> = x.iter().map(|p| (2.0 * p[0]).sin() + p[1] * p[1]).collect();
    let kinked: Vec<f64> = x
        .iter()
        .map(|p| 3.0 * (p[0] - 0.5).abs() + 0.2 * rng.normal())
        .collect();
    let mut chosen = Vec::new();
    for y in [&smooth, &kinked] {
        let settings = GpSettings {
            kernel: KernelKind::Selected,
            ..GpSettings::default()
        };
        let fit_rng = Rng::new(5);
        let mut after_selection = fit_rng.clone();
        let selected = Gp::fit(&x, y, &settings, &mut after_selection).unwrap();
        let mut best = f64::NEG_INFINITY;
        for kernel in SELECTED_AMONG {
            let one = settings.with_kernel(kernel.into());
            let mut after_one = fit_rng.clone();
            let gp = Gp::fit(&x, y, &one, &mut after_one).unwrap();
            // The caller's stream moves on as after one fit (the kernels' fits run on
            // threads, each from its own copy of the stream).
            assert_eq!(
                after_one.clone().next_u64(),
                after_selection.clone().next_u64(),
                "{kernel:?}"
            );
            let posterior = log_posterior(&x, y, &one, gp.hyper());
            if kernel == selected.kernel() {
                // The same fit as the kernel alone, from the same random stream.
                assert_eq!(gp.hyper(), selected.hyper(), "{kernel:?}");
            }
            best = best.max(posterior);
        }
        let own = log_posterior(
            &x,
            y,
            &settings.with_kernel(selected.kernel().into()),
            selected.hyper(),
        );
        assert!(
            own >= best - 1e-9,
            "selected {own} below the best fit's {best}"
        );
        chosen.push(selected.kernel());
    }
    // A smooth noiseless function is no Matérn 3/2's: selection must be able to move.
    assert_ne!(chosen[0], Kernel::Matern32, "chosen: {chosen:?}");
}

#[test]
fn conditioning_needs_a_chosen_kernel() {
    let x = vec![vec![0.1], vec![0.5], vec![0.9]];
    let y = [1.0, 0.0, 2.0];
    let hyper = Hyper {
        theta: vec![0.3],
        alpha: 0.9,
    };
    let err = Gp::with_hyper(&x, &y, KernelKind::Selected, hyper.clone()).unwrap_err();
    assert!(matches!(err, GpError::KernelNotChosen), "{err}");
    let settings = GpSettings {
        kernel: KernelKind::Selected,
        ..GpSettings::default()
    };
    let err = Gp::refine(&x, &y, &settings, &hyper, 5).unwrap_err();
    assert!(matches!(err, GpError::KernelNotChosen), "{err}");
    assert!(log_likelihood_with(&x, &y, &settings, &hyper).is_none());
}

#[test]
fn a_known_noise_centres_the_fitted_noise_share() {
    // Noise sd 0.3 on a smooth function of 3 variables, 30 points: told the noise
    // variance, the fit's noise share sits near the share it implies.
    let mut rng = Rng::new(21);
    let x = uniform_points(&mut rng, 30, 3);
    let y: Vec<f64> = x
        .iter()
        .map(|p| (3.0 * p[0]).sin() + p[1] * p[2] + 0.3 * rng.normal())
        .collect();
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let var = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (y.len() - 1) as f64;
    let implied = 0.09 / var;
    let told = GpSettings {
        noise_variance: Some(0.09),
        ..GpSettings::default()
    };
    let gp = Gp::fit(&x, &y, &told, &mut Rng::new(4)).unwrap();
    let share = 1.0 - gp.hyper().alpha;
    assert!(
        (share / implied).ln().abs() < 0.5,
        "share {share} vs implied {implied}"
    );
    // A non-finite or non-positive variance is no knowledge: the default prior's fit.
    let default = Gp::fit(&x, &y, &GpSettings::default(), &mut Rng::new(4)).unwrap();
    // Untold, the same data leave the share near the prior's mode, e⁻⁵: at 30 points
    // the likelihood barely tells noise from signal, so the prior decides (what the
    // known noise is for).
    let untold = 1.0 - default.hyper().alpha;
    assert!(untold < implied / 4.0, "untold share {untold}");
    for unknown in [0.0, -1.0, f64::NAN] {
        let settings = GpSettings {
            noise_variance: Some(unknown),
            ..GpSettings::default()
        };
        let gp = Gp::fit(&x, &y, &settings, &mut Rng::new(4)).unwrap();
        assert_eq!(gp.hyper(), default.hyper(), "{unknown}");
    }
}
