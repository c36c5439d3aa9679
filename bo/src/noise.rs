//! The noise an evaluator reports. A score that is a success rate over counted attempts
//! (a grasp score: successes out of 15 grasps) has a sampling variance known from the
//! counts; the likelihood alone cannot tell noise from short length-scales at a few
//! dozen points (its fits sit at the noise prior's mode, docs/optimiser.md), so a model
//! does better to be told.

/// The attempts behind one score and the successes among them; zero attempts when the
/// black box does not count them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Attempts made.
    pub attempts: u32,
    /// Successes among them.
    pub successes: u32,
}

/// The units a success rate is scored in: a fraction or a percentage, either sign (a
/// negated rate is minimised).
const UNITS: [f64; 4] = [1.0, -1.0, 100.0, -100.0];

/// The mean sampling variance of binomial scores `values`, in their own units, from the
/// `counts` behind each: every value must be the success rate as a fraction or a
/// percentage, of either sign, to within half a count (a rounded percentage still is
/// one). `None` — the noise is not known — unless every value has attempts, some value
/// has successes, and every value is that rate.
///
/// A rate p̂ = (s + ½)/(a + 1) (a rate of 0 or 1 still has a variance) gives the
/// variance unit² · p̂(1 − p̂)/a.
pub fn binomial_variance(values: &[f64], counts: &[Counts]) -> Option<f64> {
    debug_assert_eq!(values.len(), counts.len(), "a count per value");
    if values.is_empty()
        || values.len() != counts.len()
        || counts
            .iter()
            .any(|c| c.attempts == 0 || c.successes > c.attempts)
    {
        return None;
    }
    if counts.iter().all(|c| c.successes == 0) {
        return None;
    }
    let is_rate = |unit: f64| {
        values.iter().zip(counts).all(|(v, c)| {
            let (s, a) = (f64::from(c.successes), f64::from(c.attempts));
            (v / unit - s / a).abs() < 0.5 / a
        })
    };
    let unit = UNITS.into_iter().find(|u| is_rate(*u))?;
    let sum: f64 = counts
        .iter()
        .map(|c| {
            let a = f64::from(c.attempts);
            let p = (f64::from(c.successes) + 0.5) / (a + 1.0);
            p * (1.0 - p) / a
        })
        .sum();
    Some(unit * unit * sum / counts.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(pairs: &[(u32, u32)]) -> Vec<Counts> {
        pairs
            .iter()
            .map(|&(attempts, successes)| Counts {
                attempts,
                successes,
            })
            .collect()
    }

    #[test]
    fn a_percentage_and_a_negated_fraction_have_the_same_noise_up_to_their_units() {
        let c = counts(&[(15, 3), (15, 0), (15, 15), (10, 5)]);
        let percent: Vec<f64> = c
            .iter()
            .map(|c| 100.0 * f64::from(c.successes) / f64::from(c.attempts))
            .collect();
        let negated: Vec<f64> = percent.iter().map(|v| -v / 100.0).collect();
        let p = binomial_variance(&percent, &c).unwrap();
        let n = binomial_variance(&negated, &c).unwrap();
        assert!((p - 1e4 * n).abs() < 1e-9 * p, "{p} vs {n}");
        // By hand: p̂ = 3.5/16, 0.5/16, 15.5/16, 5.5/11.
        let by_hand = [
            (3.5, 16.0, 15.0),
            (0.5, 16.0, 15.0),
            (15.5, 16.0, 15.0),
            (5.5, 11.0, 10.0),
        ]
        .iter()
        .map(|(s, d, a)| (s / d) * (1.0 - s / d) / a)
        .sum::<f64>()
            / 4.0;
        assert!((n - by_hand).abs() < 1e-15, "{n} vs {by_hand}");
    }

    #[test]
    fn the_noise_is_unknown_unless_every_score_is_the_counted_rate() {
        let c = counts(&[(15, 3), (15, 6)]);
        assert!(binomial_variance(&[20.0, 40.0], &c).is_some());
        // A score that is not the rate, uncounted attempts, more successes than
        // attempts, no success at all, mismatched lengths: no known noise.
        assert_eq!(binomial_variance(&[20.0, 44.0], &c), None);
        assert_eq!(binomial_variance(&[2.0, 4.0], &c), None);
        // Rounded percentages (6.67 for 1 of 15) still are the rate.
        let rounded = counts(&[(15, 1), (15, 14)]);
        assert!(binomial_variance(&[6.67, 93.33], &rounded).is_some());
        assert_eq!(
            binomial_variance(&[20.0, 0.0], &counts(&[(15, 3), (0, 0)])),
            None
        );
        assert_eq!(
            binomial_variance(&[20.0, 40.0], &counts(&[(15, 3), (5, 6)])),
            None
        );
        assert_eq!(
            binomial_variance(&[0.0, 0.0], &counts(&[(15, 0), (15, 0)])),
            None
        );
        assert_eq!(binomial_variance(&[], &[]), None);
    }
}
