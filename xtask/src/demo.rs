//! `cargo xtask demo [--scale small|paper]`: the first run a newcomer makes. The release
//! `surfcast` and the player (when stale: `dist::player_is_stale`) are built, the smallest
//! character is made and baked, and the site is served on 127.0.0.1:8080 at once; the other
//! characters are made and baked meanwhile, smallest first, each appearing in the page's picker
//! when it is published (the server's catalog rescans its folder). While any is baking,
//! `site/baking.json` says which, at which stage and how far, and the picker shows it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde::Serialize;
use xtask::characters::{self, Synth};
use xtask::dist;
use xtask::process::{Killed, wait_for};
use xtask::tools::surfcast_binary;

const PORT: u16 = 8080;

/// A demo character: a synthetic preset made here, or a capture folder given.
enum Source {
    Synth(&'static str),
    Folder(PathBuf),
}

struct Character {
    name: String,
    source: Source,
}

/// What `site/baking.json` says of one character.
#[derive(Serialize)]
struct Baking<'a> {
    name: &'a str,
    /// `queued`, `making` (its capture), or the bake's stage (`reading`, `geometry`,
    /// `textures`, `graph`, `writing`).
    stage: String,
    done: u64,
    total: u64,
}

/// The demo's characters, smallest first (by the frames and textures they hold): sydney (a
/// shared capture of a few hundred frames and one texture, where the checkout has it), then the
/// synthetic dan, roxanne and ballet.
fn characters(root: &Path) -> Vec<Character> {
    let mut out = Vec::new();
    let sydney = root.join("../shared/data/sydney");
    if sydney.join("character.toml").exists() {
        out.push(Character { name: "sydney".into(), source: Source::Folder(sydney) });
    }
    for preset in ["dan", "roxanne", "ballet"] {
        out.push(Character { name: preset.into(), source: Source::Synth(preset) });
    }
    out
}

pub fn run(root: &Path, args: &[String]) -> Result<()> {
    let scale = match args {
        [] => "paper",
        [flag, s] if flag == "--scale" && s == "small" => "small",
        [flag, s] if flag == "--scale" && s == "paper" => "paper",
        _ => bail!("usage: cargo xtask demo [--scale small|paper]"),
    };
    let started = Instant::now();
    let bin = surfcast_binary(root)?;
    let built = started.elapsed();
    let site = root.join("site");
    if dist::player_is_stale(root, &site) {
        dist::dist(root, &site)?;
    }
    let player = started.elapsed() - built;
    let captures = root.join("target/demo-captures").join(scale);
    let progress_dir = root.join("target/demo-progress");
    std::fs::create_dir_all(&progress_dir)?;
    let baking = site.join("baking.json");
    let cast = characters(root);
    let Some((first, rest)) = cast.split_first() else { bail!("no demo characters") };
    write_queue(&baking, &rest.iter().map(|c| c.name.clone()).collect::<Vec<_>>(), &progress_dir)?;
    make_and_bake(&bin, first, &captures, &site, None, scale)?;
    let first_ready = started.elapsed();
    let server = Killed(
        Command::new(&bin)
            .arg("serve")
            .arg("--root")
            .arg(&site)
            .args(["--addr", &format!("127.0.0.1:{PORT}")])
            .spawn()
            .context("starting surfcast serve")?,
    );
    wait_for(PORT)?;
    eprintln!(
        "\nhttp://127.0.0.1:{PORT}/ serves {} (Ctrl-C stops): {:.0} s from the start ({:.0} s building surfcast, {:.0} s the player, {:.0} s making and baking {}); {} more bake meanwhile and join the picker when ready\n",
        first.name,
        first_ready.as_secs_f64(),
        built.as_secs_f64(),
        player.as_secs_f64(),
        (first_ready - built - player).as_secs_f64(),
        first.name,
        rest.len(),
    );
    for (i, c) in rest.iter().enumerate() {
        let t = Instant::now();
        let progress = progress_dir.join(format!("{}.json", c.name));
        let _ = std::fs::remove_file(&progress);
        // The page's view of the queue, kept up to date while this one bakes.
        let watch = BakingWatch::start(baking.clone(), rest[i..].iter().map(|c| c.name.clone()).collect(), progress_dir.clone());
        let result = make_and_bake(&bin, c, &captures, &site, Some(&progress), scale);
        drop(watch);
        match result {
            Ok(()) => {
                eprintln!("{} is ready ({:.0} s) at http://127.0.0.1:{PORT}/?character={}", c.name, t.elapsed().as_secs_f64(), c.name)
            }
            Err(e) => eprintln!("{} did not bake: {e:#}", c.name),
        }
    }
    let _ = std::fs::remove_file(&baking);
    eprintln!("every demo character is baked ({:.0} s from the start); serving until Ctrl-C", started.elapsed().as_secs_f64());
    let mut server = server;
    server.0.wait()?;
    Ok(())
}

/// Makes a character's capture (a synthetic one; again only when its options changed) and bakes
/// it into the site when stale, its progress written to `progress` (else shown as bars).
fn make_and_bake(bin: &Path, c: &Character, captures: &Path, site: &Path, progress: Option<&Path>, scale: &'static str) -> Result<()> {
    let capture = match &c.source {
        Source::Synth(preset) => {
            let dir = captures.join(preset);
            if let Some(p) = progress {
                std::fs::write(p, "{\"stage\":\"making\",\"done\":0,\"total\":0}\n")?;
            }
            Synth::new(preset, scale).make(bin, &dir, progress.is_some())?;
            dir
        }
        Source::Folder(dir) => dir.clone(),
    };
    let out = site.join("characters").join(&c.name);
    let shown: Vec<String> = match progress {
        Some(p) => vec!["-q".into(), "--progress-file".into(), p.display().to_string()],
        None => Vec::new(),
    };
    characters::bake_if_stale_showing(bin, &capture, &out, &[], &shown.iter().map(String::as_str).collect::<Vec<_>>())?;
    Ok(())
}

/// Writes `site/baking.json`: the characters in `queue`, the first of them with its progress
/// (`progress_dir/NAME.json`, which its bake keeps), the rest queued.
fn write_queue(path: &Path, queue: &[String], progress_dir: &Path) -> Result<()> {
    #[derive(serde::Deserialize)]
    struct Stage {
        stage: String,
        done: u64,
        total: u64,
    }
    let rows: Vec<Baking> = queue
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let now = (i == 0)
                .then(|| std::fs::read_to_string(progress_dir.join(format!("{name}.json"))).ok())
                .flatten()
                .and_then(|t| serde_json::from_str::<Stage>(&t).ok());
            match now {
                Some(s) => Baking { name, stage: s.stage, done: s.done, total: s.total },
                None => Baking { name, stage: "queued".into(), done: 0, total: 0 },
            }
        })
        .collect();
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_string(&serde_json::json!({ "characters": rows }))?)?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// A thread that rewrites `site/baking.json` every second until dropped.
struct BakingWatch {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BakingWatch {
    fn start(path: PathBuf, queue: Vec<String>, progress_dir: PathBuf) -> BakingWatch {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = write_queue(&path, &queue, &progress_dir);
                std::thread::sleep(Duration::from_secs(1));
            }
        });
        BakingWatch { stop, thread: Some(thread) }
    }
}

impl Drop for BakingWatch {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
