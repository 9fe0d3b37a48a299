//! The headless surfcast player (`surfcast play`): the player core of `surfcast-client` (engine
//! and stream) fetching from a real HTTP server through a modelled link on a virtual clock.
//!
//! - [`http`]: the HTTP client (reqwest's: HTTPS, HTTP/2, keep-alive, redirects, compression).
//! - [`link`]: the link model (bandwidth shared by concurrent transfers, a round trip per
//!   request) behind the client's `Fetch` trait, and the fetch log.
//! - [`wall`]: the real network on real time instead (`--wall-clock`).
//! - [`expect`]: the assertions a CI job makes of a session (`--expect-*`).
//! - [`session`]: a session's input (scripts, seeded random sessions), its report and logs.
//! - [`cast`]: the loop that boots and plays sessions, one or several characters sharing one
//!   modelled link (`surfcast play URL URL...`), with their views and the cast's report.
//! - [`still`]: one frame drawn offscreen by the player's renderer (`surfcast render`).
//!
//! # A deployment check in `cargo test`
//!
//! A session over a URL (any host that answers byte ranges, over HTTP or HTTPS) on the modelled
//! link gives the same [`Report`] for the same seed wherever it runs; [`Expect`] asks of it what
//! `surfcast play --expect-*` does. (The hidden lines bake a small character and serve it.)
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! # use surfcast_bake::synth::{Preset, Scale, SynthOptions};
//! # let tmp = tempfile::tempdir()?;
//! # let capture = tmp.path().join("capture");
//! # surfcast_bake::synth::synth(&SynthOptions::new(Preset::Dan, Scale::Small), &capture)?;
//! # let loaded = surfcast_bake::Capture::load(&capture, &Default::default())?;
//! # let options = surfcast_bake::BakeOptions { texture_levels: vec![64, 32], texture_codec: surfcast_bake::TextureCodec::Jpeg, ..Default::default() };
//! # surfcast_bake::bake(&loaded, &tmp.path().join("site/characters/dan"), &options)?;
//! # let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
//! # let addr = listener.local_addr()?;
//! # listener.set_nonblocking(true)?;
//! # let site = tmp.path().join("site");
//! # std::thread::spawn(move || {
//! #     let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
//! #     rt.block_on(async move {
//! #         let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
//! #         surfcast_server::serve_listener(listener, surfcast_server::Config::new(site), std::future::pending()).await
//! #     })
//! # });
//! # let url = format!("http://{addr}/characters/dan/");
//! use surfcast_play::{Expect, HttpSource, Input, LinkConfig, SessionConfig};
//!
//! // 20 seconds of a seeded random session at 8 Mbit/s with a 50 ms round trip.
//! let config = SessionConfig {
//!     link: LinkConfig { bytes_per_s: 1e6, rtt_s: 0.05 },
//!     input: Input::Random { seed: 7 },
//!     duration_s: 20.0,
//!     stream: Default::default(),
//! };
//! let (report, logs) = surfcast_play::run(HttpSource::of(&url)?, &config)?;
//! println!("{}", report.summary());
//! Expect { ttff_ms: Some(2000.0), stalls: Some(0), ..Default::default() }.check(&report, &logs)?;
//! # Ok(())
//! # }
//! ```

pub mod cast;
mod early;
pub mod expect;
pub mod http;
pub mod link;
pub mod session;
pub mod still;
pub mod wall;

pub use cast::{CastConfig, CastReport, CharacterReport, Member, Sharing, run_cast};
pub use expect::{Expect, Failed};
pub use http::{BaseUrl, Client, ClientOptions, HttpError};
pub use link::{HttpSource, Link, LinkConfig, Source, Transport};
pub use session::{Action, Input, Logs, PlayError, Report, SessionConfig, parse_script, random_actions, run, run_over};
pub use wall::WallLink;
