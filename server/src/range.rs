//! The `Range` request header (RFC 9110, section 14.2) for the `bytes` unit: parsing, resolving
//! against a representation's length, coalescing, and the cap on ranges that keeps a client from
//! asking for the same bytes many times (the Apache range DoS, CVE-2011-3192).

/// Most ranges honoured in one request; more are answered with the whole file.
pub const MAX_RANGES: usize = 16;

/// What to send for a request's Range header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ranges {
    /// No (usable) Range header: the whole representation, 200. A malformed header is ignored,
    /// as section 14.2 allows; so is a request over the cap or for more bytes than the file.
    Full,
    /// Byte ranges `start..end` (end exclusive), sorted, coalesced: 206.
    Partial(Vec<std::ops::Range<u64>>),
    /// None of the ranges overlaps the representation: 416 with `Content-Range: bytes */len`
    /// (section 15.5.17).
    Unsatisfiable,
}

enum Spec {
    FromTo(u64, u64),
    From(u64),
    Suffix(u64),
}

fn parse_spec(s: &str) -> Option<Spec> {
    let (a, b) = s.trim().split_once('-')?;
    let num = |x: &str| -> Option<u64> { if !x.is_empty() && x.bytes().all(|c| c.is_ascii_digit()) { x.parse().ok() } else { None } };
    match (a.trim(), b.trim()) {
        ("", n) => Some(Spec::Suffix(num(n)?)),
        (a, "") => Some(Spec::From(num(a)?)),
        (a, b) => {
            let (a, b) = (num(a)?, num(b)?);
            (a <= b).then_some(Spec::FromTo(a, b))
        }
    }
}

/// Resolves a Range header value against a representation of `len` bytes (section 14.1.2).
pub fn resolve(header: &str, len: u64) -> Ranges {
    let Some((unit, set)) = header.split_once('=') else { return Ranges::Full };
    if !unit.trim().eq_ignore_ascii_case("bytes") {
        return Ranges::Full;
    }
    let mut specs = Vec::new();
    for part in set.split(',') {
        if part.trim().is_empty() {
            continue; // empty list elements are allowed (section 5.6.1)
        }
        match parse_spec(part) {
            Some(s) => specs.push(s),
            None => return Ranges::Full,
        }
    }
    if specs.is_empty() {
        return Ranges::Full;
    }
    if specs.len() > MAX_RANGES {
        return Ranges::Full;
    }
    let mut ranges: Vec<std::ops::Range<u64>> = specs
        .into_iter()
        .filter_map(|s| match s {
            Spec::FromTo(a, b) if a < len => Some(a..b.min(len - 1) + 1),
            Spec::From(a) if a < len => Some(a..len),
            Spec::Suffix(n) if n > 0 && len > 0 => Some(len - n.min(len)..len),
            _ => None,
        })
        .collect();
    if ranges.is_empty() {
        return Ranges::Unsatisfiable;
    }
    let asked: u64 = ranges.iter().map(|r| r.end - r.start).sum();
    if asked > len {
        return Ranges::Full;
    }
    ranges.sort_by_key(|r| r.start);
    let mut merged: Vec<std::ops::Range<u64>> = Vec::with_capacity(ranges.len());
    for r in ranges {
        match merged.last_mut() {
            Some(last) if r.start <= last.end => last.end = last.end.max(r.end),
            _ => merged.push(r),
        }
    }
    Ranges::Partial(merged)
}

#[cfg(test)]
// A Vec holding one range is what a single-range request resolves to.
#[allow(clippy::single_range_in_vec_init)]
mod tests {
    use super::*;

    #[test]
    fn single_suffix_open_and_clipped_ranges() {
        assert_eq!(resolve("bytes=0-99", 1000), Ranges::Partial(vec![0..100]));
        assert_eq!(resolve("bytes=-500", 1000), Ranges::Partial(vec![500..1000]));
        assert_eq!(resolve("bytes=9500-", 10000), Ranges::Partial(vec![9500..10000]));
        assert_eq!(resolve("bytes=900-5000", 1000), Ranges::Partial(vec![900..1000]));
        assert_eq!(resolve("bytes=-5000", 1000), Ranges::Partial(vec![0..1000]));
        assert_eq!(resolve("BYTES = 1-2", 10), Ranges::Partial(vec![1..3]));
    }

    #[test]
    fn overlapping_and_adjacent_ranges_coalesce() {
        assert_eq!(resolve("bytes=0-9,10-19,30-39,35-45", 100), Ranges::Partial(vec![0..20, 30..46]));
    }

    #[test]
    fn unsatisfiable_and_malformed() {
        assert_eq!(resolve("bytes=1000-", 1000), Ranges::Unsatisfiable);
        assert_eq!(resolve("bytes=-0", 1000), Ranges::Unsatisfiable);
        assert_eq!(resolve("bytes=5-1", 1000), Ranges::Full);
        assert_eq!(resolve("bytes=a-b", 1000), Ranges::Full);
        assert_eq!(resolve("items=0-1", 1000), Ranges::Full);
        assert_eq!(resolve("bytes=", 1000), Ranges::Full);
    }

    #[test]
    fn too_many_or_too_much_is_the_whole_file() {
        // CVE-2011-3192: many overlapping ranges asking for more than the file.
        let dos = format!("bytes={}", ["0-"; 10].join(","));
        assert_eq!(resolve(&dos, 1000), Ranges::Full);
        let many = format!("bytes={}", (0..17).map(|i| format!("{}-{}", i * 10, i * 10 + 1)).collect::<Vec<_>>().join(","));
        assert_eq!(resolve(&many, 1000), Ranges::Full);
    }
}
