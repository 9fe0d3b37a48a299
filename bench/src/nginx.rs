//! nginx, the peer the server benchmark and the scale-out part measure against, and the load
//! tools: installed where missing, run from a configuration written for the run, stopped on
//! drop.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use xtask::process::{Killed, run, wait_for};

/// wrk, nginx and h2load (Debian packages), installed where missing.
pub fn ensure_tools() -> Result<()> {
    let missing: Vec<&str> = [("wrk", "wrk"), ("nginx", "nginx"), ("h2load", "nghttp2-client")]
        .into_iter()
        .filter(|(t, _)| {
            Command::new("sh").arg("-c").arg(format!("command -v {t}")).stdout(Stdio::null()).status().map_or(true, |s| !s.success())
        })
        .map(|(_, package)| package)
        .collect();
    if !missing.is_empty() {
        eprintln!("installing {} (Debian packages) for the server benchmark", missing.join(", "));
        run(Command::new("apt-get").args(["install", "-y", "-qq"]).args(&missing))?;
    }
    Ok(())
}

/// nginx running a configuration written into `work` (pid file and temporary paths there too)
/// whose `http` block holds `http` (server blocks and the like); stopped on drop, workers
/// included.
pub struct Nginx {
    conf: PathBuf,
    master: Killed,
}

impl Nginx {
    /// Starts nginx and waits until it listens on `port` of 127.0.0.1.
    pub fn start(work: &Path, http: &str, port: u16) -> Result<Nginx> {
        let conf = work.join("nginx.conf");
        std::fs::write(
            &conf,
            format!(
                "worker_processes 2;\npid {0}/nginx.pid;\nerror_log /dev/null;\nevents {{ worker_connections 1024; }}\nhttp {{\n  access_log off;\n  sendfile on;\n  client_body_temp_path {0}; proxy_temp_path {0}; fastcgi_temp_path {0}; uwsgi_temp_path {0}; scgi_temp_path {0};\n{http}\n}}\n",
                work.display()
            ),
        )?;
        let mut master = Killed(
            Command::new("nginx")
                .args(["-g", "daemon off;", "-c"])
                .arg(&conf)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .context("starting nginx")?,
        );
        wait_for(port)?;
        if master.0.try_wait()?.is_some() {
            bail!("nginx exited at start (its configuration: {})", conf.display());
        }
        Ok(Nginx { conf, master })
    }

    /// The master process (its workers are its children).
    pub fn pid(&self) -> u32 {
        self.master.0.id()
    }
}

impl Drop for Nginx {
    fn drop(&mut self) {
        // The workers outlive a killed master: ask it to stop, and give it five seconds to stop
        // them before `master` is killed.
        let _ = Command::new("nginx").arg("-c").arg(&self.conf).args(["-s", "stop"]).stderr(Stdio::null()).status();
        for _ in 0..50 {
            if self.master.0.try_wait().ok().flatten().is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
    }
}
