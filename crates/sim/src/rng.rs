//! The seeded generator of the simulator and the sweeps: SplitMix64 (Steele, Lea & Flood,
//! "Fast splittable pseudorandom number generators", OOPSLA 2014; Vigna's reference
//! `splitmix64.c`). Small, fast, well mixed, and the same stream on every platform, so a seed
//! names one noise sequence (the F/T sensor) or one random sample (a sweep) everywhere.
//!
//! The state advances by the golden-ratio increment `0x9e3779b97f4a7c15`; each output is the
//! new state through the finalizer `z ← (z ⊕ z≫30)·0xbf58476d1ce4e5b9`,
//! `z ← (z ⊕ z≫27)·0x94d049bb133111eb`, `z ⊕ z≫31` (all wrapping). Not for cryptography.

/// SplitMix64: a 64-bit state, one `u64` per call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator seeded with `seed` (every seed, 0 included, is a full-period stream).
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1): the top 53 bits of [`next_u64`](Self::next_u64) times 2⁻⁵³.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in (0, 1]: the top 53 bits plus one, over 2⁵³ (never 0, so its logarithm is
    /// finite, as Box–Muller needs).
    pub fn unit_nonzero(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::SplitMix64;

    /// The published reference stream of `splitmix64.c` for seed 1234567.
    #[test]
    fn matches_the_reference_stream() {
        let mut r = SplitMix64::new(1_234_567);
        let got: Vec<u64> = (0..5).map(|_| r.next_u64()).collect();
        assert_eq!(
            got,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
                16_408_922_859_458_223_821,
            ]
        );
    }

    #[test]
    fn units_stay_in_their_intervals() {
        let mut r = SplitMix64::new(0);
        for _ in 0..10_000 {
            let u = r.unit();
            assert!((0.0..1.0).contains(&u));
            let v = r.unit_nonzero();
            assert!(v > 0.0 && v <= 1.0);
        }
    }

    #[test]
    fn same_seed_same_stream() {
        let (mut a, mut b) = (SplitMix64::new(42), SplitMix64::new(42));
        assert!((0..100).all(|_| a.next_u64() == b.next_u64()));
    }
}
