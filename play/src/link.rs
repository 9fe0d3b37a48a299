//! The modelled link: requests reach a real source (an HTTP server) at once, and their bytes
//! are handed over on a virtual clock as a link of the given bandwidth and round-trip time would
//! deliver them, the bandwidth shared evenly by the transfers under way. Results therefore do
//! not depend on the speed of the machine or of the server.

use std::collections::BTreeMap;

use surfcast_client::stream::{Fetch, FetchEvent};

use crate::http::{BaseUrl, Client, ClientOptions, HttpError};

/// Where bytes come from: `path` relative to the character's folder, bytes `start..end` (the
/// whole file when `end` is `u64::MAX`). `now` is the virtual time, for sources that model
/// faults in time.
pub trait Source {
    fn get(&mut self, path: &str, start: u64, end: u64, now: f64) -> Result<Vec<u8>, String>;
}

/// A source borrowed, so that the caller can look at it after a session.
impl<S: Source + ?Sized> Source for &mut S {
    fn get(&mut self, path: &str, start: u64, end: u64, now: f64) -> Result<Vec<u8>, String> {
        (**self).get(path, start, end, now)
    }
}

/// A character's folder on an HTTP or HTTPS server, fetched through one [`Client`].
#[derive(Debug, Clone)]
pub struct HttpSource {
    pub base: BaseUrl,
    pub client: Client,
    /// Responses by the protocol they came over ("HTTP/1.1", "HTTP/2").
    pub versions: BTreeMap<&'static str, u64>,
}

impl HttpSource {
    pub fn new(base: BaseUrl, options: &ClientOptions) -> Result<Self, HttpError> {
        Ok(Self { base, client: Client::new(options)?, versions: BTreeMap::new() })
    }

    /// The source of the character folder at `url` with the default client options.
    pub fn of(url: &str) -> Result<Self, HttpError> {
        Self::new(BaseUrl::parse(url)?, &ClientOptions::default())
    }
}

impl Source for HttpSource {
    fn get(&mut self, path: &str, start: u64, end: u64, _now: f64) -> Result<Vec<u8>, String> {
        let body = self.client.get(&self.base.join(path), start, end).map_err(|e| e.to_string())?;
        *self.versions.entry(body.version).or_default() += 1;
        body.read_all().map_err(|e| e.to_string())
    }
}

/// What a session fetches through and how its time passes: the modelled link on a virtual
/// clock ([`Link`]), or the real network on the wall's ([`crate::wall::WallLink`]).
pub trait Transport: Fetch {
    /// Waits until `t` seconds from the session's start where time is real; a virtual clock
    /// is simply at `t` when next polled.
    fn wait_until(&mut self, _t: f64) {}
    /// The fetch log so far, taken out.
    fn take_log(&mut self) -> Vec<FetchLogEntry>;
}

impl<S: Source> Transport for Link<S> {
    fn take_log(&mut self) -> Vec<FetchLogEntry> {
        std::mem::take(&mut self.log)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    pub bytes_per_s: f64,
    pub rtt_s: f64,
}

struct Transfer {
    id: u64,
    started: f64,
    first_byte_at: f64,
    body: Result<Vec<u8>, String>,
    /// Bytes through the link so far (fractional), and handed over.
    sent: f64,
    handed: usize,
    finished_at: Option<f64>,
}

/// One entry of the fetch log.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FetchLogEntry {
    pub t: f64,
    pub id: u64,
    pub event: &'static str,
    pub path: String,
    pub start: u64,
    pub end: u64,
    pub detail: String,
}

pub struct Link<S: Source> {
    source: S,
    config: LinkConfig,
    clock: f64,
    transfers: Vec<Transfer>,
    pub log: Vec<FetchLogEntry>,
    paths: std::collections::HashMap<u64, (String, u64, u64)>,
}

impl<S: Source> std::fmt::Debug for Link<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Link").field("config", &self.config).field("clock", &self.clock).field("transfers", &self.transfers.len()).finish()
    }
}

impl<S: Source> Link<S> {
    pub fn new(source: S, config: LinkConfig) -> Self {
        Self { source, config, clock: 0.0, transfers: Vec::new(), log: Vec::new(), paths: std::collections::HashMap::new() }
    }

    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    fn note(&mut self, id: u64, event: &'static str, detail: String) {
        let (path, start, end) = self.paths.get(&id).cloned().unwrap_or_default();
        self.log.push(FetchLogEntry { t: self.clock, id, event, path, start, end, detail });
    }

