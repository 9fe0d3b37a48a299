//! `cargo xtask bench server`: surfcast's server against nginx on the same files, side by side
//! in one run on loopback, 64 KiB range requests over 64 connections in three ways: over TLS
//! with HTTP/2 (h2load, one request in flight per connection), over TLS with HTTP/1.1 (wrk), and
//! plain HTTP/1.1 (wrk, as behind a proxy). For each: requests/s and p99 latency, the CPU time
//! each server spends per request; then surfcast's resident size over a soak (TLS, HTTP/2), and
//! the FIFO case: how fast others are answered while two requests ask for a FIFO, and how long
//! SIGTERM takes.

use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use xtask::process::{self, free_port, output, wait_for};
use xtask::serve::{serve, serve_tls, serve_with, test_certificate};

use crate::ctx::Ctx;
use crate::nginx::{Nginx, ensure_tools};

const PACK: &str = "load.0123456789abcdef.pack";
const SIZE: u64 = 64 << 20;
const ROUNDS: usize = 5;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Server {
    pub nginx_version: String,
    pub h2load_version: String,
    pub modes: Vec<ModeFigures>,
    pub round_seconds: u32,
    pub rounds: usize,
    /// surfcast's resident size before the first round and after each, KiB.
    pub rss_kib: Vec<u64>,
    pub soak_seconds: u32,
    pub soak_sample_seconds: u32,
    /// surfcast's resident size every `soak_sample_seconds` of the soak, KiB.
    pub soak_rss_kib: Vec<u64>,
    /// The spread of the resident size after the first loaded round, against its least.
    pub rss_spread_percent: f64,
    pub fifo: Fifo,
}

/// One way of loading the servers: each server's medians over the rounds, and the rounds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModeFigures {
    pub mode: String,
    pub name: String,
    pub surfcast: LoadFigures,
    pub nginx: LoadFigures,
    pub rounds: Vec<Round>,
}

impl ModeFigures {
    /// The median over the rounds of surfcast's figure against nginx's in the same round: on a
    /// shared machine whose speed drifts, steadier than the ratio of the two medians.
    pub fn round_ratio(&self, pick: fn(&Round) -> f64) -> f64 {
        let of = |who: &str| self.rounds.iter().filter(|r| r.server == who).map(pick).collect::<Vec<f64>>();
        let mut ratios: Vec<f64> = of("surfcast").iter().zip(of("nginx")).map(|(s, n)| s / n).collect();
        ratios.sort_by(f64::total_cmp);
        ratios.get(ratios.len() / 2).copied().unwrap_or(f64::NAN)
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct LoadFigures {
    pub rps: f64,
    pub p99_ms: f64,
    pub cpu_us_per_request: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Round {
    pub server: String,
    pub rps: f64,
    pub p99_ms: f64,
    pub cpu_us_per_request: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Fifo {
    /// The slowest of 50 requests for the page while two wait on a FIFO.
    pub worst_ms: f64,
    pub sigterm_exit_ms: f64,
    pub shutdown_timeout_s: u32,
}

/// How the load is made: wrk (HTTP/1.1, random ranges from a script), or h2load (HTTP/2 over
/// TLS; one range per run, as h2load sends the same headers with every request).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    TlsH2,
    TlsH1,
    PlainH1,
}

impl Mode {
    const ALL: [Mode; 3] = [Mode::TlsH2, Mode::TlsH1, Mode::PlainH1];

    fn name(self) -> &'static str {
        match self {
            Mode::TlsH2 => "TLS, HTTP/2 (h2load -c64 -m1)",
            Mode::TlsH1 => "TLS, HTTP/1.1 (wrk -c64)",
            Mode::PlainH1 => "plain HTTP/1.1 (wrk -c64)",
        }
    }

    fn key(self) -> &'static str {
        match self {
            Mode::TlsH2 => "tls_h2",
            Mode::TlsH1 => "tls_h1",
            Mode::PlainH1 => "plain_h1",
        }
    }
}

/// Ports of one server: (plain, TLS).
#[derive(Debug, Clone, Copy)]
struct Ports(u16, u16);

/// (requests/s, p99 in ms) of one load run of `mode` against `ports`; `seed` picks h2load's range.
fn load(mode: Mode, ports: Ports, script: &Path, seconds: u32, seed: u64, work: &Path) -> Result<(f64, f64)> {
    match mode {
        Mode::PlainH1 => wrk(&format!("http://127.0.0.1:{}/{PACK}", ports.0), script, seconds),
        Mode::TlsH1 => wrk(&format!("https://127.0.0.1:{}/{PACK}", ports.1), script, seconds),
        Mode::TlsH2 => h2load(&format!("https://127.0.0.1:{}/{PACK}", ports.1), seconds, seed, work),
    }
}

/// (requests/s, p99 in ms) of one h2load run: 64 clients, each one HTTP/2 connection with one
/// request in flight, all asking for the same 64 KiB range (picked by `seed`).
fn h2load(url: &str, seconds: u32, seed: u64, work: &Path) -> Result<(f64, f64)> {
    let start = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) % (SIZE - 65536);
    let log = work.join("h2load.log");
    let _ = std::fs::remove_file(&log);
    let text = output(
        Command::new("h2load")
            .args(["-c64", "-t2", "-m1", "-D", &seconds.to_string(), "-H", &format!("range: bytes={start}-{}", start + 65535)])
            .arg(format!("--log-file={}", log.display()))
            .arg(url),
    )?;
    // "finished in 10.00s, 2345.60 req/s, 146.60MB/s"
    let rps = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("finished in "))
        .and_then(|l| l.split(", ").nth(1))
        .and_then(|v| v.trim_end_matches(" req/s").parse::<f64>().ok())
        .context("h2load printed no req/s")?;
    if let Some(line) = text.lines().find(|l| l.trim_start().starts_with("requests:"))
        && !line.contains(" 0 failed, 0 errored")
    {
        eprintln!("h2load reported failures: {line}");
    }
    // The log: start time, status, duration in microseconds, one request a line.
    let mut us: Vec<f64> = std::fs::read_to_string(&log)
        .context("h2load's log")?
        .lines()
        .filter_map(|l| l.split('\t').nth(2)?.trim().parse::<f64>().ok())
        .collect();
    if us.is_empty() {
        bail!("h2load logged no requests");
    }
    us.sort_by(f64::total_cmp);
    let p99 = us[((us.len() as f64 * 0.99) as usize).min(us.len() - 1)] / 1000.0;
    Ok((rps, p99))
}

