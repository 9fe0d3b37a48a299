//! `cargo xtask bench server`: surfcast's server against nginx on the same files, side by side
//! in one run on loopback: random 64 KiB range requests from wrk (64 connections), requests/s
//! and p99 latency for each, the CPU time each server spends per request, and surfcast's
//! resident size across the rounds and a soak of 120 s.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use anyhow::{Context, Result, bail};
use serde_json::json;

use crate::{Killed, output, serve, wait_for};

const PACK: &str = "load.0123456789abcdef.pack";
const SIZE: u64 = 64 << 20;
const ROUNDS: usize = 3;

pub fn ensure_tools() -> Result<()> {
    let missing: Vec<&str> = ["wrk", "nginx"]
        .into_iter()
        .filter(|t| {
            Command::new("sh").arg("-c").arg(format!("command -v {t}")).stdout(Stdio::null()).status().map_or(true, |s| !s.success())
        })
        .collect();
    if !missing.is_empty() {
        eprintln!("installing {} (Debian packages) for the server benchmark", missing.join(", "));
        crate::run(Command::new("apt-get").args(["install", "-y", "-qq"]).args(&missing))?;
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

/// (requests/s, p99 in ms) of one wrk run.
fn wrk(port: u16, script: &Path, seconds: u32) -> Result<(f64, f64)> {
    let text = output(
        Command::new("wrk")
            .args(["-t2", "-c64", &format!("-d{seconds}s"), "--latency", "-s"])
            .arg(script)
            .arg(format!("http://127.0.0.1:{port}/{PACK}")),
    )?;
    let rps = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("Requests/sec:"))
        .and_then(|v| v.trim().parse::<f64>().ok())
        .context("wrk printed no Requests/sec")?;
    let p99 =
        text.lines().find_map(|l| l.trim().strip_prefix("99%")).map(|v| v.trim().to_string()).context("wrk printed no 99% latency")?;
    let ms = if let Some(v) = p99.strip_suffix("ms") {
        v.parse::<f64>()?
    } else if let Some(v) = p99.strip_suffix("us") {
        v.parse::<f64>()? / 1000.0
    } else if let Some(v) = p99.strip_suffix('s') {
        v.parse::<f64>()? * 1000.0
    } else {
        bail!("unreadable latency {p99}")
    };
    let errors = text.lines().any(|l| l.contains("Non-2xx") || l.contains("Socket errors"));
    if errors {
        eprintln!("wrk reported errors:\n{text}");
    }
    Ok((rps, ms))
}

/// CPU time (user + system, in clock ticks of 10 ms) of a process and all its threads.
fn cpu_ticks(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            // Fields after the parenthesised command name; utime and stime are the 14th and 15th.
            let rest = &s[s.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split(' ').collect();
            Some(f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?)
        })
        .unwrap_or(0)
}

/// The pids that serve for a server: surfcast itself, nginx's worker processes.
fn serving_pids(pid: u32, name: &str) -> Vec<u32> {
    if name == "nginx" {
        // The worker processes: every process whose parent is nginx's master.
        let parent = |p: u32| -> Option<u32> {
            let s = std::fs::read_to_string(format!("/proc/{p}/stat")).ok()?;
            s[s.rfind(')')? + 2..].split(' ').nth(1)?.parse().ok()
        };
        std::fs::read_dir("/proc")
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
            .filter(|&p| parent(p) == Some(pid))
            .collect()
    } else {
        vec![pid]
    }
}

fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok()))
        .unwrap_or(0)
}

