//! `surfcast play` and `render`: the headless player.

use std::path::PathBuf;

use anyhow::{Context, Result};
use surfcast_bake::TextureCodec;

use crate::bake::parse_codec;
use crate::units::{parse_bandwidth, parse_bytes, parse_seconds};

#[derive(clap::Args)]
pub(crate) struct RenderArgs {
    /// A baked character's folder.
    dir: PathBuf,
    /// The motion to draw.
    #[arg(long)]
    motion: String,
    /// The frame of that motion.
    #[arg(long, default_value_t = 0)]
    frame: u32,
    /// A second frame blended in: MOTION:FRAME:WEIGHT (weight of the second, 0..1).
    #[arg(long, value_parser = parse_blend)]
    blend: Option<(String, u32, f32)>,
    /// Texture level (0: the largest).
    #[arg(long, default_value_t = 0)]
    level: usize,
    #[arg(long, default_value_t = 800)]
    width: u32,
    #[arg(long, default_value_t = 600)]
    height: u32,
    /// Camera turn about the character, in degrees.
    #[arg(long, default_value_t = 0.0)]
    yaw: f32,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
}

fn parse_blend(s: &str) -> Result<(String, u32, f32), String> {
    let parts: Vec<&str> = s.rsplitn(3, ':').collect();
    match parts.as_slice() {
        [w, f, m] => {
            let w: f32 = w.parse().map_err(|_| format!("{s}: the weight {w:?} is not a number"))?;
            let f: u32 = f.parse().map_err(|_| format!("{s}: the frame {f:?} is not a whole number"))?;
            if !(0.0..=1.0).contains(&w) {
                return Err(format!("{s}: the weight must be between 0 and 1"));
            }
            Ok(((*m).to_string(), f, w))
        }
        _ => Err(format!("{s}: expected MOTION:FRAME:WEIGHT, e.g. walk:12:0.5")),
    }
}

#[derive(clap::Args)]
pub(crate) struct PlayArgs {
    /// The character's folder on a server, e.g. http://127.0.0.1:8080/characters/dan/ or
    /// https://cdn.example.com/characters/dan/. Several: a cast on one link, as on one page (each
    /// named by its folder's name).
    #[arg(required = true, value_name = "URL")]
    urls: Vec<String>,
    /// A cast's share of the view per character at the start, e.g. dan=0.5,ballet=0.2 (0: out
    /// of view; the others 1).
    #[arg(long, value_name = "NAME=WEIGHT,...", value_parser = parse_weights)]
    view: Option<Weights>,
    /// A change of view at a time from the cast's first frame, e.g. --view-at 30s ballet=0.
    /// May be given more than once.
    #[arg(long, num_args = 2, value_names = ["TIME", "NAME=WEIGHT,..."])]
    view_at: Vec<String>,
    /// How a cast shares the bandwidth: arbitrated (one link, one estimate, the page's order, as
    /// the web player does), or the baselines, sessions that know nothing of the view (every
    /// one plays): independent (one link, each planning as if alone) or split (a link each of
    /// an equal part).
    #[arg(long, default_value = "arbitrated", value_parser = ["arbitrated", "independent", "split"])]
    sharing: String,
    /// Link bandwidth: a number with kbit, mbit or gbit (per second), or kB, MB (bytes per second).
    #[arg(long, default_value = "8mbit", value_parser = parse_bandwidth)]
    bandwidth: f64,
    /// Round-trip time per request, e.g. 50ms or 0.05s.
    #[arg(long, default_value = "50ms", value_parser = parse_seconds)]
    rtt: f64,
    /// A script of timed actions: `TIME request MOTION`, `TIME parameter NODE VALUE`, `TIME sequence A,B,C`.
    #[arg(long, conflicts_with = "random")]
    script: Option<PathBuf>,
    /// A random session from this seed: a request every 2-5 s.
    #[arg(long)]
    random: Option<u64>,
    /// How long to play after the first frame, e.g. 120s or 2m.
    #[arg(long, default_value = "120s", value_parser = parse_seconds)]
    duration: f64,
    /// Texture ladder: av1 (a browser with WebCodecs AV1), h264 (one with H.264 only, as Safari
    /// without AV1 hardware) or jpeg (one without WebCodecs); a character without that ladder
    /// plays the next one the browser would take, down to JPEG.
    #[arg(long, default_value = "av1", value_parser = parse_codec)]
    textures: TextureCodec,
    /// stream: along the likely paths, first frame as soon as it is in; download-all: everything first (the paper's client).
    #[arg(long, default_value = "stream", value_parser = ["stream", "download-all"])]
    policy: String,
    /// Most bytes of chunks held, e.g. 256MB.
    #[arg(long, default_value = "256MB", value_parser = parse_bytes)]
    memory_budget: u64,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
    /// Write the fetch log, the playback log and the seconds buffered (once a second) to FILE as JSON lines.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Trust the certificates in this PEM file too (besides the system's roots), e.g. a test
    /// server's self-signed one. May be given more than once.
    #[arg(long)]
    cacert: Vec<PathBuf>,
    /// Seconds to wait for a connection, or for a response (its head and body).
    #[arg(long, default_value = "10s", value_parser = parse_seconds)]
    timeout: f64,
    /// Play over the real network on real time (a deployment check), not the modelled link on
    /// the virtual clock: --bandwidth and --rtt are not used, and the figures are the moment's.
    #[arg(long)]
    wall_clock: bool,
    /// Fail (exit status 1) unless the first frame comes within this many milliseconds (in a
    /// cast, each --expect-* holds for every character that was in view at the start).
    #[arg(long, value_name = "MS")]
    expect_ttff_ms: Option<f64>,
    /// Fail unless there are at most this many stalls.
    #[arg(long, value_name = "N")]
    expect_stalls: Option<u64>,
    /// Fail unless at least this percentage of the frames are drawn at the top texture level.
    #[arg(long, value_name = "PCT")]
    expect_top_level: Option<f64>,
    /// Fail unless the motions in FILE (one a line) are first fetched in that order.
    #[arg(long, value_name = "FILE")]
    expect_order: Option<PathBuf>,
}