    /// Moves the transfers on from the clock to `to`.
    fn advance(&mut self, to: f64) {
        let bw = self.config.bytes_per_s.max(1.0);
        while self.clock < to {
            let t = self.clock;
            let active: Vec<usize> = (0..self.transfers.len())
                .filter(|&i| {
                    self.transfers[i].finished_at.is_none() && self.transfers[i].first_byte_at <= t && self.transfers[i].body.is_ok()
                })
                .collect();
            let share = bw / active.len().max(1) as f64;
            // The next moment something changes: a transfer starts receiving or finishes.
            let mut next = to;
            for tr in &self.transfers {
                if tr.finished_at.is_none() && tr.first_byte_at > t {
                    next = next.min(tr.first_byte_at);
                }
            }
            for &i in &active {
                let left = self.transfers[i].body.as_ref().map_or(0.0, |b| b.len() as f64) - self.transfers[i].sent;
                next = next.min(t + left / share);
            }
            let dt = (next - t).max(0.0);
            for &i in &active {
                let tr = &mut self.transfers[i];
                let len = tr.body.as_ref().map_or(0, Vec::len) as f64;
                tr.sent = (tr.sent + share * dt).min(len);
                if len - tr.sent < 0.5 {
                    tr.sent = len;
                    tr.finished_at = Some(next);
                }
            }
            // Empty bodies finish as their first byte would arrive.
            for tr in &mut self.transfers {
                if tr.finished_at.is_none() && tr.first_byte_at <= next && tr.body.as_ref().is_ok_and(Vec::is_empty) {
                    tr.finished_at = Some(tr.first_byte_at);
                }
            }
            self.clock = if next <= t { to } else { next };
        }
    }
}

impl<S: Source> Fetch for Link<S> {
    fn start(&mut self, id: u64, path: &str, start: u64, end: u64) {
        let body = self.source.get(path, start, end, self.clock);
        self.paths.insert(id, (path.to_string(), start, end));
        self.note(id, "start", String::new());
        // A request costs a round trip before its first byte (a failure is known after one too).
        self.transfers.push(Transfer {
            id,
            started: self.clock,
            first_byte_at: self.clock + self.config.rtt_s,
            body,
            sent: 0.0,
            handed: 0,
            finished_at: None,
        });
    }

    fn cancel(&mut self, id: u64) {
        if let Some(i) = self.transfers.iter().position(|t| t.id == id) {
            self.transfers.remove(i);
            self.note(id, "cancel", String::new());
        }
    }

    fn poll(&mut self, now: f64) -> Vec<FetchEvent> {
        self.advance(now);
        let mut events = Vec::new();
        let mut notes = Vec::new();
        self.transfers.retain_mut(|tr| {
            match &tr.body {
                Err(reason) => {
                    if tr.first_byte_at <= now {
                        events.push(FetchEvent::Failed { id: tr.id, reason: reason.clone() });
                        notes.push((tr.id, "failed", reason.clone()));
                        return false;
                    }
                }
                Ok(body) => {
                    let upto = tr.sent.floor() as usize;
                    if upto > tr.handed {
                        events.push(FetchEvent::Data { id: tr.id, offset: tr.handed as u64, bytes: body[tr.handed..upto].to_vec() });
                        tr.handed = upto;
                    }
                    if let Some(at) = tr.finished_at {
                        events.push(FetchEvent::Done { id: tr.id, seconds: at - tr.started, first_byte_s: tr.first_byte_at - tr.started });
                        notes.push((tr.id, "done", format!("{} bytes in {:.3} s", body.len(), at - tr.started)));
                        return false;
                    }
                }
            }
            true
        });
        for (id, e, d) in notes {
            self.note(id, e, d);
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Bytes(usize);
    impl Source for Bytes {
        fn get(&mut self, _: &str, start: u64, end: u64, _: f64) -> Result<Vec<u8>, String> {
            let n = if end == u64::MAX { self.0 } else { (end - start) as usize };
            Ok(vec![1; n])
        }
    }

    fn done_at(link: &mut Link<Bytes>, id: u64) -> f64 {
        let mut t = 0.0;
        loop {
            t += 0.001;
            for e in link.poll(t) {
                if let FetchEvent::Done { id: d, seconds, .. } = e
                    && d == id
                {
                    return seconds;
                }
            }
            assert!(t < 100.0);
        }
    }

    #[test]
    fn a_transfer_takes_a_round_trip_plus_its_bytes_over_the_bandwidth() {
        let mut link = Link::new(Bytes(0), LinkConfig { bytes_per_s: 1_000_000.0, rtt_s: 0.05 });
        link.start(1, "p", 0, 500_000);
        let s = done_at(&mut link, 1);
        assert!((s - 0.55).abs() < 0.003, "{s}");
    }

    #[test]
    fn concurrent_transfers_share_the_bandwidth() {
        let mut link = Link::new(Bytes(0), LinkConfig { bytes_per_s: 1_000_000.0, rtt_s: 0.0 });
        link.start(1, "a", 0, 500_000);
        link.start(2, "b", 0, 500_000);
        let mut finished = Vec::new();
        let mut bytes = 0usize;
        let mut t = 0.0;
        while finished.len() < 2 {
            t += 0.01;
            for e in link.poll(t) {
                match e {
                    FetchEvent::Data { bytes: b, .. } => bytes += b.len(),
                    FetchEvent::Done { id, seconds, .. } => finished.push((id, seconds)),
                    FetchEvent::Failed { .. } => panic!("no failure expected"),
                }
            }
        }
        assert_eq!(bytes, 1_000_000, "every byte handed over once");
        for (_, s) in finished {
            assert!((s - 1.0).abs() < 0.02, "both take twice as long: {s}");
        }
    }
}
