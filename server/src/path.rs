//! Mapping a request path to a file under the site root. Nothing outside the root is ever
//! readable: each percent-decoded segment must be a plain name (no '/', '\\', NUL, no leading
//! '.', which covers "..", dotfiles and bake's staging folders), and the resolved file, symlinks
//! followed, must still lie inside the root.

use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

/// The site root: its canonical path, and a handle on the folder that files are opened
/// beneath.
#[derive(Debug)]
pub struct Root {
    path: PathBuf,
    dir: Option<OwnedFd>,
}

impl Root {
    /// The root as it is now (a root that does not exist yet serves nothing).
    pub fn new(root: &Path) -> Self {
        let path = root.canonicalize().unwrap_or_else(|_| root.to_path_buf());
        let dir = rustix::fs::open(
            &path,
            rustix::fs::OFlags::PATH | rustix::fs::OFlags::DIRECTORY | rustix::fs::OFlags::CLOEXEC,
            rustix::fs::Mode::empty(),
        )
        .ok();
        Self { path, dir }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Opens `rel` (plain names only, see [`open`]) if it lies beneath the root. With
    /// openat2(2) and RESOLVE_BENEATH the kernel refuses any symlink or name that leads out, in
    /// the one call that opens the file; where openat2 is missing (Linux before 5.6, some
    /// sandboxes) the path is resolved with realpath(3) and checked instead.
    ///
    /// With [`Lookup::Cached`] the open may not wait on the disk: openat2's RESOLVE_CACHED
    /// answers from the kernel's lookup cache or fails with EAGAIN, and this returns
    /// [`WouldBlock`] (as it does where only the realpath way is open); the caller then opens
    /// with [`Lookup::Any`] on the blocking pool.
    pub(crate) fn open_beneath(&self, rel: &Path, lookup: Lookup) -> Result<Option<Opened>, WouldBlock> {
        use rustix::fs::{Mode, OFlags, ResolveFlags};
        let path = self.path.join(rel);
        if let Some(dir) = &self.dir {
            let cached = if lookup == Lookup::Cached { ResolveFlags::CACHED } else { ResolveFlags::empty() };
            match rustix::fs::openat2(
                dir,
                rel,
                OFlags::RDONLY | OFlags::CLOEXEC | OFlags::NOCTTY | OFlags::NONBLOCK,
                Mode::empty(),
                ResolveFlags::BENEATH | ResolveFlags::NO_MAGICLINKS | cached,
            ) {
                Ok(fd) => return Ok(Opened::checked(path, std::fs::File::from(fd))),
                // Not in the lookup cache, or (before Linux 5.12) no RESOLVE_CACHED.
                Err(e) if lookup == Lookup::Cached && (e == rustix::io::Errno::AGAIN || e == rustix::io::Errno::INVAL) => {
                    return Err(WouldBlock);
                }
                Err(e) if e == rustix::io::Errno::NOSYS || e == rustix::io::Errno::PERM => {}
                Err(_) => return Ok(None),
            }
        }
        if lookup == Lookup::Cached {
            return Err(WouldBlock);
        }
        let Ok(target) = path.canonicalize() else { return Ok(None) };
        if !target.starts_with(&self.path) {
            return Ok(None);
        }
        let Ok(file) = open_nonblocking(&target) else { return Ok(None) };
        Ok(Opened::checked(path, file))
    }
}

/// How far opening a file may go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lookup {
    /// Only what the kernel has cached: never waits on a disk (for an event loop).
    Cached,
    /// Whatever it takes (for the blocking pool).
    Any,
}

/// An open under [`Lookup::Cached`] that would have had to wait on the disk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WouldBlock;

/// The bytes of `path` if it is a regular file, read without ever blocking on a FIFO or device
/// that stands in its place.
pub(crate) fn read_regular_file(path: &Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read as _;
    let file = open_nonblocking(path)?;
    let Some(mut opened) = Opened::checked(path.to_path_buf(), file).filter(|o| o.meta.is_file()) else {
        return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a regular file"));
    };
    let mut bytes = Vec::with_capacity(opened.meta.len() as usize);
    opened.file.read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// `path` opened for reading with O_NONBLOCK: a FIFO or device in its place cannot block the
/// open (check what it is with [`Opened::checked`]).
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    std::fs::OpenOptions::new().read(true).custom_flags(rustix::fs::OFlags::NONBLOCK.bits() as i32).open(path)
}

/// The file a URL path names, or None (answered 404 whatever the reason).
pub fn resolve(root: &Path, url_path: &str) -> Option<PathBuf> {
    open(&Root::new(root), url_path, Lookup::Any).ok().flatten().map(|o| o.path)
}

/// A file opened for serving, with its metadata read from the open handle (so the two always
/// describe the same file, even while bake replaces it). `path` is the path asked for, under
/// the root's canonical path.
#[derive(Debug)]
pub struct Opened {
    pub path: PathBuf,
    pub file: std::fs::File,
    pub meta: std::fs::Metadata,
}

