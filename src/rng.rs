//! SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): a small, well-mixed, seedable generator, so
//! that everything random in lumpkit (k-means starts of `reduce`, Monte Carlo studies, the
//! operator variability of a digging cycle) is reproducible from its seed.
//!
//! ```
//! let mut r = lumpkit::rng::SplitMix64(7);
//! let u = r.uniform(); // in [0, 1)
//! assert!((0.0..1.0).contains(&u));
//! ```

/// The generator; its state is the seed to start from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) (53 bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [−1, 1).
    pub fn symmetric(&mut self) -> f64 {
        self.uniform() * 2.0 - 1.0
    }
}
