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
/// Slots of the counts by status: `STATUSES`, then one for the rest.
const STATUS_SLOTS: usize = (*STATUSES.end() - *STATUSES.start()) as usize + 2;

/// How many sets of counters there are: each thread that answers requests adds to the set of
/// its own index (modulo this), so two threads rarely write to the same cache line; the
/// exposition sums them.
const SHARDS: usize = 8;

#[derive(Debug)]
pub struct Metrics {
    shards: Box<[Shard]>,
    open: std::sync::atomic::AtomicI64,
}

/// One thread's counters: atomics, so a thread that shares a set never waits on another here.
/// Aligned to a cache line pair, so two sets never share one.
#[derive(Debug)]
#[repr(align(128))]
struct Shard {
    /// Requests by status code, `STATUSES` then one slot for the rest.
    by_status: [AtomicU64; STATUS_SLOTS],
    bytes: AtomicU64,
    ranges: AtomicU64,
    /// Requests whose time fell in each bucket and in none before it (the exposition's buckets
    /// are cumulative: summed there), then those past the last bucket.
    buckets: [AtomicU64; BUCKETS.len() + 1],
    micros: AtomicU64,
}

impl Default for Shard {
    fn default() -> Self {
        Self {
            by_status: std::array::from_fn(|_| AtomicU64::new(0)),
            bytes: AtomicU64::default(),
            ranges: AtomicU64::default(),
            buckets: Default::default(),
            micros: AtomicU64::default(),
        }
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self { shards: (0..SHARDS).map(|_| Shard::default()).collect(), open: std::sync::atomic::AtomicI64::default() }
    }
}

thread_local! {
    /// This thread's set of counters, given out in turn as threads first record.
    static SHARD: usize = {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        NEXT.fetch_add(1, Ordering::Relaxed) % SHARDS
    };
}

impl Metrics {
    /// Records one answered request: its status, body bytes announced, whether it asked for a
    /// range, and the time to its response header.
    pub fn record(&self, status: u16, bytes: u64, range: bool, took: Duration) {
        let shard = &self.shards[SHARD.with(|s| *s)];
        let slot = if STATUSES.contains(&status) { usize::from(status - STATUSES.start()) } else { STATUS_SLOTS - 1 };
        shard.by_status[slot].fetch_add(1, Ordering::Relaxed);
        shard.bytes.fetch_add(bytes, Ordering::Relaxed);
        if range {
            shard.ranges.fetch_add(1, Ordering::Relaxed);
        }
        let secs = took.as_secs_f64();
        let bucket = BUCKETS.iter().position(|&le| secs <= le).unwrap_or(BUCKETS.len());
        shard.buckets[bucket].fetch_add(1, Ordering::Relaxed);
        shard.micros.fetch_add(took.as_micros() as u64, Ordering::Relaxed);
    }

    /// The sum over the shards of one counter.
    fn sum(&self, counter: impl Fn(&Shard) -> &AtomicU64) -> u64 {
        self.shards.iter().map(|s| counter(s).load(Ordering::Relaxed)).sum()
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
        for (i, n) in (0..STATUS_SLOTS).map(|i| self.sum(|s| &s.by_status[i])).enumerate().filter(|&(_, n)| n > 0) {
            let code = STATUSES.clone().nth(i).map_or_else(|| "other".to_string(), |c| c.to_string());
            s.push_str(&format!("surfcast_http_requests_total{{status=\"{code}\"}} {n}\n"));
        }
        s.push_str("# HELP surfcast_http_response_bytes_total Body bytes sent (as announced by Content-Length).\n# TYPE surfcast_http_response_bytes_total counter\n");
        s.push_str(&format!("surfcast_http_response_bytes_total {}\n", self.sum(|s| &s.bytes)));
        s.push_str(
            "# HELP surfcast_http_range_requests_total Requests with a Range header.\n# TYPE surfcast_http_range_requests_total counter\n",
        );
        s.push_str(&format!("surfcast_http_range_requests_total {}\n", self.sum(|s| &s.ranges)));
        s.push_str("# HELP surfcast_http_request_duration_seconds Time from request to response header.\n# TYPE surfcast_http_request_duration_seconds histogram\n");
        let mut below = 0;
        for (i, le) in BUCKETS.iter().enumerate() {
            below += self.sum(|s| &s.buckets[i]);
            s.push_str(&format!("surfcast_http_request_duration_seconds_bucket{{le=\"{le}\"}} {below}\n"));
        }
        let count = below + self.sum(|s| &s.buckets[BUCKETS.len()]);
        s.push_str(&format!("surfcast_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {count}\n"));
        s.push_str(&format!("surfcast_http_request_duration_seconds_sum {}\n", self.sum(|s| &s.micros) as f64 / 1e6));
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

    #[test]
    fn counts_from_many_threads_add_up_and_buckets_are_cumulative() {
        let m = std::sync::Arc::new(Metrics::default());
        let threads: Vec<_> = (0..12)
            .map(|t| {
                let m = m.clone();
                std::thread::spawn(move || {
                    for ms in [1, 30, 3000] {
                        m.record(200, t, false, Duration::from_millis(ms));
                    }
                })
            })
            .collect();
        for t in threads {
            t.join().expect("thread");
        }
        let text = m.render();
        for line in [
            "surfcast_http_requests_total{status=\"200\"} 36\n",
            // 0 + 1 + ... + 11, three times.
            "surfcast_http_response_bytes_total 198\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"0.001\"} 12\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"0.025\"} 12\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"0.05\"} 24\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"2.5\"} 24\n",
            "surfcast_http_request_duration_seconds_bucket{le=\"+Inf\"} 36\n",
            "surfcast_http_request_duration_seconds_count 36\n",
            "surfcast_http_request_duration_seconds_sum 36.372\n",
        ] {
            assert!(text.contains(line), "{line:?} in {text}");
        }
    }
}
