//! Test fixtures for the player core: a small synthetic character baked once, and a link on a
//! virtual clock that serves its packs from memory (no HTTP), so that the scheduler and the
//! session run as they do in a player.

use std::collections::VecDeque;
use std::sync::OnceLock;

use surfcast_bake::capture::LoadOptions;
use surfcast_bake::synth::{self, Preset, SynthOptions};
use surfcast_bake::{BakeOptions, Capture, TextureCodec, bake};
use surfcast_protocol::{Limits, Manifest};

use crate::stream::{Character, FetchEvent, FetchRequest};

/// A baked character's files in memory.
#[derive(Debug)]
pub struct Baked {
    pub manifest: Vec<u8>,
    pub topology: Vec<u8>,
    pub packs: Vec<Vec<u8>>,
}

impl Baked {
    pub fn character(&self) -> Character {
        Character::load(&self.manifest, &self.topology, Limits::default()).expect("the fixture loads")
    }
}

/// Small synthetic dan with three JPEG texture levels (128, 64, 32) in chunks of 4 frames (so
/// that a motion has several), baked once per test binary.
pub fn dan() -> &'static Baked {
    static DAN: OnceLock<Baked> = OnceLock::new();
    DAN.get_or_init(|| baked(TextureCodec::Jpeg))
}

/// The same character with AV1 levels (128, 64, 32) and a JPEG fallback level (32).
pub fn dan_av1() -> &'static Baked {
    static DAN: OnceLock<Baked> = OnceLock::new();
    DAN.get_or_init(|| baked(TextureCodec::Av1))
}

fn baked(texture_codec: TextureCodec) -> Baked {
    let tmp = tempfile::tempdir().expect("temp dir");
    let cap = tmp.path().join("capture");
    synth::synth(&SynthOptions::new(Preset::Dan, synth::Scale::Small), &cap).expect("synth");
    let capture = Capture::load(&cap, &LoadOptions::default()).expect("loads");
    let out = tmp.path().join("dan");
    let options = BakeOptions {
        texture_levels: vec![128, 64, 32],
        fallback_levels: vec![32],
        texture_codec,
        chunk_frames: 4,
        ..BakeOptions::default()
    };
    bake(&capture, &out, &options).expect("bakes");
    let manifest = std::fs::read(out.join("manifest.bin")).expect("manifest");
    let m = Manifest::decode(&manifest, &Limits::default()).expect("decodes");
    let topology = std::fs::read(out.join(&m.topology.path)).expect("topology");
    let packs = m.packs.iter().map(|p| std::fs::read(out.join(&p.path)).expect("pack")).collect();
    Baked { manifest, topology, packs }
}

#[derive(Debug)]
struct Transfer {
    id: u64,
    bytes: Vec<u8>,
    first_byte_at: f64,
    sent: f64,
    handed: usize,
    started: f64,
}

/// A link of `bytes_per_s` shared evenly by the transfers under way, one round trip before
/// each transfer's first byte, on the caller's clock.
#[derive(Debug)]
pub struct VirtualLink {
    pub bytes_per_s: f64,
    pub rtt_s: f64,
    transfers: VecDeque<Transfer>,
    last: f64,
    /// (time, request) of every fetch started.
    pub started: Vec<(f64, FetchRequest)>,
    pub cancelled: Vec<u64>,
}

impl VirtualLink {
    pub fn new(bytes_per_s: f64, rtt_s: f64) -> Self {
        Self { bytes_per_s, rtt_s, transfers: VecDeque::new(), last: 0.0, started: Vec::new(), cancelled: Vec::new() }
    }

    pub fn start(&mut self, baked: &Baked, req: &FetchRequest, now: f64) {
        let bytes = baked.packs[usize::from(req.pack)][req.start as usize..req.end as usize].to_vec();
        self.transfers.push_back(Transfer { id: req.id, bytes, first_byte_at: now + self.rtt_s, sent: 0.0, handed: 0, started: now });
        self.started.push((now, req.clone()));
    }

    pub fn cancel(&mut self, id: u64) {
        self.transfers.retain(|t| t.id != id);
        self.cancelled.push(id);
    }

