//! Child processes: commands run with their command line echoed, servers killed when dropped,
//! ports of 127.0.0.1.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};

/// The workspace's root folder.
pub fn workspace_root() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

/// Runs `cmd` (its command line echoed to stderr); an error when it fails.
pub fn run(cmd: &mut Command) -> Result<()> {
    eprintln!("$ {}", format_command(cmd));
    let status = cmd.status().with_context(|| format!("starting {}", format_command(cmd)))?;
    if !status.success() {
        bail!("{} failed with {status}", format_command(cmd));
    }
    Ok(())
}

/// Runs `cmd` and returns its standard output; an error (with its stderr) when it fails.
pub fn output(cmd: &mut Command) -> Result<String> {
    eprintln!("$ {}", format_command(cmd));
    let out = cmd.output().with_context(|| format!("starting {}", format_command(cmd)))?;
    if !out.status.success() {
        bail!("{} failed with {}: {}", format_command(cmd), out.status, String::from_utf8_lossy(&out.stderr));
    }
    Ok(String::from_utf8(out.stdout)?)
}

fn format_command(cmd: &Command) -> String {
    std::iter::once(cmd.get_program().to_string_lossy().into_owned())
        .chain(cmd.get_args().map(|a| a.to_string_lossy().into_owned()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The cargo that runs this step.
pub fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

/// A child process that is killed when dropped (the servers benchmarks and tests start).
#[derive(Debug)]
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits (up to five seconds) until something accepts connections on 127.0.0.1:`port`.
pub fn wait_for(port: u16) -> Result<()> {
    for _ in 0..100 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    bail!("nothing listens on port {port}")
}

/// A port of 127.0.0.1 that is free now.
pub fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}
