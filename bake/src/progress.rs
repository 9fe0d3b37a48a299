//! Progress of long stages: bars on a terminal (indicatif), silent when disabled or not on a
//! terminal, and, where a progress file is set ([`report_to`]), the current stage and its count
//! written there as JSON for another program to show (`cargo xtask demo`'s picker does).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Seconds between two writes of the progress file.
const FILE_EVERY: Duration = Duration::from_millis(500);

/// A progress file and when it was last written.
#[derive(Debug)]
struct Sink {
    path: PathBuf,
    last: Option<Instant>,
}

impl Sink {
    /// Replaces the file with the stage and its count (`now`: whatever the time since the last
    /// write). Progress is advice: a file that cannot be written leaves the bake alone.
    fn write(&mut self, stage: &str, done: u64, total: u64, now: bool) {
        if !now && self.last.is_some_and(|l| l.elapsed() < FILE_EVERY) {
            return;
        }
        self.last = Some(Instant::now());
        let text = format!("{{\"stage\":\"{stage}\",\"done\":{done},\"total\":{total}}}\n");
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        if std::fs::write(&tmp, text).is_ok() {
            let _ = std::fs::rename(&tmp, &self.path);
        }
    }
}

/// The process's progress file, where one is set.
static FILE: Mutex<Option<Sink>> = Mutex::new(None);

/// From now on every stage writes `{"stage": NAME, "done": N, "total": N}` to `path` (replaced
/// whole: a reader never sees half of it), at most every [`FILE_EVERY`]; None stops it.
pub fn report_to(path: Option<&Path>) {
    if let Ok(mut f) = FILE.lock() {
        *f = path.map(|p| Sink { path: p.to_path_buf(), last: None });
    }
}

/// Says that `stage` started (one without a count, or the count's start).
pub fn stage(stage: &str, done: u64, total: u64) {
    write_file(stage, done, total, true);
}

fn write_file(stage: &str, done: u64, total: u64, now: bool) {
    if let Ok(mut f) = FILE.lock()
        && let Some(sink) = f.as_mut()
    {
        sink.write(stage, done, total, now);
    }
}

#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    stage: String,
    total: u64,
    done: std::sync::atomic::AtomicU64,
}

impl Progress {
    pub fn new(enabled: bool, stage: &str, total: u64) -> Self {
        write_file(stage, 0, total, true);
        let bar = enabled.then(|| {
            let bar = ProgressBar::new(total);
            let style = ProgressStyle::with_template("{prefix:>10} [{bar:40}] {pos}/{len} {elapsed_precise} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(stage.to_string());
            bar
        });
        Progress { bar, stage: stage.to_string(), total, done: 0.into() }
    }

    pub fn inc(&self) {
        self.inc_by(1);
    }

    pub fn inc_by(&self, n: u64) {
        let done = self.done.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n;
        write_file(&self.stage, done, self.total, false);
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    pub fn finish(&self) {
        write_file(&self.stage, self.total, self.total, true);
        if let Some(b) = &self.bar {
            b.finish();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_progress_file_holds_the_stage_and_its_count_and_is_not_rewritten_too_often() {
        let path = std::env::temp_dir().join(format!("surfcast-progress-{}.json", std::process::id()));
        let mut sink = Sink { path: path.clone(), last: None };
        sink.write("textures", 0, 10, true);
        sink.write("textures", 4, 10, false);
        let read = || std::fs::read_to_string(&path).expect("written");
        assert_eq!(read().trim(), r#"{"stage":"textures","done":0,"total":10}"#, "a write within FILE_EVERY of the last waits");
        sink.write("textures", 10, 10, true);
        assert_eq!(read().trim(), r#"{"stage":"textures","done":10,"total":10}"#);
        let _ = std::fs::remove_file(&path);
    }
}
