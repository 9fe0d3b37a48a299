//! The residual code both chunk versions share: a residual's zigzag bit length in unary, each
//! position with an adaptive probability, the bit below the leading one adaptive, the second
//! below it adaptive too where the version says so, the rest direct (SPEC.md section 4).

use crate::rangecoder::{self, Prob};

const MAX_BUCKET: usize = 32;

/// The adaptive models of one context.
#[derive(Clone)]
pub(super) struct Model {
    length: [Prob; MAX_BUCKET + 1],
    top: [Prob; MAX_BUCKET + 1],
    /// The second mantissa bit, by bit length and the top bit (version 2).
    second: [[Prob; 2]; MAX_BUCKET + 1],
}

impl Default for Model {
    fn default() -> Self {
        Self {
            length: [Prob::default(); MAX_BUCKET + 1],
            top: [Prob::default(); MAX_BUCKET + 1],
            second: [[Prob::default(); 2]; MAX_BUCKET + 1],
        }
    }
}

/// Zigzag bit length of a residual.
#[inline]
pub(super) fn bucket(r: i64) -> u8 {
    let z = ((r << 1) ^ (r >> 63)) as u64;
    (64 - z.leading_zeros()) as u8
}

/// Codes `r` (|r| < 2^31); `second`: the second mantissa bit is adaptive.
#[inline]
pub(super) fn write(out: &mut rangecoder::Encoder, model: &mut Model, r: i64, second: bool) {
    let z = ((r << 1) ^ (r >> 63)) as u64 as u32;
    let k = (32 - z.leading_zeros()) as usize;
    for i in 0..k {
        out.bit(&mut model.length[i], true);
    }
    if k < MAX_BUCKET {
        out.bit(&mut model.length[k], false);
    }
    if k >= 2 {
        let mantissa = z - (1 << (k - 1));
        let top = (mantissa >> (k - 2)) & 1;
        out.bit(&mut model.top[k], top == 1);
        if second && k >= 3 {
            out.bit(&mut model.second[k][top as usize], (mantissa >> (k - 3)) & 1 == 1);
            out.direct(mantissa, (k - 3) as u32);
        } else {
            out.direct(mantissa, (k - 2) as u32);
        }
    }
}

/// Reads what [`write`] coded.
#[inline]
pub(super) fn read(input: &mut rangecoder::Decoder<'_>, model: &mut Model, second: bool) -> i64 {
    let mut k = 0usize;
    while k < MAX_BUCKET && input.bit(&mut model.length[k]) {
        k += 1;
    }
    let z: u64 = match k {
        0 => 0,
        1 => 1,
        _ => {
            let top = u64::from(input.bit(&mut model.top[k]));
            let lead = (1u64 << (k - 1)) | (top << (k - 2));
            if second && k >= 3 {
                let next = u64::from(input.bit(&mut model.second[k][top as usize]));
                lead | (next << (k - 3)) | u64::from(input.direct((k - 3) as u32))
            } else {
                lead | u64::from(input.direct((k - 2) as u32))
            }
        }
    };
    ((z >> 1) as i64) ^ -((z & 1) as i64)
}
