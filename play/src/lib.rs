//! The headless surfcast player (`surfcast play`): the player core of `surfcast-client` (engine
//! and stream) fetching from a real HTTP server through a modelled link on a virtual clock.
//!
//! - [`http`]: a small blocking HTTP/1.1 client (GET, byte ranges).
//! - [`link`]: the link model (bandwidth shared by concurrent transfers, a round trip per
//!   request) behind the client's `Fetch` trait, and the fetch log.
//! - [`session`]: boot, the display loop, input (scripts, seeded random sessions), the report.
//! - [`still`]: one frame drawn offscreen by the player's renderer (`surfcast render`).

pub mod http;
pub mod link;
pub mod session;
pub mod still;

pub use http::{BaseUrl, HttpError};
pub use link::{HttpSource, Link, LinkConfig, Source};
pub use session::{Action, Input, Logs, PlayError, Report, SessionConfig, parse_script, random_actions, run};