/// `surfcast render`.
pub(crate) fn render(a: RenderArgs) -> Result<()> {
    use surfcast_play::still::{FrameRef, StillOptions, render};
    if a.width == 0 || a.height == 0 || a.width > 8192 || a.height > 8192 {
        anyhow::bail!("--width and --height must be in 1..=8192");
    }
    let o = StillOptions {
        frame: FrameRef { motion: a.motion.clone(), frame: a.frame },
        blend: a.blend.map(|(m, f, w)| (FrameRef { motion: m, frame: f }, w)),
        width: a.width,
        height: a.height,
        level: a.level,
        yaw: a.yaw.to_radians(),
    };
    let still = render(&a.dir, &o).with_context(|| format!("rendering {}", a.dir.display()))?;
    let img = image::RgbaImage::from_raw(still.width, still.height, still.rgba).context("frame size")?;
    img.save(&a.out).with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!("wrote {} ({}x{}, drawn by {})", a.out.display(), still.width, still.height, still.adapter);
    Ok(())
}

/// Characters' shares of the view, by name.
#[derive(Debug, Clone)]
struct Weights(Vec<(String, f32)>);

/// "dan=0.5,ballet=0.2" -> [(name, weight)].
fn parse_weights(s: &str) -> Result<Weights, String> {
    s.split(',')
        .map(|part| {
            let (name, w) = part.split_once('=').ok_or_else(|| format!("{part}: expected NAME=WEIGHT, e.g. dan=0.5"))?;
            let w: f32 = w.trim().parse().map_err(|_| format!("{part}: the weight {w:?} is not a number"))?;
            if !(0.0..=1.0).contains(&w) {
                return Err(format!("{part}: a weight is between 0 and 1"));
            }
            Ok((name.trim().to_string(), w))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Weights)
}

/// A character's name: its folder's, the URL's last segment.
fn folder_name(url: &str) -> String {
    url.split(['?', '#']).next().unwrap_or(url).trim_end_matches('/').rsplit('/').next().unwrap_or(url).to_string()
}

pub(crate) fn play(a: PlayArgs) -> Result<()> {
    use surfcast_play::{HttpSource, Input, LinkConfig, SessionConfig};
    if a.urls.len() > 1 || a.view.is_some() || !a.view_at.is_empty() {
        return play_cast(a);
    }
    let base = surfcast_play::BaseUrl::parse(&a.urls[0])?;
    let input = match (&a.script, a.random) {
        (Some(path), _) => Input::Script(
            surfcast_play::parse_script(&std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?)
                .with_context(|| format!("{}", path.display()))?,
        ),
        (None, Some(seed)) => Input::Random { seed },
        (None, None) => Input::Script(Vec::new()),
    };
    let config = SessionConfig {
        link: LinkConfig { bytes_per_s: a.bandwidth, rtt_s: a.rtt },
        input,
        duration_s: a.duration,
        stream: stream_config(&a),
    };
    let expect = expectations(&a)?;
    let options = client_options(&a);
    let (report, logs) = if a.wall_clock {
        let config = SessionConfig { link: LinkConfig { bytes_per_s: 0.0, rtt_s: 0.0 }, ..config };
        let link = surfcast_play::WallLink::new(surfcast_play::Client::new(&options)?, base);
        surfcast_play::run_over(link, &config)
    } else {
        surfcast_play::run(HttpSource::new(base, &options)?, &config)
    }
    .with_context(|| format!("playing {}", a.urls[0]))?;
    if let Some(path) = &a.log {
        std::fs::write(path, logs.to_json_lines()).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.summary());
    }
    expect.check(&report, &logs)?;
    Ok(())
}

