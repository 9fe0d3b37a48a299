//! What the server has done, for operators: an access log line per request (tracing, target
//! `surfcast::access`) and counters served as `GET /metrics` in the Prometheus text format, on a listener of its own
//! (loopback by default): operators' figures are not for every visitor, nor for other sites.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// Upper bounds of the latency histogram's buckets, in seconds.
const BUCKETS: [f64; 9] = [0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.5, 2.5];

/// Status codes counted one by one (RFC 9110 section 15: three digits, 100 to 599); any other
/// code is counted as `other`.
const STATUSES: std::ops::RangeInclusive<u16> = 100..=599;

#[derive(Debug)]
pub struct Metrics {
    /// Requests by status code, `STATUSES` then one slot for the rest: atomics, so the threads
    /// that answer requests never wait on each other here.
    by_status: Box<[AtomicU64]>,
    bytes: AtomicU64,
    ranges: AtomicU64,
    buckets: [AtomicU64; BUCKETS.len()],
    count: AtomicU64,
    micros: AtomicU64,
    open: std::sync::atomic::AtomicI64,
}

impl Default for Metrics {
    fn default() -> Self {
        Self {
            by_status: (0..=STATUSES.len()).map(|_| AtomicU64::new(0)).collect(),
            bytes: AtomicU64::default(),
            ranges: AtomicU64::default(),
            buckets: Default::default(),
            count: AtomicU64::default(),
            micros: AtomicU64::default(),
            open: std::sync::atomic::AtomicI64::default(),
        }
    }
}

impl Metrics {
    /// Records one answered request: its status, body bytes announced, whether it asked for a
    /// range, and the time to its response header.
    pub fn record(&self, status: u16, bytes: u64, range: bool, took: Duration) {
        let slot = if STATUSES.contains(&status) { usize::from(status - STATUSES.start()) } else { self.by_status.len() - 1 };
        self.by_status[slot].fetch_add(1, Ordering::Relaxed);
        self.bytes.fetch_add(bytes, Ordering::Relaxed);
        if range {
            self.ranges.fetch_add(1, Ordering::Relaxed);
        }
        let secs = took.as_secs_f64();
        for (b, &le) in self.buckets.iter().zip(&BUCKETS) {
            if secs <= le {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        self.micros.fetch_add(took.as_micros() as u64, Ordering::Relaxed);
    }

    /// A connection was accepted (+1) or closed (-1).
    pub fn connection(&self, delta: i64) {
        self.open.fetch_add(delta, Ordering::Relaxed);
    }

    /// Connections open now.
    pub fn open_connections(&self) -> i64 {
        self.open.load(Ordering::Relaxed)
    }

    /// The Prometheus text exposition format (version 0.0.4).
    pub fn render(&self) -> String {
        let mut s = String::new();
        s.push_str("# HELP surfcast_http_requests_total Requests answered, by status code.\n# TYPE surfcast_http_requests_total counter\n");
        for (i, n) in self.by_status.iter().map(|n| n.load(Ordering::Relaxed)).enumerate().filter(|&(_, n)| n > 0) {
            let code = STATUSES.clone().nth(i).map_or_else(|| "other".to_string(), |c| c.to_string());
            s.push_str(&format!("surfcast_http_requests_total{{status=\"{code}\"}} {n}\n"));
        }
        s.push_str("# HELP surfcast_http_response_bytes_total Body bytes sent (as announced by Content-Length).\n# TYPE surfcast_http_response_bytes_total counter\n");
        s.push_str(&format!("surfcast_http_response_bytes_total {}\n", self.bytes.load(Ordering::Relaxed)));
        s.push_str(
            "# HELP surfcast_http_range_requests_total Requests with a Range header.\n# TYPE surfcast_http_range_requests_total counter\n",
        );
        s.push_str(&format!("surfcast_http_range_requests_total {}\n", self.ranges.load(Ordering::Relaxed)));
        s.push_str("# HELP surfcast_http_request_duration_seconds Time from request to response header.\n# TYPE surfcast_http_request_duration_seconds histogram\n");
        for (b, le) in self.buckets.iter().zip(BUCKETS) {
            s.push_str(&format!("surfcast_http_request_duration_seconds_bucket{{le=\"{le}\"}} {}\n", b.load(Ordering::Relaxed)));
        }
        let count = self.count.load(Ordering::Relaxed);
        s.push_str(&format!("surfcast_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {count}\n"));
        s.push_str(&format!("surfcast_http_request_duration_seconds_sum {}\n", self.micros.load(Ordering::Relaxed) as f64 / 1e6));
        s.push_str(&format!("surfcast_http_request_duration_seconds_count {count}\n"));
        s.push_str("# HELP surfcast_http_open_connections Connections open now.\n# TYPE surfcast_http_open_connections gauge\n");
        s.push_str(&format!("surfcast_http_open_connections {}\n", self.open.load(Ordering::Relaxed)));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_counted_by_status_and_odd_codes_together() {
        let m = Metrics::default();
        for status in [206, 206, 100, 599, 700, 999] {
            m.record(status, 10, status == 206, Duration::from_millis(3));
        }
        let text = m.render();
        for line in [
            "surfcast_http_requests_total{status=\"100\"} 1\n",
            "surfcast_http_requests_total{status=\"206\"} 2\n",
            "surfcast_http_requests_total{status=\"599\"} 1\n",
            "surfcast_http_requests_total{status=\"other\"} 2\n",
            "surfcast_http_range_requests_total 2\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"0.005\"} 6\n",
        ] {
            assert!(text.contains(line), "{line:?} in {text}");
        }
        assert!(!text.contains("status=\"200\""), "codes never answered are not listed: {text}");
        assert!(text.find("status=\"100\"") < text.find("status=\"206\""), "in order of code");
    }
}
