//! Folders as trees of files: every file beneath one, a file copied to a place of its own, and a
//! digest of files by their paths and bytes.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Every file beneath `dir` (folders followed down), sorted.
pub fn files_beneath(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let p = e?.path();
            if p.is_dir() { stack.push(p) } else { files.push(p) }
        }
    }
    files.sort();
    Ok(files)
}

/// `from` copied to `to`, its folder made first.
pub fn copy_file(from: &Path, to: &Path) -> Result<()> {
    if let Some(parent) = to.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::copy(from, to).with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    Ok(())
}

/// Each of `files` into `h`: its path relative to `base`, a NUL, its bytes.
pub fn hash_files(h: &mut blake3::Hasher, base: &Path, files: &[PathBuf]) -> Result<()> {
    for f in files {
        h.update(f.strip_prefix(base).unwrap_or(f).to_string_lossy().as_bytes());
        h.update(&[0]);
        h.update(&std::fs::read(f).with_context(|| format!("reading {}", f.display()))?);
    }
    Ok(())
}