/// The scheduler's settings from the flags.
fn stream_config(a: &PlayArgs) -> surfcast_client::stream::StreamConfig {
    let policy =
        if a.policy == "download-all" { surfcast_client::stream::Policy::DownloadAll } else { surfcast_client::stream::Policy::Stream };
    surfcast_client::stream::StreamConfig {
        policy,
        memory_budget: a.memory_budget,
        // A browser that decodes AV1 decodes H.264 too; each falls back to JPEG.
        texture_codecs: match a.textures {
            TextureCodec::Av1 => vec![TextureCodec::Av1, TextureCodec::H264, TextureCodec::Jpeg],
            TextureCodec::H264 => vec![TextureCodec::H264, TextureCodec::Jpeg],
            TextureCodec::Jpeg => vec![TextureCodec::Jpeg],
        },
        ..Default::default()
    }
}

fn client_options(a: &PlayArgs) -> surfcast_play::ClientOptions {
    surfcast_play::ClientOptions { timeout: std::time::Duration::from_secs_f64(a.timeout.max(0.001)), ca_certs: a.cacert.clone() }
}

fn expectations(a: &PlayArgs) -> Result<surfcast_play::Expect> {
    Ok(surfcast_play::Expect {
        ttff_ms: a.expect_ttff_ms,
        stalls: a.expect_stalls,
        top_level_pct: a.expect_top_level,
        order: match &a.expect_order {
            Some(path) => Some(surfcast_play::Expect::parse_order(
                &std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
            )),
            None => None,
        },
    })
}

/// `surfcast play URL URL...`: a cast on one modelled link.
fn play_cast(a: PlayArgs) -> Result<()> {
    use surfcast_play::{CastConfig, HttpSource, Input, LinkConfig, Member, Sharing};
    if a.wall_clock {
        anyhow::bail!("a cast of several characters plays on the modelled link only (without --wall-clock)");
    }
    if a.script.is_some() {
        anyhow::bail!("--script names one character's motions: give it with one URL (a cast takes --random)");
    }
    let names: Vec<String> = a.urls.iter().map(|u| folder_name(u)).collect();
    let known = |n: &str| -> Result<usize> {
        names.iter().position(|x| x == n).with_context(|| format!("{n}: no such character in this cast (it has {})", names.join(", ")))
    };
    let mut members: Vec<Member> = names
        .iter()
        .enumerate()
        .map(|(i, n)| Member::new(n, a.random.map_or(Input::Script(Vec::new()), |seed| Input::Random { seed: seed + i as u64 })))
        .collect();
    for (n, w) in a.view.iter().flat_map(|v| &v.0) {
        members[known(n)?].weight = *w;
    }
    for pair in a.view_at.chunks(2) {
        let [time, spec] = pair else { anyhow::bail!("--view-at takes TIME NAME=WEIGHT,...") };
        let t = parse_seconds(time).map_err(anyhow::Error::msg).context("--view-at")?;
        for (n, w) in parse_weights(spec).map_err(anyhow::Error::msg).context("--view-at")?.0 {
            members[known(&n)?].weight_at.push((t, w));
        }
    }
    for m in &mut members {
        m.weight_at.sort_by(|x, y| x.0.total_cmp(&y.0));
    }
    let options = client_options(&a);
    let sources = a.urls.iter().map(|u| Ok(HttpSource::new(surfcast_play::BaseUrl::parse(u)?, &options)?)).collect::<Result<Vec<_>>>()?;
    let sharing = match a.sharing.as_str() {
        "split" => Sharing::Split,
        "independent" => Sharing::Independent,
        _ => Sharing::Arbitrated,
    };
    let visible: Vec<bool> = members.iter().map(|m| m.weight > 0.0).collect();
    let config = CastConfig {
        link: LinkConfig { bytes_per_s: a.bandwidth, rtt_s: a.rtt },
        duration_s: a.duration,
        stream: stream_config(&a),
        sharing,
    };
    let (report, logs) = surfcast_play::run_cast(sources, members, &config).context("playing the cast")?;
    if let Some(path) = &a.log {
        let mut out = String::new();
        for (c, l) in report.characters.iter().zip(&logs) {
            for line in l.to_json_lines().lines() {
                let mut v: serde_json::Value = serde_json::from_str(line)?;
                v["character"] = serde_json::Value::String(c.name.clone());
                out += &format!("{v}\n");
            }
        }
        std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.summary());
    }
    let expect = expectations(&a)?;
    for ((c, l), shown) in report.characters.iter().zip(&logs).zip(visible) {
        if shown {
            expect.check(&c.report, l).with_context(|| c.name.clone())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_parse_by_name_and_bad_ones_say_why() {
        let w = parse_weights("dan=0.5, ballet=0").expect("valid").0;
        assert_eq!(w, vec![("dan".to_string(), 0.5), ("ballet".to_string(), 0.0)]);
        assert!(parse_weights("dan").expect_err("no weight").contains("NAME=WEIGHT"));
        assert!(parse_weights("dan=lots").expect_err("not a number").contains("not a number"));
        assert!(parse_weights("dan=1.5").expect_err("out of range").contains("between 0 and 1"));
    }

    #[test]
    fn a_character_is_named_by_its_folder() {
        assert_eq!(folder_name("http://127.0.0.1:8080/characters/dan/"), "dan");
        assert_eq!(folder_name("https://cdn.example.com/characters/sydney?v=2"), "sydney");
    }
}
