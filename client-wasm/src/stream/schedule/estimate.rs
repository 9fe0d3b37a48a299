//! The link as the player's own transfers show it: throughput over busy time, and the round trip.

/// First-byte times the round-trip estimate keeps (it takes their least).
pub(super) const RTT_SAMPLES: usize = 8;

/// Throughput and latency from the player's own transfers. Throughput is what arrived while
/// bytes were flowing, over that busy time (round trips waiting for a first byte left out), in
/// windows of half a second (so that several transfers sharing the link add up); exponentially
/// weighted. The round trip is the least time to a first byte of the last `RTT_SAMPLES`
/// transfers: a page busy starting up (compiling the wasm, bringing up its GPU) sees its first
/// bytes late, and those late samples alone would keep every upgrade from looking timely.
#[derive(Debug, Clone, Copy)]
pub struct Estimate {
    pub bytes_per_s: f64,
    /// The last first-byte times, newest at `rtt_next - 1` (a ring).
    rtt_ring: [f64; RTT_SAMPLES],
    rtt_next: usize,
    samples: u32,
    /// The one sample is a seed: the first window of the session's own transfers replaces it.
    seeded: bool,
    window_bytes: u64,
    window_busy_s: f64,
    last: Option<f64>,
}

impl Estimate {
    pub(super) fn new() -> Self {
        Self {
            bytes_per_s: 0.0,
            rtt_ring: [0.0; RTT_SAMPLES],
            rtt_next: 0,
            samples: 0,
            seeded: false,
            window_bytes: 0,
            window_busy_s: 0.0,
            last: None,
        }
    }

    /// Time passes; `busy` when fetches were in flight since the last call.
    pub(super) fn tick(&mut self, now: f64, busy: bool) {
        let dt = self.last.map_or(0.0, |l| (now - l).max(0.0));
        self.last = Some(now);
        if busy {
            self.window_busy_s += dt;
        }
        // A full window, or the link falling idle after a short burst (fast links finish a
        // whole plan in less than a window).
        // The first burst counts however short, so that a fast start is measured at all.
        let burst = if self.samples == 0 { 0.0 } else { 0.05 };
        if self.window_busy_s >= 0.5 || (!busy && self.window_busy_s > burst && self.window_bytes > 0) {
            let rate = self.window_bytes as f64 / self.window_busy_s;
            let a = if self.samples == 0 || self.seeded { 1.0 } else { 0.3 };
            self.seeded = false;
            self.bytes_per_s = self.bytes_per_s * (1.0 - a) + rate * a;
            self.samples += 1;
            self.window_bytes = 0;
            self.window_busy_s = 0.0;
        }
    }

    /// What was seen of the link before this estimate's first transfer (a page's own
    /// downloads: its modules, the wasm, the manifest and topology): `bytes` over the `busy_s`
    /// they were flowing, the first byte after `first_byte_s`. Taken as the first sample, so
    /// that the first plan already chooses levels and upgrades by a measured rate, until the
    /// first window of the session's own transfers replaces it (a boot's many small responses,
    /// and a connection's slow start, understate the link); ignored once the estimate has one,
    /// or where the figures mean nothing.
    pub fn seed(&mut self, bytes: u64, busy_s: f64, first_byte_s: f64) {
        if self.samples > 0 || bytes == 0 || !(busy_s.is_finite() && busy_s > 0.0) {
            return;
        }
        self.bytes_per_s = bytes as f64 / busy_s;
        self.samples = 1;
        self.seeded = true;
        self.record_rtt(first_byte_s);
    }

    pub(super) fn arrived(&mut self, bytes: u64) {
        self.window_bytes += bytes;
    }

    /// A finished transfer's time to first byte.
    pub fn record_rtt(&mut self, first_byte_s: f64) {
        if !(first_byte_s.is_finite() && first_byte_s >= 0.0) {
            return;
        }
        self.rtt_ring[self.rtt_next % RTT_SAMPLES] = first_byte_s;
        self.rtt_next += 1;
    }

    /// The round trip: the least of the last first-byte times (0.1 s before any).
    pub fn rtt_s(&self) -> f64 {
        let seen = self.rtt_next.min(RTT_SAMPLES);
        if seen == 0 { 0.1 } else { self.rtt_ring[..seen].iter().copied().fold(f64::INFINITY, f64::min) }
    }

    /// Whether the rate is still only the boot's seed (no window of the session's own yet).
    pub fn seeded(&self) -> bool {
        self.seeded
    }

    pub fn known(&self) -> bool {
        self.samples > 0
    }

    /// The throughput now: the estimate, or before one, what the bytes flowing so far show.
    pub fn rate_now(&self) -> Option<f64> {
        if self.known() {
            Some(self.bytes_per_s)
        } else if self.window_busy_s >= 0.02 && self.window_bytes > 0 {
            Some(self.window_bytes as f64 / self.window_busy_s)
        } else {
            None
        }
    }
}
