//! The Monte Carlo samples' random streams, four at a time.
//!
//! Sample `i` of seed `s` draws from its own ChaCha12 stream: the key of
//! `ChaCha12Rng::seed_from_u64(s)`, stream `i`, from word 0 (see
//! [`crate::monte_carlo`]). A Gaussian sample needs two normals, nearly
//! always two 64-bit words, but `ChaCha12Rng` computes four 64-byte blocks
//! (32 words of 64 bits) when it is first asked. Here the first block of four
//! streams is computed at once, one stream per lane of a 4 x 32-bit vector,
//! and a sample reads its 16 words from it; a request the block cannot
//! serve (a ziggurat rejection chain past 8 64-bit words, about one in a
//! million, or any `fill_bytes`) goes on from the same word of a real
//! `ChaCha12Rng`. The words are the same, bit for bit,
//! as `ChaCha12Rng` gives for the stream (a test checks it against
//! `rand_chacha`).

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha12Rng;
use wide::u32x4;

/// Words of one ChaCha block.
const BLOCK_WORDS: usize = 16;

/// ChaCha12: six double rounds.
const DOUBLE_ROUNDS: usize = 6;

/// Sample `i` of `seed`: its own ChaCha stream, so that samples can be drawn in
/// any split and in any order.
pub(crate) fn sample_rng(seed: u64, i: u64) -> ChaCha12Rng {
    let mut rng = ChaCha12Rng::seed_from_u64(seed);
    rng.set_stream(i);
    rng
}

/// The key of `ChaCha12Rng::seed_from_u64(seed)`, as eight little-endian words.
pub(crate) fn key_words(seed: u64) -> [u32; 8] {
    let bytes = ChaCha12Rng::seed_from_u64(seed).get_seed();
    let mut key = [0u32; 8];
    for (word, chunk) in key.iter_mut().zip(bytes.chunks_exact(4)) {
        *word = u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
    }
    key
}

#[inline(always)]
fn rotl(x: u32x4, n: u32) -> u32x4 {
    (x << n) | (x >> (32 - n))
}

#[inline(always)]
fn quarter_round(x: &mut [u32x4; BLOCK_WORDS], a: usize, b: usize, c: usize, d: usize) {
    x[a] += x[b];
    x[d] = rotl(x[d] ^ x[a], 16);
    x[c] += x[d];
    x[b] = rotl(x[b] ^ x[c], 12);
    x[a] += x[b];
    x[d] = rotl(x[d] ^ x[a], 8);
    x[c] += x[d];
    x[b] = rotl(x[b] ^ x[c], 7);
}

/// Block 0 (counter 0) of ChaCha12 with `key` for four streams, one per lane.
pub(crate) fn first_blocks(key: &[u32; 8], streams: [u64; 4]) -> [[u32; BLOCK_WORDS]; 4] {
    blocks_at(key, streams, 0)
}

/// Blocks 0 and 1 of four streams, each stream's 32 words in order: a
/// re-solved sample draws a normal per bearing and two per transmitter,
/// nine to twelve 64-bit words (18 to 24 of these 32-bit words) with three
/// or four transmitters.
pub(crate) fn first_two_blocks(key: &[u32; 8], streams: [u64; 4]) -> [[u32; 2 * BLOCK_WORDS]; 4] {
    let (b0, b1) = (blocks_at(key, streams, 0), blocks_at(key, streams, 1));
    let mut out = [[0u32; 2 * BLOCK_WORDS]; 4];
    for ((o, first), second) in out.iter_mut().zip(&b0).zip(&b1) {
        let (lo, hi) = o.split_at_mut(BLOCK_WORDS);
        lo.copy_from_slice(first);
        hi.copy_from_slice(second);
    }
    out
}