/// (requests/s, p99 in ms) of one wrk run of the random-range script.
fn wrk(url: &str, script: &Path, seconds: u32) -> Result<(f64, f64)> {
    let text = output(Command::new("wrk").args(["-t2", "-c64", &format!("-d{seconds}s"), "--latency", "-s"]).arg(script).arg(url))?;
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

/// The FIFO case against a fresh `surfcast serve` (shutdown timeout 2 s) of a folder holding a
/// FIFO: two clients ask for it and stay connected, then 50 requests for the page are timed one
/// after another; then SIGTERM, and the time until the process has exited.
fn fifo_case(bin: &Path, work: &Path) -> Result<Fifo> {
    use std::io::{Read as _, Write as _};
    let dir = work.join("fifo-site");
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("index.html"), "<!doctype html>")?;
    let fifo = dir.join("ff");
    if !fifo.exists() {
        process::run(Command::new("mkfifo").arg(&fifo))?;
    }
    let port = free_port()?;
    let mut server = serve_with(bin, &dir, port, &["--shutdown-timeout".as_ref(), "2".as_ref()])?;
    let mut waiting = Vec::new();
    for _ in 0..2 {
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port))?;
        s.write_all(b"GET /ff HTTP/1.1\r\nHost: bench\r\n\r\n")?;
        waiting.push(s);
    }
    let mut worst = 0f64;
    for _ in 0..50 {
        let t = std::time::Instant::now();
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port))?;
        s.set_read_timeout(Some(std::time::Duration::from_secs(5)))?;
        s.write_all(b"GET / HTTP/1.1\r\nHost: bench\r\nConnection: close\r\n\r\n")?;
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).context("a request for the page while two wait on the FIFO")?;
        if !buf.starts_with(b"HTTP/1.1 200") {
            bail!("the page was not served while two requests asked for a FIFO: {}", String::from_utf8_lossy(&buf));
        }
        worst = worst.max(t.elapsed().as_secs_f64() * 1000.0);
    }
    let t = std::time::Instant::now();
    process::run(Command::new("kill").args(["-TERM", &server.0.id().to_string()]))?;
    let mut exited = None;
    while t.elapsed() < std::time::Duration::from_secs(10) {
        if server.0.try_wait()?.is_some() {
            exited = Some(t.elapsed().as_secs_f64() * 1000.0);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    drop(waiting);
    let exit_ms = exited.context("surfcast serve was still running 10 s after SIGTERM")?;
    println!(
        "  FIFO case: slowest of 50 page requests while two ask for a FIFO {worst:.1} ms (target < 100); SIGTERM to exit {exit_ms:.0} ms (--shutdown-timeout 2 s)"
    );
    Ok(Fifo { worst_ms: worst, sigterm_exit_ms: exit_ms, shutdown_timeout_s: 2 })
}

pub fn run(ctx: &Ctx) -> Result<Server> {
    // Quick: one round of 5 s and a 10 s soak, for checking the harness.
    let (rounds, seconds, soak): (usize, u32, u32) = if ctx.quick { (1, 5, 10) } else { (ROUNDS, 10, 120) };
    ensure_tools()?;
    let bin = &ctx.bin;
    let work = ctx.work.join("server");
    std::fs::create_dir_all(&work)?;
    let script = write_inputs(&work)?;
    let (surfcast_ports, nginx_ports) = (Ports(18080, 18443), Ports(18081, 18444));
    for port in [18080, 18443, 18081, 18444] {
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_err() {
            bail!("port {port} is taken (an earlier run's server still running?); free it and run again");
        }
    }
    let tls = test_certificate(&work.join("tls"))?;
    let (cert, key) = &tls;
    // Two surfcast processes, plain and TLS, as nginx serves both from one configuration.
    let surfcast = serve(bin, &work, surfcast_ports.0)?;
    let surfcast_tls = serve_tls(bin, &work, surfcast_ports.1, &tls)?;
    let nginx = Nginx::start(
        &work,
        &format!(
            // keepalive_requests: nginx closes a connection after 1000 requests by default, and
            // h2load does not reconnect (its clients stop: 64 x 1000 requests per run).
            "  keepalive_requests 100000000;\n  server {{ listen 127.0.0.1:{plain}; root {root}; }}\n  server {{ listen 127.0.0.1:{tls} ssl http2; root {root}; ssl_certificate {cert}; ssl_certificate_key {key}; }}",
            plain = nginx_ports.0,
            root = work.display(),
            tls = nginx_ports.1,
            cert = cert.display(),
            key = key.display()
        ),
        nginx_ports.0,
    )?;
    wait_for(nginx_ports.1)?;
    let pids = |mode: Mode| if mode == Mode::PlainH1 { surfcast.0.id() } else { surfcast_tls.0.id() };
    let mut rows: Vec<(Mode, &str, f64, f64, f64)> = Vec::new();
    let mut rss = vec![rss_kib(surfcast_tls.0.id())];
    for round in 0..rounds {
        for mode in Mode::ALL {
            // Alternate who goes first so that neither always gets the warmer machine.
            let order: [(&str, Ports, u32); 2] = if round % 2 == 0 {
                [("surfcast", surfcast_ports, pids(mode)), ("nginx", nginx_ports, nginx.pid())]
            } else {
                [("nginx", nginx_ports, nginx.pid()), ("surfcast", surfcast_ports, pids(mode))]
            };
            for (name, ports, owner) in order {
                let serving = serving_pids(owner, name);
                let before: u64 = serving.iter().map(|&p| cpu_ticks(p)).sum();
                let (rps, p99) = load(mode, ports, &script, seconds, round as u64 + 1, &work)?;
                let ticks = serving.iter().map(|&p| cpu_ticks(p)).sum::<u64>() - before;
                // Ticks are 10 ms; requests = rps x the run's seconds.
                let cpu_us = ticks as f64 * 10_000.0 / (rps * f64::from(seconds));
                rows.push((mode, name, rps, p99, cpu_us));
            }
        }
        rss.push(rss_kib(surfcast_tls.0.id()));
    }
    // The soak: surfcast alone over TLS and HTTP/2, its resident size sampled every 10 s.
    let mut soak_rss = Vec::new();
    let mut left = soak;
    let mut slice_seed = 100;
    while left > 0 {
        let slice = left.min(10);
        load(Mode::TlsH2, surfcast_ports, &script, slice, slice_seed, &work)?;
        slice_seed += 1;
        soak_rss.push(rss_kib(surfcast_tls.0.id()));
        left -= slice;
    }
    drop(nginx);
    drop((surfcast, surfcast_tls));
    let modes = summarise(&rows, rounds, seconds);
    println!("  surfcast (TLS listener) resident size by round (KiB): {rss:?}");
    // Flatness: the spread of the samples after the first loaded round, against their least.
    let loaded: Vec<u64> = rss.iter().skip(1).chain(&soak_rss).copied().collect();
    let (lo, hi) = (loaded.iter().copied().min().unwrap_or(0), loaded.iter().copied().max().unwrap_or(0));
    let spread = if lo > 0 { (hi - lo) as f64 / lo as f64 * 100.0 } else { 0.0 };
    if soak > 0 {
        println!("  soak: {soak} s more over TLS and HTTP/2 on surfcast alone, resident size every 10 s (KiB): {soak_rss:?}");
    }
    println!("  resident size under load: {lo}..{hi} KiB, spread {spread:.1}% (target <= 10%)");
    let fifo = fifo_case(bin, &work)?;
    let nginx_version =
        Command::new("nginx").arg("-v").output().map(|o| String::from_utf8_lossy(&o.stderr).trim().to_string()).unwrap_or_default();
    let h2load_version =
        Command::new("h2load").arg("--version").output().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string()).unwrap_or_default();
    Ok(Server {
        nginx_version: nginx_version.trim_start_matches("nginx version: ").to_string(),
        h2load_version,
        modes,
        round_seconds: seconds,
        rounds,
        rss_kib: rss,
        soak_seconds: soak,
        soak_sample_seconds: 10,
        soak_rss_kib: soak_rss,
        rss_spread_percent: spread,
        fifo,
    })
}

