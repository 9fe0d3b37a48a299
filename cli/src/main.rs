//! `surfcast`: the command line. Thin: every subcommand parses its flags and calls a library.

//!
//! - `bake.rs`: synth, bake and inspect.
//! - `serve.rs`: serve, and `site init` (the player carried in the binary, `player.rs`).
//! - `play.rs`: play and render, the headless player.
//! - `units.rs`: flags with units (bandwidth, times, sizes, fractions).

mod bake;
mod play;
mod player;
mod serve;
mod units;

use anyhow::Result;
use clap::{Parser, Subcommand};

use bake::{BakeArgs, InspectArgs, SynthArgs};
use play::{PlayArgs, RenderArgs};
use serve::{ServeArgs, SiteCommand};

#[derive(Parser)]
#[command(name = "surfcast", version = env!("SURFCAST_LONG_VERSION"), about = "Stream 4D performance-capture characters to web browsers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write a deterministic synthetic capture folder (a skinned humanoid at the paper's scales).
    Synth(SynthArgs),
    /// Turn a capture (folder with character.toml, or .gltf/.glb) into a baked character.
    Bake(BakeArgs),
    /// Print what a baked character holds: sizes, rates, and errors against its capture.
    Inspect(InspectArgs),
    /// Serve a site (baked characters under SITE/characters/, the player's files) over HTTP.
    Serve(ServeArgs),
    /// Write the player carried in this binary into a site folder (for a static host or CDN).
    #[command(subcommand)]
    Site(SiteCommand),
    /// Play a character headless from a server, over a modelled link on a virtual clock.
    Play(PlayArgs),
    /// Draw one frame of a baked character offscreen, as the player draws it, into a PNG.
    Render(RenderArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line: what was being done, then each cause.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve(a) => serve::serve(a),
        Command::Site(SiteCommand::Init(a)) => serve::site_init(a),
        Command::Play(a) => play::play(a),
        Command::Render(a) => play::render(a),
        Command::Synth(a) => bake::synth(a),
        Command::Bake(a) => bake::bake(a),
        Command::Inspect(a) => bake::inspect_cmd(a),
    }
}
