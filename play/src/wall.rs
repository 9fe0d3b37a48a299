//! The real network on real time (`surfcast play --wall-clock`, a deployment check): each fetch
//! on a thread of its own through the session's one [`Client`] (so connections are kept alive
//! and HTTP/2 streams share one), its bytes handed over as they arrive, the session's clock the
//! wall's. Not deterministic: the figures are the network's and the server's of the moment.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Instant;

use surfcast_client::stream::{Fetch, FetchEvent};

use crate::http::{BaseUrl, Client};
use crate::link::{FetchLogEntry, Transport};

enum Message {
    Data(Vec<u8>),
    Done,
    Failed(String),
}

/// One fetch under way: when it started and its first bytes came (on the session's clock),
/// what was handed over, and its thread's stop flag.
struct Under {
    path: String,
    start: u64,
    end: u64,
    started: f64,
    first_byte: Option<f64>,
    handed: u64,
    stop: Arc<AtomicBool>,
}

/// The real network behind the player's [`Fetch`].
pub struct WallLink {
    client: Client,
    base: BaseUrl,
    epoch: Instant,
    tx: Sender<(u64, Message)>,
    rx: Receiver<(u64, Message)>,
    under: HashMap<u64, Under>,
    pub log: Vec<FetchLogEntry>,
}

impl std::fmt::Debug for WallLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WallLink").field("base", &self.base).field("under_way", &self.under.len()).finish()
    }
}

impl WallLink {
    /// The character folder `base` through `client`; its clock starts now.
    pub fn new(client: Client, base: BaseUrl) -> Self {
        let (tx, rx) = channel();
        Self { client, base, epoch: Instant::now(), tx, rx, under: HashMap::new(), log: Vec::new() }
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn note(&mut self, id: u64, event: &'static str, detail: String) {
        let t = self.now();
        let (path, start, end) = self.under.get(&id).map_or((String::new(), 0, 0), |u| (u.path.clone(), u.start, u.end));
        self.log.push(FetchLogEntry { t, id, event, path, start, end, detail });
    }
}

impl Fetch for WallLink {
    fn start(&mut self, id: u64, path: &str, start: u64, end: u64) {
        let stop = Arc::new(AtomicBool::new(false));
        let started = self.now();
        self.under.insert(id, Under { path: path.into(), start, end, started, first_byte: None, handed: 0, stop: stop.clone() });
        self.note(id, "start", String::new());
        let (client, url, tx) = (self.client.clone(), self.base.join(path), self.tx.clone());
        std::thread::spawn(move || {
            let message = match client.get(&url, start, end) {
                Err(e) => Message::Failed(e.to_string()),
                Ok(mut body) => loop {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    match body.next_part() {
                        Ok(Some(part)) => {
                            if tx.send((id, Message::Data(part))).is_err() {
                                return;
                            }
                        }
                        Ok(None) => break Message::Done,
                        Err(e) => break Message::Failed(e.to_string()),
                    }
                },
            };
            let _ = tx.send((id, message));
        });
    }

    fn cancel(&mut self, id: u64) {
        if let Some(u) = self.under.get(&id) {
            u.stop.store(true, Ordering::Relaxed);
            self.note(id, "cancel", String::new());
            self.under.remove(&id);
        }
    }

    fn poll(&mut self, _now: f64) -> Vec<FetchEvent> {
        let now = self.now();
        let mut events = Vec::new();
        while let Ok((id, message)) = self.rx.try_recv() {
            // What comes for a cancelled fetch is dropped.
            let Some(u) = self.under.get_mut(&id) else { continue };
            match message {
                Message::Data(bytes) => {
                    u.first_byte.get_or_insert(now);
                    let offset = u.handed;
                    u.handed += bytes.len() as u64;
                    events.push(FetchEvent::Data { id, offset, bytes });
                }
                Message::Done => {
                    let first = u.first_byte.unwrap_or(now) - u.started;
                    let (seconds, bytes) = (now - u.started, u.handed);
                    events.push(FetchEvent::Done { id, seconds, first_byte_s: first });
                    self.note(id, "done", format!("{bytes} bytes in {seconds:.3} s"));
                    self.under.remove(&id);
                }
                Message::Failed(reason) => {
                    events.push(FetchEvent::Failed { id, reason: reason.clone() });
                    self.note(id, "failed", reason);
                    self.under.remove(&id);
                }
            }
        }
        events
    }
}

impl Transport for WallLink {
    fn wait_until(&mut self, t: f64) {
        let wait = t - self.now();
        if wait > 0.0 {
            std::thread::sleep(std::time::Duration::from_secs_f64(wait));
        }
    }

    fn take_log(&mut self) -> Vec<FetchLogEntry> {
        std::mem::take(&mut self.log)
    }
}

impl Drop for WallLink {
    fn drop(&mut self) {
        for u in self.under.values() {
            u.stop.store(true, Ordering::Relaxed);
        }
    }
}