/// The file served (random bytes, made once) and wrk's script of random 64 KiB ranges of it.
fn write_inputs(work: &std::path::Path) -> Result<std::path::PathBuf> {
    let pack = work.join(PACK);
    if std::fs::metadata(&pack).map(|m| m.len()).unwrap_or(0) != SIZE {
        let mut data = vec![0; SIZE as usize];
        surfcast_rng::Rng::new(0x2545_F491_4F6C_DD1D).fill(&mut data);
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
    Ok(script)
}

/// Per way, the medians over the rounds of each server's requests/s, p99 and CPU per request,
/// printed side by side.
fn summarise(rows: &[(Mode, &str, f64, f64, f64)], rounds: usize, seconds: u32) -> Vec<ModeFigures> {
    let median = |mode: Mode, name: &str, pick: fn(&(Mode, &str, f64, f64, f64)) -> f64| {
        let mut v: Vec<f64> = rows.iter().filter(|r| r.0 == mode && r.1 == name).map(pick).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!("\nserver benchmark: 64 KiB ranges of a 64 MiB file, 64 connections, {rounds} rounds of {seconds} s each per way, medians");
    let mut modes = Vec::new();
    for mode in Mode::ALL {
        let (s_rps, n_rps) = (median(mode, "surfcast", |r| r.2), median(mode, "nginx", |r| r.2));
        let (s_p99, n_p99) = (median(mode, "surfcast", |r| r.3), median(mode, "nginx", |r| r.3));
        let (s_cpu, n_cpu) = (median(mode, "surfcast", |r| r.4), median(mode, "nginx", |r| r.4));
        let target = "target >= 1.0";
        let cpu_target = if mode == Mode::PlainH1 { " (target <= 1.2)" } else { "" };
        println!("  {}:", mode.name());
        println!("    surfcast: {s_rps:.0} requests/s, p99 {s_p99:.2} ms, CPU {s_cpu:.1} us per request");
        println!("    nginx:    {n_rps:.0} requests/s, p99 {n_p99:.2} ms, CPU {n_cpu:.1} us per request");
        let figures = ModeFigures {
            mode: mode.key().into(),
            name: mode.name().into(),
            surfcast: LoadFigures { rps: s_rps, p99_ms: s_p99, cpu_us_per_request: s_cpu },
            nginx: LoadFigures { rps: n_rps, p99_ms: n_p99, cpu_us_per_request: n_cpu },
            rounds: rows
                .iter()
                .filter(|r| r.0 == mode)
                .map(|r| Round { server: r.1.into(), rps: r.2, p99_ms: r.3, cpu_us_per_request: r.4 })
                .collect(),
        };
        println!(
            "    ratio, median over the rounds: {:.2}x nginx's requests/s ({target}), p99 {:.2}x nginx's (target <= 1.0), CPU {:.2}x{cpu_target}",
            figures.round_ratio(|r| r.rps),
            figures.round_ratio(|r| r.p99_ms),
            figures.round_ratio(|r| r.cpu_us_per_request)
        );
        modes.push(figures);
    }
    modes
}
