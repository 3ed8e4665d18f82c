//! The one seeded random number generator of the project: the sensitivity study's cases and
//! noise ([`crate::study`]), the quality harness's cases, the unit tests' random configurations
//! and the FMU fuzzer (tests/fmu_abi/fuzz.rs) all draw from it. No extra crate, and every run
//! with a seed draws the same numbers on every platform.
//!
//! # The definition, exactly (written once, here: Python takes the study's cases from
//! `study-case --geometry` and their noise from `study-case --noise`, never from a copy)
//! * **SplitMix64**: state s; `next_u64()`: s ← s + 0x9E3779B97F4A7C15 (mod 2⁶⁴); z ← s;
//!   z ← (z ⊕ (z ≫ 30)) · 0xBF58476D1CE4E5B9; z ← (z ⊕ (z ≫ 27)) · 0x94D049BB133111EB;
//!   return z ⊕ (z ≫ 31). A stream (seed, k) starts from s = seed ⊕ (k · 0xD1B54A32D192ED03)
//!   and discards one output.
//! * **Uniform** in [0, 1): `(next_u64() ≫ 11) / 2⁵³` (exact in f64); in [lo, hi):
//!   lo + (hi − lo) u.
//! * **Normal** (Box–Muller, both outputs used, the cosine first): u₁ = 1 − uniform (in (0, 1]),
//!   u₂ = uniform, r = √(−2 ln u₁), z₀ = r cos(2π u₂), z₁ = r sin(2π u₂), with the C library's
//!   `log`, `sqrt`, `cos`, `sin` (what Rust's f64 methods and Python's `math` call).
//!
//! The integer and choice helpers ([`Rng::below`], [`Rng::pick`], [`Rng::chance`]) are for the
//! tests and the fuzzer; the study does not use them.

use std::f64::consts::PI;

/// SplitMix64 (see the module's documentation for the exact definition).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// The stream (seed, stream).
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Rng(seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03));
        r.next_u64();
        r
    }

    /// The generator in the raw state `s`, without the stream's mixing and discard (for checking
    /// the definition against published SplitMix64 outputs, and the stream of eka_chain's
    /// random targets, whose seed S is this raw state).
    pub fn from_state(s: u64) -> Self {
        Rng(s)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// `n` draws of [`Rng::uniform`].
    pub fn uniform_vec(&mut self, n: usize, lo: f64, hi: f64) -> Vec<f64> {
        (0..n).map(|_| self.uniform(lo, hi)).collect()
    }

    /// An integer in 0..n (`next_u64() mod n`: the bias, below n / 2⁶⁴, does not matter for
    /// tests). Panics for n = 0.
    pub fn below(&mut self, n: usize) -> usize {
        assert!(n > 0, "Rng::below(0)");
        (self.next_u64() % n as u64) as usize
    }

    /// One of `xs`, each equally likely. Panics for an empty slice.
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())]
    }

    /// True with probability `p` (uniform < p).
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// Two independent standard normals (Box–Muller, the cosine first).
    pub fn normal_pair(&mut self) -> (f64, f64) {
        let u1 = 1.0 - self.unit();
        let u2 = self.unit();
        let r = (-2.0 * u1.ln()).sqrt();
        let a = 2.0 * PI * u2;
        (r * a.cos(), r * a.sin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_splitmix64_and_normals_are_standard() {
        // The first outputs of SplitMix64 from state 0 (the reference implementation's).
        let mut r = Rng::from_state(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let mut r = Rng::new(5, 9);
        let z: Vec<f64> = (0..20_000)
            .flat_map(|_| {
                let (a, b) = r.normal_pair();
                [a, b]
            })
            .collect();
        let mean = z.iter().sum::<f64>() / z.len() as f64;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / z.len() as f64;
        assert!(
            mean.abs() < 0.02 && (var - 1.0).abs() < 0.03,
            "{mean} {var}"
        );
    }

    #[test]
    fn a_stream_mixes_its_index_and_discards_one_output() {
        let mut raw = Rng::from_state(7 ^ 3u64.wrapping_mul(0xD1B5_4A32_D192_ED03));
        raw.next_u64();
        let mut s = Rng::new(7, 3);
        for _ in 0..4 {
            assert_eq!(s.next_u64(), raw.next_u64());
        }
        assert_ne!(Rng::new(7, 3).next_u64(), Rng::new(7, 4).next_u64());
    }

    #[test]
    fn choices_cover_their_range_and_only_it() {
        let mut r = Rng::new(1, 0);
        let mut seen = [0usize; 5];
        for _ in 0..5000 {
            seen[r.below(5)] += 1;
        }
        assert!(seen.iter().all(|c| (900..1100).contains(c)), "{seen:?}");
        let hits = (0..10_000).filter(|_| r.chance(0.3)).count();
        assert!((2800..3200).contains(&hits), "{hits}");
        assert!((0..100).all(|_| !r.chance(0.0)));
        assert!((0..100).all(|_| r.chance(1.0)));
        let x = r.pick(&[2.0, 4.0]);
        assert!(x == 2.0 || x == 4.0);
        let u = r.uniform_vec(1000, -2.0, 3.0);
        assert!(u.iter().all(|x| (-2.0..3.0).contains(x)));
    }
}
