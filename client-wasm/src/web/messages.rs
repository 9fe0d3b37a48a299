//! The JSON messages the player hands the page (serde's derive over borrowed fields: small).

use serde::Serialize;

use super::json;
use crate::engine::Event;
use crate::session::{ImageRef, Report};

#[derive(Serialize)]
pub(super) struct GraphMsg<'a> {
    pub(super) name: &'a str,
    pub(super) fps: f64,
    pub(super) chunk_frames: u16,
    /// The texture ladder played: "av1" or "jpeg".
    pub(super) texture_codec: &'static str,
    pub(super) default: u16,
    pub(super) motions: Vec<MotionMsg<'a>>,
    pub(super) parametric: Vec<NodeMsg<'a>>,
    pub(super) levels: &'a [surfcast_protocol::manifest::TextureLevel],
}

#[derive(Serialize)]
pub(super) struct MotionMsg<'a> {
    pub(super) name: &'a str,
    pub(super) frames: u32,
    #[serde(rename = "loop")]
    pub(super) looping: bool,
}

#[derive(Serialize)]
pub(super) struct NodeMsg<'a> {
    pub(super) name: &'a str,
    pub(super) parameter: &'a str,
    pub(super) min: f32,
    pub(super) max: f32,
    pub(super) motions: &'a [u16],
}

#[derive(Serialize)]
pub(super) struct FetchMsg<'a> {
    pub(super) id: u64,
    pub(super) path: &'a str,
    pub(super) start: u64,
    pub(super) end: u64,
}

#[derive(Serialize)]
pub(super) struct PlanMsg<'a> {
    pub(super) start: Vec<FetchMsg<'a>>,
    pub(super) cancel: Vec<u64>,
}

#[derive(Serialize)]
pub(super) struct StatsMsg<'a> {
    #[serde(flatten)]
    pub(super) report: Report,
    pub(super) backend: &'a str,
    pub(super) texture_level_drawn: Option<u8>,
    /// Its share of the view (0: hidden, paused), and the sessions on the page's link.
    pub(super) weight: f32,
    pub(super) link_sessions: usize,
    pub(super) playback_log: Vec<String>,
}

pub(super) fn images_json(v: &[ImageRef]) -> String {
    json(&v.iter().map(|i| (i.motion, i.frame, i.level)).collect::<Vec<_>>())
}

/// The engine's events as the page's playback log: one line per event, "s.mmm what".
pub(super) fn playback_log(events: &[(f64, u64, Event)]) -> Vec<String> {
    events
        .iter()
        .map(|(t, _, e)| {
            let what = match e {
                Event::Requested { motion } => format!("requested {motion}"),
                Event::TransitionStart { from, to, from_frame, to_frame, half_window } => {
                    format!("transition {from}->{to} {from_frame}->{to_frame} L={half_window}")
                }
                Event::Arrived { motion } => format!("arrived {motion}"),
                other => format!("{other:?}"),
            };
            // Milliseconds as "s.mmm", in integers: no fixed-precision float formatting in
            // the build for one log line.
            let ms = (t.max(0.0) * 1000.0).round() as u64;
            format!("{}.{:03} {what}", ms / 1000, ms % 1000)
        })
        .collect()
}
