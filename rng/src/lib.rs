//! The one source of seeded numbers in surfcast: SplitMix64 (Steele, Lea and Flood, 2014), a
//! 64-bit state advanced by a constant and mixed on the way out. Every seed, 0 included, gives a
//! full-period sequence of well-mixed words; nothing here is for secrets.
//!
//! The sequence a seed gives is part of what other crates promise: a synthetic capture, a seeded
//! random session and the benchmarks' figures are reproducible from their seeds, so the
//! constants below never change.

#![no_std]

/// A seeded generator.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub const fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// The next 32 random bits (the high half of a word).
    pub fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }

    /// Uniform in `0..n` (n > 0; the bias of a modulo is below 2^-32 for n under 2^32).
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "Rng::below(0)");
        self.next_u64() % n
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [a, b), 24 bits.
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32)
    }

    /// Fills `out` with random bytes.
    pub fn fill(&mut self, out: &mut [u8]) {
        for chunk in out.chunks_mut(8) {
            let word = self.next_u64().to_le_bytes();
            chunk.copy_from_slice(&word[..chunk.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sequence_of_a_seed_is_splitmix64s() {
        // SplitMix64's published outputs for seed 0 (the first three words).
        let mut r = Rng::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    }

    #[test]
    fn values_stay_in_their_ranges_and_cover_them() {
        let mut r = Rng::new(7);
        let (mut lo, mut hi) = (f64::MAX, f64::MIN);
        let mut seen = [false; 10];
        for _ in 0..10_000 {
            let u = r.unit();
            assert!((0.0..1.0).contains(&u));
            lo = lo.min(u);
            hi = hi.max(u);
            let x = r.range(2.0, 3.0);
            assert!((2.0..3.0).contains(&x), "{x}");
            seen[r.below(10) as usize] = true;
        }
        assert!(lo < 0.01 && hi > 0.99, "{lo} {hi}");
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn fill_uses_every_byte_of_each_word_and_a_partial_last_one() {
        let mut a = [0u8; 11];
        Rng::new(3).fill(&mut a);
        let mut r = Rng::new(3);
        let (w0, w1) = (r.next_u64().to_le_bytes(), r.next_u64().to_le_bytes());
        assert_eq!(&a[..8], &w0);
        assert_eq!(&a[8..], &w1[..3]);
    }
}
