//! The seedable generator every random choice in Engram goes through (xoshiro256++
//! seeded by SplitMix64). One seed reproduces a whole BO run, a simulated heap, a training
//! set; [`Rng::derive`] gives independent streams of one seed (e.g. one per iteration).
//!
//! ```
//! use engram_rng::Rng;
//! let mut a = Rng::derive(42, 7);
//! let mut b = Rng::derive(42, 7);
//! assert_eq!(a.next_u64(), b.next_u64());
//! let u = a.uniform();
//! assert!((0.0..1.0).contains(&u));
//! ```
#![deny(missing_docs)]

/// What a family of random streams is for. Each purpose of a seed has its own family,
/// indexed (e.g. by iteration), so no two purposes ever draw from the same stream: a
/// trial's heap and the proposal that chose its parameters are independent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Purpose {
    /// A run's initial design (index 0).
    Design,
    /// The proposal of one iteration (index = iteration).
    Proposal,
    /// The model fitted for the recommendation (index 0).
    FinalModel,
    /// The robot's side of one trial: heap and camera (index = iteration).
    Heap,
    /// Random parameter sets of a negative control arm (index 0).
    RandomControl,
    /// The full hyper-parameter fit at an anchor of the model schedule (index = its size).
    AnchorFit,
    /// The model of a transfer prior's source trials (index 0).
    SourcePrior,
}

impl Purpose {
    /// The family's stream number: ASCII tags, never reused.
    fn tag(self) -> u64 {
        match self {
            Purpose::Design => u64::from_be_bytes(*b"p:design"),
            Purpose::Proposal => u64::from_be_bytes(*b"p:propos"),
            Purpose::FinalModel => u64::from_be_bytes(*b"p:finalm"),
            Purpose::Heap => u64::from_be_bytes(*b"p:heaps_"),
            Purpose::RandomControl => u64::from_be_bytes(*b"p:random"),
            Purpose::AnchorFit => u64::from_be_bytes(*b"p:anchor"),
            Purpose::SourcePrior => u64::from_be_bytes(*b"p:source"),
        }
    }
}

/// xoshiro256++ seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        let mut st = seed;
        Rng {
            s: [
                splitmix(&mut st),
                splitmix(&mut st),
                splitmix(&mut st),
                splitmix(&mut st),
            ],
        }
    }

    /// An independent generator for one purpose (`stream`) of one seed.
    pub fn derive(seed: u64, stream: u64) -> Rng {
        let mut st = seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        Rng::new(splitmix(&mut st))
    }

    /// The generator of stream `index` of `purpose`'s family of `seed`.
    pub fn stream(seed: u64, purpose: Purpose, index: u64) -> Rng {
        Rng::derive(Rng::derive(seed, purpose.tag()).next_u64(), index)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[0]
            .wrapping_add(self.s[3])
            .rotate_left(23)
            .wrapping_add(self.s[0]);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// A uniformly random permutation of 0..n.
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            p.swap(i, self.below(i + 1));
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn purposes_never_share_a_stream() {
        let purposes = [
            Purpose::Design,
            Purpose::Proposal,
            Purpose::FinalModel,
            Purpose::Heap,
            Purpose::RandomControl,
        ];
        let mut firsts = std::collections::HashSet::new();
        for seed in [0, 1, 42] {
            for p in purposes {
                for index in 0..100 {
                    assert!(firsts.insert(Rng::stream(seed, p, index).next_u64()));
                }
            }
            for index in 0..100 {
                assert!(firsts.insert(Rng::derive(seed, index).next_u64()));
            }
        }
    }
}