impl Opened {
    /// A handle opened with O_NONBLOCK kept if it is a folder or a regular file (anything else
    /// could block a reader for ever). O_NONBLOCK stays: it changes nothing for a regular file's
    /// reads.
    fn checked(path: PathBuf, file: std::fs::File) -> Option<Self> {
        let meta = file.metadata().ok()?;
        (meta.is_file() || meta.is_dir()).then_some(Self { path, file, meta })
    }
}

/// Opens the file a URL path names (a folder's `index.html` for a folder), or None.
pub fn open(root: &Root, url_path: &str, lookup: Lookup) -> Result<Option<Opened>, WouldBlock> {
    let Some(rel) = relative(url_path) else { return Ok(None) };
    let Some(opened) = root.open_beneath(&rel, lookup)? else { return Ok(None) };
    if opened.meta.is_dir() {
        // No directory listings: a folder is its index.html or nothing.
        let index = root.open_beneath(&rel.join("index.html"), lookup)?;
        return Ok(index.filter(|i| i.meta.is_file()));
    }
    Ok(opened.meta.is_file().then_some(opened))
}

/// The relative path a URL path names, each segment percent-decoded and a plain name.
pub(crate) fn relative(url_path: &str) -> Option<PathBuf> {
    let rel = url_path.strip_prefix('/')?;
    let mut out = PathBuf::new();
    let segments: Vec<&str> = rel.split('/').collect();
    for (i, seg) in segments.iter().enumerate() {
        if seg.is_empty() {
            // Only a trailing slash may leave an empty segment.
            if i + 1 == segments.len() {
                break;
            }
            return None;
        }
        let decoded = percent_encoding::percent_decode_str(seg).decode_utf8().ok()?;
        if decoded.starts_with('.') || decoded.contains(['/', '\\', '\0']) || decoded.contains(':') {
            return None;
        }
        out.push(decoded.as_ref());
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_plain_names_inside_the_root_resolve() {
        let tmp = tempfile::tempdir().expect("tmp");
        let root = tmp.path().join("site");
        std::fs::create_dir_all(root.join("characters/dan")).expect("mkdir");
        std::fs::write(root.join("characters/dan/manifest.bin"), b"x").expect("write");
        std::fs::write(root.join(".secret"), b"x").expect("write");
        std::fs::write(tmp.path().join("outside.txt"), b"x").expect("write");
        assert!(resolve(&root, "/characters/dan/manifest.bin").is_some());
        assert!(resolve(&root, "/characters/%64an/manifest.bin").is_some(), "percent-encoded letters are fine");
        for bad in [
            "/../outside.txt",
            "/characters/../../outside.txt",
            "/%2e%2e/outside.txt",
            "/characters%2f..%2f..%2foutside.txt",
            "/characters\\..\\..\\outside.txt",
            "/.secret",
            "/characters/dan/manifest.bin%00",
            "//etc/passwd",
            "/characters",
            "/nope",
        ] {
            assert!(resolve(&root, bad).is_none(), "{bad}");
        }
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(tmp.path().join("outside.txt"), root.join("link.txt")).expect("symlink");
            assert!(resolve(&root, "/link.txt").is_none(), "a symlink pointing outside");
        }
    }

    #[test]
    fn both_lookups_open_the_same_files() {
        let tmp = tempfile::tempdir().expect("tmp");
        std::fs::create_dir_all(tmp.path().join("a")).expect("mkdir");
        std::fs::write(tmp.path().join("a/index.html"), b"x").expect("write");
        std::fs::write(tmp.path().join("a/b.bin"), b"yy").expect("write");
        let root = Root::new(tmp.path());
        for url in ["/a/b.bin", "/a/", "/a/missing", "/../a/b.bin"] {
            let any = open(&root, url, Lookup::Any).expect("never would-block").map(|o| o.meta.len());
            // Cached may refuse to look (nothing in the lookup cache), never answer otherwise.
            if let Ok(cached) = open(&root, url, Lookup::Cached) {
                assert_eq!(cached.map(|o| o.meta.len()), any, "{url}");
            }
            assert_eq!(any.is_some(), url == "/a/b.bin" || url == "/a/", "{url}");
        }
    }

    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let tmp = tempfile::tempdir().expect("tmp");
        let fifo = tmp.path().join("ff");
        rustix::fs::mknodat(rustix::fs::CWD, &fifo, rustix::fs::FileType::Fifo, rustix::fs::Mode::from_raw_mode(0o644), 0).expect("mkfifo");
        let root = tmp.path().to_path_buf();
        // Opening a FIFO for reading blocks until a writer comes: run it where a hang is seen.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send((resolve(&root, "/ff"), read_regular_file(&root.join("ff")).is_err()));
        });
        let (resolved, read_refused) = rx.recv_timeout(std::time::Duration::from_secs(5)).expect("opening a FIFO blocked");
        assert!(resolved.is_none(), "a FIFO is not served");
        assert!(read_refused, "a FIFO is not read");
    }
}