pub fn run(ctx: &crate::bench::Ctx) -> Result<serde_json::Value> {
    // Quick: one round of 5 s and a 10 s soak, for checking the harness.
    let (rounds, seconds, soak): (usize, u32, u32) = if ctx.quick { (1, 5, 10) } else { (ROUNDS, 10, 120) };
    ensure_tools()?;
    let bin = &ctx.bin;
    let work = ctx.work.join("server");
    std::fs::create_dir_all(&work)?;
    let pack = work.join(PACK);
    if std::fs::metadata(&pack).map(|m| m.len()).unwrap_or(0) != SIZE {
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let data: Vec<u8> = (0..SIZE)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                state as u8
            })
            .collect();
        std::fs::write(&pack, data)?;
    }
    let script = work.join("ranges.lua");
    std::fs::write(
        &script,
        format!(
            "math.randomseed(42)\nrequest = function()\n  local s = math.random(0, {})\n  return wrk.format(\"GET\", nil, {{ Range = \"bytes=\" .. s .. \"-\" .. (s + 65535) }})\nend\n",
            SIZE - 65536
        ),
    )?;
    for port in [18080, 18081] {
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_err() {
            bail!("port {port} is taken (an earlier run's server still running?); free it and run again");
        }
    }
    let surfcast = serve(bin, &work, 18080)?;
    let nginx = Nginx::start(&work, &format!("  server {{ listen 127.0.0.1:18081; root {}; }}", work.display()), 18081)?;
    let pid = surfcast.0.id();
    let mut rows = Vec::new();
    let mut rss = vec![rss_kib(pid)];
    for round in 0..rounds {
        // Alternate who goes first so that neither always gets the warmer machine.
        let order: [(&str, u16, u32); 2] = if round % 2 == 0 {
            [("surfcast", 18080, pid), ("nginx", 18081, nginx.pid())]
        } else {
            [("nginx", 18081, nginx.pid()), ("surfcast", 18080, pid)]
        };
        for (name, port, owner) in order {
            let pids = serving_pids(owner, name);
            let before: u64 = pids.iter().map(|&p| cpu_ticks(p)).sum();
            let (rps, p99) = wrk(port, &script, seconds)?;
            let ticks = pids.iter().map(|&p| cpu_ticks(p)).sum::<u64>() - before;
            // Ticks are 10 ms; requests = rps x the run's seconds.
            let cpu_us = ticks as f64 * 10_000.0 / (rps * f64::from(seconds));
            rows.push((name, rps, p99, cpu_us));
        }
        rss.push(rss_kib(pid));
    }
    // The soak: surfcast alone under the same load, its resident size sampled every 10 s.
    let mut soak_rss = Vec::new();
    let mut left = soak;
    while left > 0 {
        let slice = left.min(10);
        wrk(18080, &script, slice)?;
        soak_rss.push(rss_kib(pid));
        left -= slice;
    }
    drop(nginx);
    drop(surfcast);
    let median = |name: &str, pick: fn(&(&str, f64, f64, f64)) -> f64| {
        let mut v: Vec<f64> = rows.iter().filter(|r| r.0 == name).map(pick).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (s_rps, n_rps) = (median("surfcast", |r| r.1), median("nginx", |r| r.1));
    let (s_p99, n_p99) = (median("surfcast", |r| r.2), median("nginx", |r| r.2));
    println!("\nserver benchmark: random 64 KiB ranges of a 64 MiB file, wrk -t2 -c64, {rounds} rounds of {seconds} s each, medians");
    println!("  surfcast: {s_rps:.0} requests/s, p99 {s_p99:.2} ms");
    println!("  nginx:    {n_rps:.0} requests/s, p99 {n_p99:.2} ms");
    println!("  ratio: {:.2}x nginx's requests/s (target >= 1.0), p99 {:.2}x nginx's (target <= 1.0)", s_rps / n_rps, s_p99 / n_p99);
    let (s_cpu, n_cpu) = (median("surfcast", |r| r.3), median("nginx", |r| r.3));
    println!("  CPU time per request: surfcast {s_cpu:.1} us, nginx {n_cpu:.1} us ({:.2}x)", s_cpu / n_cpu);
    println!("  surfcast resident size by round (KiB): {rss:?}");
    // Flatness: the spread of the samples after the first loaded round, against their least.
    let loaded: Vec<u64> = rss.iter().skip(1).chain(&soak_rss).copied().collect();
    let (lo, hi) = (loaded.iter().copied().min().unwrap_or(0), loaded.iter().copied().max().unwrap_or(0));
    let spread = if lo > 0 { (hi - lo) as f64 / lo as f64 * 100.0 } else { 0.0 };
    if soak > 0 {
        println!("  soak: {soak} s more of the same load on surfcast alone, resident size every 10 s (KiB): {soak_rss:?}");
    }
    println!("  resident size under load: {lo}..{hi} KiB, spread {spread:.1}% (target <= 10%)");
    let nginx_version =
        Command::new("nginx").arg("-v").output().map(|o| String::from_utf8_lossy(&o.stderr).trim().to_string()).unwrap_or_default();
    Ok(
        json!({ "nginx": { "rps": n_rps, "p99_ms": n_p99, "cpu_us_per_request": n_cpu, "version": nginx_version.trim_start_matches("nginx version: ").to_string() }, "surfcast": { "rps": s_rps, "p99_ms": s_p99, "cpu_us_per_request": s_cpu }, "round_seconds": seconds, "rss_kib": rss, "soak_seconds": soak, "soak_sample_seconds": 10, "soak_rss_kib": soak_rss, "rss_spread_percent": spread, "rounds": rows.iter().map(|r| json!({ "server": r.0, "rps": r.1, "p99_ms": r.2, "cpu_us_per_request": r.3 })).collect::<Vec<_>>() }),
    )
}
