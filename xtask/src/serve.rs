//! `surfcast serve` for tests and benchmarks: plain or over HTTPS with a certificate made here.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result};

use crate::process::{Killed, output, wait_for};

/// `surfcast serve` of `site` on 127.0.0.1:`port`, without the access log or the metrics
/// listener, once it accepts connections.
pub fn serve(bin: &Path, site: &Path, port: u16) -> Result<Killed> {
    serve_with(bin, site, port, &[])
}

/// [`serve`] with more arguments (`--tls-cert` and the like).
pub fn serve_with(bin: &Path, site: &Path, port: u16, more: &[&std::ffi::OsStr]) -> Result<Killed> {
    start(bin, site, port, &[&["--metrics-addr".as_ref(), "off".as_ref()], more].concat())
}

/// `surfcast serve` of `site` on 127.0.0.1:`port` with every other option its default (the
/// metrics listener included: of two such servers, the second takes a free port for it).
pub fn serve_defaults(bin: &Path, site: &Path, port: u16) -> Result<Killed> {
    start(bin, site, port, &[])
}

/// `surfcast serve --addr 127.0.0.1:PORT --root SITE` and `args`, quiet, once it accepts
/// connections.
fn start(bin: &Path, site: &Path, port: u16, args: &[&std::ffi::OsStr]) -> Result<Killed> {
    let child = Command::new(bin)
        .args(["serve", "--addr", &format!("127.0.0.1:{port}"), "--root"])
        .arg(site)
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("starting surfcast serve")?;
    let server = Killed(child);
    wait_for(port).with_context(|| format!("surfcast serve {}", site.display()))?;
    Ok(server)
}

/// [`serve`] over HTTPS (HTTP/2 and HTTP/1.1) with a certificate and key from [`test_certificate`].
pub fn serve_tls(bin: &Path, site: &Path, port: u16, (cert, key): &(PathBuf, PathBuf)) -> Result<Killed> {
    serve_with(bin, site, port, &["--tls-cert".as_ref(), cert.as_os_str(), "--tls-key".as_ref(), key.as_os_str()])
}

/// A self-signed certificate for `localhost` and 127.0.0.1 (for tests and benchmarks over
/// HTTPS, whose clients do not check it), made once into `dir` by the `openssl` command (an EC
/// P-256 key, PKCS #8): (certificate PEM, key PEM).
pub fn test_certificate(dir: &Path) -> Result<(PathBuf, PathBuf)> {
    let (cert, key) = (dir.join("cert.pem"), dir.join("key.pem"));
    if !cert.exists() || !key.exists() {
        std::fs::create_dir_all(dir)?;
        // An end-entity certificate (not a CA's), as a server presents.
        let config = dir.join("openssl.cnf");
        std::fs::write(
            &config,
            "[req]\ndistinguished_name = dn\nx509_extensions = ext\nprompt = no\n[dn]\nCN = localhost\n[ext]\n\
             basicConstraints = critical, CA:FALSE\nsubjectAltName = DNS:localhost, IP:127.0.0.1\n\
             keyUsage = critical, digitalSignature\nextendedKeyUsage = serverAuth\n",
        )?;
        let (new_cert, new_key) = (dir.join("cert.pem.part"), dir.join("key.pem.part"));
        output(
            Command::new("openssl")
                .args(["req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-days", "3650", "-keyout"])
                .arg(&new_key)
                .arg("-out")
                .arg(&new_cert)
                .arg("-config")
                .arg(&config),
        )
        .context("making a test certificate (openssl: apt-get install -y openssl)")?;
        std::fs::rename(&new_key, &key)?;
        std::fs::rename(&new_cert, &cert)?;
    }
    Ok((cert, key))
}
