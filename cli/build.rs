//! Embeds the built player in the binary and names the build for `--version`.
//!
//! The player is the folder `cargo xtask dist` writes, `target/player/` (or the folder
//! `SURFCAST_PLAYER_DIR` names): every file in it, each with its `.gz` and `.br` siblings, goes
//! into `OUT_DIR/player.rs` as `include_bytes!`. An empty or missing folder embeds no player: a
//! build without the wasm toolchain still builds, and `surfcast serve` says the player is missing.
//! The commit is git's (the build reruns when HEAD moves), or `SURFCAST_COMMIT` for a build
//! outside a checkout, else "unknown".

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn main() {
    println!("cargo:rerun-if-env-changed=SURFCAST_PLAYER_DIR");
    println!("cargo:rerun-if-env-changed=SURFCAST_COMMIT");
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"));
    let workspace = manifest.parent().expect("the crate lies in the workspace").to_path_buf();
    let dir = std::env::var_os("SURFCAST_PLAYER_DIR").map_or_else(|| workspace.join("target/player"), PathBuf::from);
    // Watched whether or not it holds a player yet (a missing path would rerun every build).
    let _ = std::fs::create_dir_all(&dir);
    println!("cargo:rerun-if-changed={}", dir.display());

    let mut files = Vec::new();
    walk(&dir, &mut files);
    files.sort();
    let primary: Vec<&PathBuf> = files.iter().filter(|f| !f.extension().is_some_and(|e| e == "gz" || e == "br")).collect();

    let mut whole = blake3::Hasher::new();
    let mut table = String::new();
    for f in &primary {
        let rel = f.strip_prefix(&dir).expect("walked beneath the folder");
        let Some(rel) = rel.to_str().map(|r| r.replace('\\', "/")) else { continue };
        let bytes = std::fs::read(f).unwrap_or_else(|e| panic!("reading {}: {e}", f.display()));
        let hash = blake3::hash(&bytes);
        whole.update(rel.as_bytes());
        whole.update(hash.as_bytes());
        let sibling = |ext: &str| {
            let mut name = f.as_os_str().to_owned();
            name.push(ext);
            let p = PathBuf::from(name);
            if p.is_file() { format!("Some(include_bytes!({:?}))", p.display().to_string()) } else { "None".to_owned() }
        };
        let _ = writeln!(
            table,
            "    EmbeddedFile {{ path: {rel:?}, bytes: include_bytes!({:?}), gzip: {}, brotli: {}, tag: \"\\\"{}\\\"\" }},",
            f.display().to_string(),
            sibling(".gz"),
            sibling(".br"),
            &hash.to_hex()[..16],
        );
    }
    let build = whole.finalize().to_hex()[..16].to_owned();
    let player = if primary.is_empty() { "None".to_owned() } else { format!("Some(Player {{ build: {build:?}, files: &[\n{table}] }})") };
    let code = format!(
        "// Made by build.rs from {}.\n\
         #[allow(unused_imports)]\n\
         use surfcast_server::embedded::{{EmbeddedFile, Player}};\n\
         /// The player built into this binary (None: built without one).\n\
         pub static PLAYER: Option<Player> = {player};\n",
        dir.display()
    );
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("player.rs"), code).expect("writing player.rs");

    let player = if primary.is_empty() { "no player: built without cargo xtask dist".to_owned() } else { format!("player {build}") };
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    println!("cargo:rustc-env=SURFCAST_LONG_VERSION={version} (commit {}, {player})", commit(&workspace));
}

/// Every regular file beneath `dir`.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        match e.file_type() {
            Ok(t) if t.is_dir() => walk(&p, out),
            Ok(t) if t.is_file() => out.push(p),
            _ => {}
        }
    }
}

/// The commit this binary is built from.
fn commit(workspace: &Path) -> String {
    if let Ok(c) = std::env::var("SURFCAST_COMMIT") {
        return c;
    }
    let git = workspace.join(".git");
    // Rebuilt when HEAD moves: HEAD itself, and the branch it names (outside a checkout,
    // nothing is watched: a missing path would rerun this script on every build).
    if git.join("HEAD").is_file() {
        println!("cargo:rerun-if-changed={}", git.join("HEAD").display());
    }
    if let Some(branch) = std::fs::read_to_string(git.join("HEAD")).ok().and_then(|h| h.trim().strip_prefix("ref: ").map(str::to_owned)) {
        // A branch packed into packed-refs has no file of its own.
        let loose = git.join(&branch);
        let watched = if loose.is_file() { loose } else { git.join("packed-refs") };
        if watched.is_file() {
            println!("cargo:rerun-if-changed={}", watched.display());
        }
    }
    std::process::Command::new("git")
        .current_dir(workspace)
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map_or_else(|| "unknown".to_owned(), |s| s.trim().to_owned())
}