    /// What arrived up to `now`, in 1 ms steps.
    pub fn poll(&mut self, now: f64) -> Vec<FetchEvent> {
        let mut events = Vec::new();
        let dt = 0.001;
        while self.last + dt <= now + 1e-9 {
            self.last += dt;
            let t = self.last;
            let active = self.transfers.iter().filter(|x| x.first_byte_at <= t).count();
            if active == 0 {
                continue;
            }
            let share = self.bytes_per_s * dt / active as f64;
            for x in self.transfers.iter_mut().filter(|x| x.first_byte_at <= t) {
                x.sent = (x.sent + share).min(x.bytes.len() as f64);
                let upto = x.sent as usize;
                if upto > x.handed {
                    events.push(FetchEvent::Data { id: x.id, offset: x.handed as u64, bytes: x.bytes[x.handed..upto].to_vec() });
                    x.handed = upto;
                }
            }
            while let Some(i) = self.transfers.iter().position(|x| x.handed == x.bytes.len()) {
                if let Some(x) = self.transfers.remove(i) {
                    events.push(FetchEvent::Done { id: x.id, seconds: t - x.started, first_byte_s: x.first_byte_at - x.started });
                }
            }
        }
        events
    }
}

/// Runs `session` over `link` on a grid of display frames from `from` to `to` seconds, as
/// `surfcast play` does: arrivals, then the plan, then a step. Returns each frame's step.
pub fn drive(
    session: &mut crate::session::Session,
    link: &mut VirtualLink,
    baked: &Baked,
    from: f64,
    to: f64,
) -> Vec<(f64, crate::session::Step)> {
    let dt = 1.0 / session.fps();
    let mut out = Vec::new();
    let mut k = 0u64;
    loop {
        let now = from + k as f64 * dt;
        if now >= to {
            return out;
        }
        for e in link.poll(now) {
            match e {
                FetchEvent::Data { id, bytes, .. } => {
                    session.on_data(id, &bytes);
                }
                FetchEvent::Done { id, first_byte_s, .. } => session.on_done(id, Ok(first_byte_s), now),
                FetchEvent::Failed { id, .. } => session.on_done(id, Err(()), now),
            }
        }
        let plan = session.plan(now);
        for id in plan.cancel {
            link.cancel(id);
        }
        for req in &plan.start {
            link.start(baked, req, now);
        }
        out.push((now, session.step(now)));
        k += 1;
    }
}

/// Runs several sessions of `baked` over one `link` on a grid of display frames from `from` to
/// `to` seconds, each as [`drive`] runs one (in order at each frame); fetch ids on the link carry
/// the session's index above bit 48. Returns each frame's steps, and `at(time, sessions)` is
/// called before each frame (to change weights).
pub fn drive_cast(
    sessions: &mut [crate::session::Session],
    link: &mut VirtualLink,
    baked: &Baked,
    (from, to): (f64, f64),
    mut at: impl FnMut(f64, &mut [crate::session::Session]),
) -> Vec<(f64, Vec<crate::session::Step>)> {
    let dt = 1.0 / sessions[0].fps();
    let mut out = Vec::new();
    let mut k = 0u64;
    let local = (1u64 << 48) - 1;
    loop {
        let now = from + k as f64 * dt;
        if now >= to {
            return out;
        }
        at(now, sessions);
        for e in link.poll(now) {
            let (i, local_id) = match &e {
                FetchEvent::Data { id, .. } | FetchEvent::Done { id, .. } | FetchEvent::Failed { id, .. } => {
                    ((id >> 48) as usize, id & local)
                }
            };
            let s = &mut sessions[i];
            match e {
                FetchEvent::Data { bytes, .. } => {
                    s.on_data(local_id, &bytes);
                }
                FetchEvent::Done { first_byte_s, .. } => s.on_done(local_id, Ok(first_byte_s), now),
                FetchEvent::Failed { .. } => s.on_done(local_id, Err(()), now),
            }
        }
        let mut steps = Vec::new();
        for (i, s) in sessions.iter_mut().enumerate() {
            let plan = s.plan(now);
            for id in plan.cancel {
                link.cancel((i as u64) << 48 | id);
            }
            for req in &plan.start {
                link.start(baked, &FetchRequest { id: (i as u64) << 48 | req.id, ..req.clone() }, now);
            }
            steps.push(s.step(now));
        }
        out.push((now, steps));
        k += 1;
    }
}
