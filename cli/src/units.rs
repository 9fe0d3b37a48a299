//! Flags with units: bandwidths, times, sizes and fractions.

pub(crate) fn parse_noise(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if (0.0..=64.0).contains(&v) => Ok(v),
        _ => Err(format!("{s}: expected a standard deviation in 0..=64 (8-bit levels)")),
    }
}

/// "8mbit" -> bytes per second.
pub(crate) fn parse_bandwidth(s: &str) -> Result<f64, String> {
    let t = s.trim().to_ascii_lowercase().replace(' ', "");
    // "8mbps" and "8mbit/s" are bits, "1MB/s" bytes.
    let t = t.strip_suffix("bps").map_or_else(|| t.trim_end_matches("/s").to_string(), |n| format!("{n}bit"));
    let t = t.as_str();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let n: f64 = num.parse().map_err(|_| format!("{s}: expected a number with a unit, e.g. 8mbit"))?;
    let factor = match unit.trim() {
        "bit" => 1.0 / 8.0,
        "kbit" => 1e3 / 8.0,
        "mbit" => 1e6 / 8.0,
        "gbit" => 1e9 / 8.0,
        "kb" => 1e3,
        "mb" => 1e6,
        "b" | "" => 1.0,
        other => return Err(format!("{s}: unknown unit {other:?} (kbit, mbit, gbit, kB, MB)")),
    };
    if n <= 0.0 || !n.is_finite() {
        return Err(format!("{s}: must be more than zero"));
    }
    Ok(n * factor)
}

/// "50ms", "2m", "120s", "0.5" -> seconds.
pub(crate) fn parse_seconds(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, factor) = if let Some(n) = t.strip_suffix("ms") {
        (n, 0.001)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60.0)
    } else {
        (t, 1.0)
    };
    let n: f64 = num.trim().parse().map_err(|_| format!("{s}: expected a time such as 50ms, 120s or 2m"))?;
    if n < 0.0 || !n.is_finite() {
        return Err(format!("{s}: must not be negative"));
    }
    Ok(n * factor)
}

/// "256MB", "1GB", "500kB", "1000" -> bytes.
pub(crate) fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim().to_ascii_lowercase();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let n: f64 = num.parse().map_err(|_| format!("{s}: expected a size such as 256MB"))?;
    let factor = match unit.trim() {
        "" | "b" => 1.0,
        "kb" => 1e3,
        "mb" => 1e6,
        "gb" => 1e9,
        "kib" => 1024.0,
        "mib" => 1024.0 * 1024.0,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        other => return Err(format!("{s}: unknown unit {other:?} (kB, MB, GB, KiB, MiB, GiB)")),
    };
    Ok((n * factor) as u64)
}

pub(crate) fn parse_fraction(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(f) if f > 0.0 && f <= 1.0 => Ok(f),
        _ => Err(format!("{s:?} is not a fraction in (0, 1]")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_and_size_flags_parse_with_their_units() {
        assert_eq!(parse_bandwidth("8mbit"), Ok(1e6));
        assert_eq!(parse_bandwidth("8mbps"), Ok(1e6));
        assert_eq!(parse_bandwidth("8 Mbit/s"), Ok(1e6));
        assert_eq!(parse_bandwidth("1MB/s"), Ok(1e6));
        assert_eq!(parse_bandwidth("50mbit"), Ok(6.25e6));
        assert!(parse_bandwidth("0mbit").is_err());
        assert!(parse_bandwidth("fast").is_err());
        assert!(parse_bandwidth("8furlongs").is_err());
        assert_eq!(parse_seconds("50ms"), Ok(0.05));
        assert_eq!(parse_seconds("2m"), Ok(120.0));
        assert_eq!(parse_seconds("120s"), Ok(120.0));
        assert!(parse_seconds("-1s").is_err());
        assert_eq!(parse_bytes("256MB"), Ok(256_000_000));
        assert_eq!(parse_bytes("1MiB"), Ok(1 << 20));
        assert!(parse_bytes("12 parsecs").is_err());
        assert_eq!(parse_fraction("0.25"), Ok(0.25));
        assert_eq!(parse_fraction("1"), Ok(1.0));
        assert!(parse_fraction("0").is_err() && parse_fraction("1.5").is_err() && parse_fraction("half").is_err());
    }
}
