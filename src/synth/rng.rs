//! A small seeded generator (xoshiro256**, seeded through SplitMix64) so that synthetic clouds
//! are reproducible bit for bit across platforms and dependency upgrades: a seed names a cloud.

/// xoshiro256** (Blackman & Vigna 2018).
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// The generator for `seed`; distinct seeds give independent-looking streams.
    pub fn new(seed: u64) -> Rng {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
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

    /// Uniform in the open interval (0, 1).
    pub fn uniform_open(&mut self) -> f64 {
        loop {
            let x = self.uniform();
            if x > 0.0 {
                return x;
            }
        }
    }

    /// Standard normal (Box–Muller; one value per call, for simplicity of replay).
    pub fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform_open(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    /// Known answers, so that a seed names the same cloud forever: SplitMix64 from seed
    /// 1234567 (the vector in Vigna's reference `splitmix64.c`) fills the state, and
    /// xoshiro256** from the state {1, 2, 3, 4} gives the reference implementation's outputs.
    #[test]
    fn the_generators_give_the_reference_vectors() {
        let rng = Rng::new(1_234_567);
        assert_eq!(
            rng.s,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
            ]
        );
        let mut rng = Rng { s: [1, 2, 3, 4] };
        let out: Vec<u64> = (0..6).map(|_| rng.next_u64()).collect();
        assert_eq!(
            out,
            [
                11_520,
                0,
                1_509_978_240,
                1_215_971_899_390_074_240,
                1_216_172_134_540_287_360,
                607_988_272_756_665_600,
            ]
        );
    }

    /// The seed that the README's and the tests' clouds use, pinned: its first outputs, and
    /// the floats made from them (the 53-bit uniform and Box–Muller).
    #[test]
    fn seed_seven_is_pinned() {
        let mut rng = Rng::new(7);
        assert_eq!(
            [rng.next_u64(), rng.next_u64(), rng.next_u64()],
            [
                12_923_355_070_828_475_994,
                5_142_052_590_334_782_674,
                15_488_392_906_492_639_638
            ]
        );
        let mut rng = Rng::new(7);
        assert_eq!(
            rng.uniform(),
            (12_923_355_070_828_475_994u64 >> 11) as f64 / 2f64.powi(53)
        );
        let mut rng = Rng::new(7);
        let (a, b) = (
            (12_923_355_070_828_475_994u64 >> 11) as f64 / 2f64.powi(53),
            (5_142_052_590_334_782_674u64 >> 11) as f64 / 2f64.powi(53),
        );
        assert_eq!(
            rng.normal(),
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        );
    }
}
