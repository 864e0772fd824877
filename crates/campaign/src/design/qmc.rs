//! Quasi-random and stratified designs on the unit cube: Sobol' points
//! (Gray-code order, Joe & Kuo's `new-joe-kuo-6.21201` direction numbers)
//! and the keyed Feistel permutation behind Latin hypercube strata.
//!
//! Written here rather than taken from a crate: the campaign's draws must
//! stay bit-identical across releases (a journal written by one version is
//! resumed by the next), so the direction numbers and the permutation are
//! fixed in the source, with no dependency that could change them.

/// Dimensions with Sobol' direction numbers here.
pub const SOBOL_MAX_DIMS: usize = 21;

/// (s, a, m_1..m_s) for dimensions 2..=21 of Joe & Kuo's new-joe-kuo-6.21201.
const JOE_KUO: [(u32, u32, &[u32]); 20] = [
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
    (6, 19, &[1, 1, 1, 15, 7, 5]),
    (6, 22, &[1, 3, 1, 15, 13, 25]),
    (6, 25, &[1, 1, 5, 5, 19, 61]),
    (7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (7, 4, &[1, 3, 7, 13, 13, 15, 69]),
];

/// Direction numbers V[b] (b = 0..32, left-aligned in 32 bits) of dimension `d` (0-based).
pub fn sobol_directions(d: usize) -> [u32; 32] {
    let mut v = [0u32; 32];
    if d == 0 {
        for (b, x) in v.iter_mut().enumerate() {
            *x = 1 << (31 - b);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[d - 1];
    let s = s as usize;
    for b in 0..32 {
        if b < s {
            v[b] = m[b] << (31 - b);
        } else {
            let mut x = v[b - s] ^ (v[b - s] >> s);
            for k in 1..s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[b - k];
                }
            }
            v[b] = x;
        }
    }
    v
}

/// Sobol' point `j` in one dimension, as a 32-bit fraction.
pub fn sobol_point(dirs: &[u32; 32], j: u64) -> u32 {
    let g = j ^ (j >> 1);
    let mut x = 0u32;
    for (b, v) in dirs.iter().enumerate() {
        if (g >> b) & 1 == 1 {
            x ^= v;
        }
    }
    x
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A keyed pseudo-random permutation of `0..n` (balanced Feistel network on
/// the smallest even-bit power-of-two domain, with cycle walking).
#[derive(Debug, Clone)]
pub struct Permutation {
    n: u64,
    half_bits: u32,
    keys: [u64; 4],
}

impl Permutation {
    pub fn new(n: u64, seed: [u8; 32]) -> Self {
        let bits = 64 - n.saturating_sub(1).leading_zeros();
        let half_bits = bits.div_ceil(2).max(1);
        let k = |i: usize| u64::from_le_bytes(seed[8 * i..8 * i + 8].try_into().unwrap());
        Self { n, half_bits, keys: [k(0), k(1), k(2), k(3)] }
    }

    fn round(&self, x: u64) -> u64 {
        let mask = (1u64 << self.half_bits) - 1;
        let (mut l, mut r) = (x >> self.half_bits, x & mask);
        for k in self.keys {
            let f = splitmix64(r ^ k) & mask;
            (l, r) = (r, l ^ f);
        }
        (l << self.half_bits) | r
    }

    pub fn apply(&self, j: u64) -> u64 {
        let mut x = self.round(j);
        while x >= self.n {
            x = self.round(x);
        }
        x
    }
}
