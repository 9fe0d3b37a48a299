//! Publishing a baked character: everything is written into a hidden temporary folder beside the
//! destination and renamed into place at the end, so that a reader sees the old character or the
//! new one, never half of one, and a failed bake leaves the old one intact.

use std::path::{Path, PathBuf};

use crate::error::{BakeError, Result, io};

/// A folder being written; dropped without `publish`, it is removed.
#[derive(Debug)]
pub struct Staging {
    tmp: PathBuf,
    dest: PathBuf,
    published: bool,
}

/// Prefix of temporary folders; servers and catalogs skip names starting with '.'.
pub const STAGING_PREFIX: &str = ".surfcast-tmp-";

impl Staging {
    pub fn new(dest: &Path) -> Result<Self> {
        let name = dest
            .file_name()
            .and_then(|n| n.to_str())
            .ok_or_else(|| BakeError::Invalid(format!("{}: output needs a folder name", dest.display())))?;
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        let tmp = parent.join(format!("{STAGING_PREFIX}{name}-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        std::fs::create_dir(&tmp).map_err(io(&tmp))?;
        Ok(Self { tmp, dest: dest.to_path_buf(), published: false })
    }

    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        let p = self.tmp.join(name);
        std::fs::write(&p, bytes).map_err(io(&p))
    }

    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the finished folder into place, replacing an older one.
    pub fn publish(mut self) -> Result<()> {
        if self.dest.exists() {
            let old = self.tmp.with_file_name(format!("{}old", self.tmp.file_name().and_then(|n| n.to_str()).unwrap_or("x")));
            std::fs::rename(&self.dest, &old).map_err(io(&self.dest))?;
            if let Err(e) = std::fs::rename(&self.tmp, &self.dest) {
                // Put the old one back so that nothing is lost.
                let _ = std::fs::rename(&old, &self.dest);
                return Err(BakeError::Io { path: self.dest.clone(), error: e });
            }
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        } else {
            std::fs::rename(&self.tmp, &self.dest).map_err(io(&self.dest))?;
        }
        self.published = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.published {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
