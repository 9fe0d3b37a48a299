//! What the commands the parts run print with `--json`, read into types: `surfcast inspect`
//! ([`Inspect`]), `surfcast bake` ([`Baked`]) and `surfcast play` ([`Played`]). Each names the
//! fields the benchmarks use; a field the command stops printing is an error naming it when
//! the part runs, never a NaN in the report. The rest of each object is kept as it came
//! (`other`), so that a part's figures file holds the whole of what the command printed.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// `surfcast inspect DIR --json [--capture C] [--decode]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Inspect {
    pub motions: Vec<Value>,
    pub frames: u64,
    pub vertices: u32,
    pub triangles: u32,
    pub bytes: InspectBytes,
    pub geometry_bpvf: f64,
    /// By level: its side, or `SIDE-jpeg` for the JPEG fallback of an AV1 bake.
    pub texture_bytes_per_frame: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decode_frames_per_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_error_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_error_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture_psnr_db: Option<BTreeMap<String, f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture_psnr_min_db: Option<BTreeMap<String, f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub extraction_psnr_db: Option<Vec<Extraction>>,
    pub graph: GraphFigures,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct InspectBytes {
    pub geometry: u64,
    pub textures: BTreeMap<String, u64>,
    pub total: u64,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

/// One frame's texture extracted from cameras, against the true one.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Extraction {
    pub psnr_db: f64,
    pub seen: f64,
    pub seconds: f64,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GraphFigures {
    pub smoothness: Smoothness,
    pub responsiveness: Responsiveness,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Smoothness {
    pub median: f64,
    pub worst: f64,
    pub naive_median: f64,
    pub naive_worst: f64,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Responsiveness {
    pub k1_mean_frames: f64,
    pub k1_worst_frames: u32,
    pub default_mean_frames: f64,
    pub default_worst_frames: u32,
}

/// `surfcast bake CAPTURE --out OUT --json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Baked {
    pub frames: u64,
    pub stages: Stages,
    pub total_s: f64,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

/// Seconds per stage of a bake.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Stages {
    pub geometry_s: f64,
    pub textures_s: f64,
    pub graph_s: f64,
    pub reading_s: f64,
    pub writing_s: f64,
}

/// `surfcast play URL --json`: one session's report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Played {
    pub ttff_ms: Option<f64>,
    pub stalls: u64,
    pub stall_ms: f64,
    pub bytes: PlayedBytes,
    pub requests: u64,
    pub peak_cache_bytes: u64,
    pub frames_played: u64,
    pub transition_latency_ms: Latency,
    pub ideal_transition_latency_ms: Latency,
    /// Frames drawn by texture level, best first.
    pub texture_level_histogram: Vec<u64>,
    pub displayed_texture_psnr_db: Option<f64>,
    #[serde(flatten)]
    pub other: Map<String, Value>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlayedBytes {
    pub total: u64,
    pub geometry: u64,
    pub texture: u64,
    pub manifest: u64,
    pub topology: u64,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Latency {
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    pub count: u64,
}

/// Percent of the frames drawn at the top level, and at the second level or better.
pub fn level_shares(histogram: &[u64]) -> (f64, f64) {
    let n = (histogram.iter().sum::<u64>() as f64).max(1.0);
    let top = histogram.first().copied().unwrap_or(0) as f64;
    (100.0 * top / n, 100.0 * (top + histogram.get(1).copied().unwrap_or(0) as f64) / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_shares_count_the_top_and_the_second_level() {
        assert_eq!(level_shares(&[3, 1, 0, 0]), (75.0, 100.0));
        assert_eq!(level_shares(&[0, 0, 4]), (0.0, 0.0));
        assert_eq!(level_shares(&[]), (0.0, 0.0));
    }

    #[test]
    fn a_missing_figure_is_an_error_naming_it_and_the_rest_is_kept() {
        let played = r#"{"ttff_ms": 412.5, "stalls": 0, "stall_ms": 0.5, "requests": 9, "peak_cache_bytes": 10,
            "frames_played": 100, "bytes": {"total": 5, "geometry": 2, "texture": 1, "manifest": 1, "topology": 1},
            "transition_latency_ms": {"mean": 1.5, "p95": 2.5, "max": 3.5, "count": 4},
            "ideal_transition_latency_ms": {"mean": 1.5, "p95": 2.5, "max": 3.5, "count": 4},
            "texture_level_histogram": [90, 10], "displayed_texture_psnr_db": null, "policy": "stream"}"#;
        let p: Played = serde_json::from_str(played).expect("a whole report reads");
        assert_eq!(p.other.get("policy"), Some(&Value::from("stream")));
        let back: Value = serde_json::to_value(&p).expect("writes");
        assert_eq!(back, serde_json::from_str::<Value>(played).expect("parses"), "written back as it came");
        let without = played.replace(r#""stalls": 0, "#, "");
        let e = serde_json::from_str::<Played>(&without).expect_err("stalls missing");
        assert!(e.to_string().contains("stalls"), "{e}");
    }
}
