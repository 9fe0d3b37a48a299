//! Mapping a request path to a file under the site root. Nothing outside the root is ever
//! readable: each percent-decoded segment must be a plain name (no '/', '\\', NUL, no leading
//! '.', which covers "..", dotfiles and bake's staging folders), and the resolved file, symlinks
//! followed, must still lie inside the root.

use std::path::{Path, PathBuf};

/// The file a URL path names, or None (answered 404 whatever the reason).
pub fn resolve(root: &Path, url_path: &str) -> Option<PathBuf> {
    resolve_in(root, &root.canonicalize().ok()?, url_path)
}

/// As `resolve`, with the root's canonical form computed once by the caller.
pub fn resolve_in(root: &Path, canonical_root: &Path, url_path: &str) -> Option<PathBuf> {
    let rel = url_path.strip_prefix('/')?;
    let mut out = root.to_path_buf();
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
    let mut target = out.canonicalize().ok()?;
    if !target.starts_with(canonical_root) {
        return None;
    }
    if target.is_dir() {
        target = target.join("index.html");
        if !target.is_file() {
            return None; // no directory listings
        }
    }
    target.is_file().then_some(target)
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
}