/// Block `counter` of ChaCha12 with `key` for four streams, one per lane.
fn blocks_at(key: &[u32; 8], streams: [u64; 4], counter: u64) -> [[u32; BLOCK_WORDS]; 4] {
    let splat = u32x4::splat;
    let lane = |f: fn(u64) -> u32| u32x4::new(streams.map(f));
    let input: [u32x4; BLOCK_WORDS] = [
        // "expand 32-byte k"
        splat(0x6170_7865),
        splat(0x3320_646e),
        splat(0x7962_2d32),
        splat(0x6b20_6574),
        splat(key[0]),
        splat(key[1]),
        splat(key[2]),
        splat(key[3]),
        splat(key[4]),
        splat(key[5]),
        splat(key[6]),
        splat(key[7]),
        // The 64-bit block counter, then the 64-bit stream.
        splat(counter as u32),
        splat((counter >> 32) as u32),
        lane(|s| s as u32),
        lane(|s| (s >> 32) as u32),
    ];
    let mut x = input;
    for _ in 0..DOUBLE_ROUNDS {
        quarter_round(&mut x, 0, 4, 8, 12);
        quarter_round(&mut x, 1, 5, 9, 13);
        quarter_round(&mut x, 2, 6, 10, 14);
        quarter_round(&mut x, 3, 7, 11, 15);
        quarter_round(&mut x, 0, 5, 10, 15);
        quarter_round(&mut x, 1, 6, 11, 12);
        quarter_round(&mut x, 2, 7, 8, 13);
        quarter_round(&mut x, 3, 4, 9, 14);
    }
    let mut out = [[0u32; BLOCK_WORDS]; 4];
    for (k, (xk, ik)) in x.iter().zip(&input).enumerate() {
        for (block, word) in out.iter_mut().zip((*xk + *ik).to_array()) {
            block[k] = word;
        }
    }
    out
}

/// One sample's stream: its first block or blocks, then (rarely) a
/// `ChaCha12Rng` from where they end.
pub(crate) struct SampleStream<'a> {
    block: &'a [u32],
    pos: usize,
    seed: u64,
    stream: u64,
    rest: Option<ChaCha12Rng>,
}

impl<'a> SampleStream<'a> {
    /// Stream `stream` of `seed`, whose first block is `block`.
    pub(crate) fn new(block: &'a [u32; BLOCK_WORDS], seed: u64, stream: u64) -> Self {
        Self::from_words(block, seed, stream)
    }

    /// Stream `stream` of `seed`, whose first words are `block` (whole
    /// blocks from block 0: [`first_blocks`] or [`first_two_blocks`]).
    pub(crate) fn from_words(block: &'a [u32], seed: u64, stream: u64) -> Self {
        Self {
            block,
            pos: 0,
            seed,
            stream,
            rest: None,
        }
    }

    /// The generator for words from `pos` on, made the first time it is needed.
    fn rest(&mut self) -> &mut ChaCha12Rng {
        let (seed, stream, pos) = (self.seed, self.stream, self.pos);
        self.rest.get_or_insert_with(|| {
            let mut rng = sample_rng(seed, stream);
            rng.set_word_pos(pos as u128);
            rng
        })
    }
}

impl RngCore for SampleStream<'_> {
    fn next_u32(&mut self) -> u32 {
        if self.rest.is_none() {
            if let Some(&w) = self.block.get(self.pos) {
                self.pos += 1;
                return w;
            }
        }
        self.rest().next_u32()
    }

    fn next_u64(&mut self) -> u64 {
        // As rand_core's block generator: the low word first.
        if self.rest.is_none() {
            if let (Some(&lo), Some(&hi)) = (self.block.get(self.pos), self.block.get(self.pos + 1))
            {
                self.pos += 2;
                return (u64::from(hi) << 32) | u64::from(lo);
            }
        }
        self.rest().next_u64()
    }

    fn fill_bytes(&mut self, dst: &mut [u8]) {
        if !dst.is_empty() {
            self.rest().fill_bytes(dst)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    // Named, as proptest's prelude exports an `RngCore` of its own.
    use rand::RngCore;

    proptest! {
        /// Every word, however it is asked for, is the word `ChaCha12Rng` gives
        /// for the same seed and stream, also past the first block.
        #[test]
        fn the_streams_are_chacha12_rng_bit_for_bit(
            seed in any::<u64>(),
            first in any::<u64>(),
            calls in proptest::collection::vec(0u8..3, 1..60),
        ) {
            let key = key_words(seed);
            let streams = [first, first.wrapping_add(1), first.wrapping_add(2), u64::MAX - first];
            let blocks = first_blocks(&key, streams);
            let two = first_two_blocks(&key, streams);
            let words = blocks.iter().map(|b| &b[..]).chain(two.iter().map(|b| &b[..]));
            for (block, &stream) in words.zip(streams.iter().cycle()) {
                let mut ours = SampleStream::from_words(block, seed, stream);
                let mut theirs = ChaCha12Rng::seed_from_u64(seed);
                theirs.set_stream(stream);
                for &call in &calls {
                    match call {
                        0 => prop_assert_eq!(ours.next_u32(), theirs.next_u32()),
                        1 => prop_assert_eq!(ours.next_u64(), theirs.next_u64()),
                        _ => {
                            let (mut a, mut b) = ([0u8; 7], [0u8; 7]);
                            ours.fill_bytes(&mut a);
                            theirs.fill_bytes(&mut b);
                            prop_assert_eq!(a, b);
                        }
                    }
                }
            }
        }
    }
}
