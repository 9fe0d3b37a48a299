//! A binary adaptive range coder (carry-propagating, 32-bit range, 11-bit probabilities), the
//! entropy coder of geometry chunks. The decoder never reads outside its slice: reading past the
//! end yields zero bytes and marks the stream as overrun, which `finish` reports as truncation.

use crate::error::DecodeError;

const PROB_BITS: u32 = 11;
const PROB_ONE: u16 = 1 << PROB_BITS;
const ADAPT_SHIFT: u32 = 5;
const TOP: u32 = 1 << 24;

/// The probability, out of 2048, that the next bit is zero. Starts at one half.
#[derive(Debug, Clone, Copy)]
pub struct Prob(u16);

impl Default for Prob {
    fn default() -> Self {
        Prob(PROB_ONE / 2)
    }
}

impl Prob {
    #[inline]
    fn update(&mut self, bit: bool) {
        if bit {
            self.0 -= self.0 >> ADAPT_SHIFT;
        } else {
            self.0 += (PROB_ONE - self.0) >> ADAPT_SHIFT;
        }
    }
}

#[derive(Debug)]
pub struct Encoder {
    low: u64,
    range: u32,
    cache: u8,
    cache_size: u64,
    out: Vec<u8>,
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Encoder {
    pub fn new() -> Self {
        Self { low: 0, range: u32::MAX, cache: 0, cache_size: 1, out: Vec::new() }
    }

    fn shift_low(&mut self) {
        if (self.low as u32) < 0xFF00_0000 || (self.low >> 32) != 0 {
            let carry = (self.low >> 32) as u8;
            let mut byte = self.cache;
            loop {
                self.out.push(byte.wrapping_add(carry));
                byte = 0xFF;
                self.cache_size -= 1;
                if self.cache_size == 0 {
                    break;
                }
            }
            self.cache = ((self.low >> 24) & 0xFF) as u8;
        }
        self.cache_size += 1;
        self.low = (self.low & 0x00FF_FFFF) << 8;
    }

    #[inline]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.shift_low();
        }
    }

    #[inline]
    pub fn bit(&mut self, prob: &mut Prob, bit: bool) {
        let bound = (self.range >> PROB_BITS) * u32::from(prob.0);
        if bit {
            self.low += u64::from(bound);
            self.range -= bound;
        } else {
            self.range = bound;
        }
        prob.update(bit);
        self.normalize();
    }

    /// `count` (at most 32) raw bits of `value`, most significant first, each at probability 1/2.
    pub fn direct(&mut self, value: u32, count: u32) {
        for i in (0..count).rev() {
            self.range >>= 1;
            if (value >> i) & 1 == 1 {
                self.low += u64::from(self.range);
            }
            self.normalize();
        }
    }

    pub fn finish(mut self) -> Vec<u8> {
        for _ in 0..5 {
            self.shift_low();
        }
        self.out
    }
}

#[derive(Debug)]
pub struct Decoder<'a> {
    data: &'a [u8],
    pos: usize,
    code: u32,
    range: u32,
    overrun: bool,
    /// Offset of `data` in the enclosing structure, for error messages.
    base: usize,
}

impl<'a> Decoder<'a> {
    pub fn new(data: &'a [u8], base: usize) -> Result<Self, DecodeError> {
        if data.len() < 5 {
            return Err(DecodeError::Truncated { offset: base + data.len(), needed: 5 - data.len(), what: "range coder start" });
        }
        if data[0] != 0 {
            return Err(DecodeError::Invalid { what: "range coder first byte", offset: base });
        }
        let code = u32::from_be_bytes([data[1], data[2], data[3], data[4]]);
        Ok(Self { data, pos: 5, code, range: u32::MAX, overrun: false, base })
    }

    #[inline]
    fn next_byte(&mut self) -> u8 {
        match self.data.get(self.pos) {
            Some(&b) => {
                self.pos += 1;
                b
            }
            None => {
                self.overrun = true;
                0
            }
        }
    }

    #[inline]
    fn normalize(&mut self) {
        while self.range < TOP {
            self.range <<= 8;
            self.code = (self.code << 8) | u32::from(self.next_byte());
        }
    }

    #[inline]
    pub fn bit(&mut self, prob: &mut Prob) -> bool {
        let bound = (self.range >> PROB_BITS) * u32::from(prob.0);
        let bit = if self.code < bound {
            self.range = bound;
            false
        } else {
            self.code -= bound;
            self.range -= bound;
            true
        };
        prob.update(bit);
        self.normalize();
        bit
    }

    pub fn direct(&mut self, count: u32) -> u32 {
        let mut value = 0u32;
        for _ in 0..count {
            self.range >>= 1;
            let bit = if self.code >= self.range {
                self.code -= self.range;
                1
            } else {
                0
            };
            value = (value << 1) | bit;
            self.normalize();
        }
        value
    }

    /// Byte offset of the next unread byte in the enclosing structure.
    pub fn position(&self) -> usize {
        self.base + self.pos
    }

    /// True once the decoder has asked for bytes past the end of its slice.
    pub fn overrun(&self) -> bool {
        self.overrun
    }

    /// Fails unless the stream ended exactly at the end of the slice.
    pub fn finish(&self, what: &'static str) -> Result<(), DecodeError> {
        if self.overrun {
            return Err(DecodeError::Truncated { offset: self.base + self.data.len(), needed: 1, what });
        }
        if self.pos != self.data.len() {
            return Err(DecodeError::TrailingBytes { offset: self.base + self.pos, count: self.data.len() - self.pos, what });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_and_direct_values_round_trip() {
        let mut rng = surfcast_rng::Rng::new(12345);
        let mut rnd = move || rng.next_u32();
        let items: Vec<(bool, u32)> = (0..20000).map(|_| (rnd() % 7 == 0, rnd())).collect();
        let mut enc = Encoder::new();
        let mut probs = [Prob::default(); 4];
        for (i, &(b, v)) in items.iter().enumerate() {
            enc.bit(&mut probs[i % 4], b);
            enc.direct(v, 32);
        }
        let bytes = enc.finish();
        let mut dec = Decoder::new(&bytes, 0).unwrap();
        let mut probs = [Prob::default(); 4];
        for (i, &(b, v)) in items.iter().enumerate() {
            assert_eq!(dec.bit(&mut probs[i % 4]), b);
            assert_eq!(dec.direct(32), v);
        }
        dec.finish("test").unwrap();
    }

    #[test]
    fn skewed_bits_compress() {
        let mut enc = Encoder::new();
        let mut p = Prob::default();
        for i in 0..80000 {
            enc.bit(&mut p, i % 100 == 0);
        }
        let bytes = enc.finish();
        // 80000 bits at p=0.01 carry about 0.08 bits each: far under 10000 bytes.
        assert!(bytes.len() < 1500, "{} bytes", bytes.len());
    }

    #[test]
    fn decoder_reports_overrun_on_truncation() {
        let mut enc = Encoder::new();
        enc.direct(0xdead_beef, 32);
        enc.direct(0x1234_5678, 32);
        let bytes = enc.finish();
        let mut dec = Decoder::new(&bytes[..bytes.len() - 2], 0).unwrap();
        dec.direct(32);
        dec.direct(32);
        assert!(dec.finish("t").is_err());
    }
}
