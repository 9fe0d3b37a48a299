//! Errors of every decoder in this crate. Decoders never panic: each way a byte sequence can be
//! wrong is one variant here, with the byte offset where it was found.

use thiserror::Error;

/// Why a byte sequence was rejected.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    /// The first four bytes are not the structure's magic.
    #[error("bad magic: expected {expected:?}, found {found:?}")]
    BadMagic { expected: [u8; 4], found: [u8; 4] },
    /// The structure's version is one this build does not know.
    #[error("unsupported {what} version {found} (this build reads {supported})")]
    UnsupportedVersion { what: &'static str, found: u16, supported: &'static str },
    /// The input ends before the structure does.
    #[error("truncated at byte {offset}: {what} needs {needed} more bytes")]
    Truncated { offset: usize, needed: usize, what: &'static str },
    /// The structure ends before the input does.
    #[error("{count} trailing bytes after the end of the {what} at byte {offset}")]
    TrailingBytes { offset: usize, count: usize, what: &'static str },
    /// A count or size is larger than the caller's limit allows.
    #[error("{what} is {value}, over the limit of {limit}")]
    LimitExceeded { what: &'static str, value: u64, limit: u64 },
    /// A checksum does not match the bytes it covers.
    #[error("{what} checksum mismatch: expected {expected:#010x}, computed {computed:#010x}")]
    Checksum { what: &'static str, expected: u32, computed: u32 },
    /// A field holds a value the format does not allow.
    #[error("invalid {what} at byte {offset}")]
    Invalid { what: &'static str, offset: usize },
    /// The postcard body of a manifest does not parse.
    #[error("manifest body does not parse: {0}")]
    Body(String),
}

/// Why a structure could not be encoded (the encoder checks what the decoder would reject).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("{what} is {value}, over the format's limit of {limit}")]
    TooLarge { what: &'static str, value: u64, limit: u64 },
    #[error("invalid input: {0}")]
    Invalid(String),
}
