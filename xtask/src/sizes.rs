//! The size check of `cargo xtask test`, ARCHITECTURE.md's "size limits hold": no file in
//! `client-wasm/src` over [`CLIENT_FILE_LINES`] lines, none in `static/` over
//! [`STATIC_FILE_LINES`], and no Rust function over [`FUNCTION_LINES`] outside tests and the
//! codec cores ([`CODEC_CORES`]). A room that grows past them is due to be split along its jobs.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

pub const CLIENT_FILE_LINES: usize = 400;
pub const STATIC_FILE_LINES: usize = 300;
pub const FUNCTION_LINES: usize = 120;

/// Functions whose length is the codec's own (one prediction loop that encoder and decoder
/// share): (file, function).
const CODEC_CORES: &[(&str, &str)] = &[("protocol/src/geometry/v2.rs", "run")];

/// The files under `dir` whose name ends `.ext`, test modules (`tests.rs`) left out.
fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let mut all = Vec::new();
    crate::deps::files_with(dir, ext, &mut all);
    out.extend(all.into_iter().filter(|p| p.file_name().is_some_and(|n| n != "tests.rs")));
}

/// The functions of a Rust file longer than `limit` lines: (name, first line, lines). A
/// function runs from its `fn` line to the closing brace at its indentation; `#[cfg(test)]`
/// modules are skipped.
fn long_functions(text: &str, limit: usize) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let indent = line.len() - line.trim_start().len();
        if line.trim() == "#[cfg(test)]" {
            // The module or item that follows, to its closing brace.
            let end = (i + 1..lines.len()).find(|&k| lines[k].starts_with(&format!("{}}}", " ".repeat(indent)))).unwrap_or(lines.len());
            i = end + 1;
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = words.iter().position(|w| *w == "fn");
        let name = at.and_then(|k| words.get(k + 1)).map(|w| w.split(['(', '<']).next().unwrap_or(w).to_string());
        let is_fn =
            at.is_some_and(|k| words[..k].iter().all(|w| ["pub", "pub(crate)", "pub(super)", "async", "const", "unsafe"].contains(w)));
        if let (true, Some(name)) = (is_fn, name) {
            // The body's opening brace: the signature may run over several lines.
            let Some(open) = (i..lines.len()).find(|&k| lines[k].trim_end().ends_with('{') || lines[k].trim_end().ends_with(';')) else {
                break;
            };
            if lines[open].trim_end().ends_with('{') {
                let close = format!("{}}}", " ".repeat(indent));
                let end = (open + 1..lines.len())
                    .find(|&k| lines[k].starts_with(&close) && lines[k].len() - lines[k].trim_start().len() == indent);
                let end = end.unwrap_or(lines.len() - 1);
                if end + 1 - i > limit {
                    out.push((name, i + 1, end + 1 - i));
                }
            }
        }
        i += 1;
    }
    out
}

/// What breaks the limits, as lines.
pub fn over(root: &Path) -> Vec<String> {
    let mut found = Vec::new();
    let count = |p: &Path| std::fs::read_to_string(p).map_or(0, |t| t.lines().count());
    let rel = |p: &Path| p.strip_prefix(root).unwrap_or(p).display().to_string();
    let (mut client, mut page) = (Vec::new(), Vec::new());
    files(&root.join("client-wasm/src"), "rs", &mut client);
    for ext in ["js", "html", "css"] {
        files(&root.join("static"), ext, &mut page);
    }
    for (list, limit) in [(&client, CLIENT_FILE_LINES), (&page, STATIC_FILE_LINES)] {
        for p in list.iter().filter(|p| count(p) > limit) {
            found.push(format!("{}: {} lines (at most {limit})", rel(p), count(p)));
        }
    }
    let members = ["protocol", "video", "bake", "server", "client-wasm", "play", "cli", "xtask", "bench", "rng"];
    for m in members {
        let mut rs = Vec::new();
        files(&root.join(m).join("src"), "rs", &mut rs);
        for p in rs {
            let text = std::fs::read_to_string(&p).unwrap_or_default();
            for (name, line, n) in long_functions(&text, FUNCTION_LINES) {
                if !CODEC_CORES.contains(&(rel(&p).as_str(), name.as_str())) {
                    found.push(format!("{}:{line}: fn {name} is {n} lines (at most {FUNCTION_LINES})", rel(&p)));
                }
            }
        }
    }
    found
}

pub fn check(root: &Path) -> Result<()> {
    let found = over(root);
    if !found.is_empty() {
        bail!("rooms past ARCHITECTURE.md's size limits (split them along their jobs):\n  {}", found.join("\n  "));
    }
    eprintln!("every file and function is within ARCHITECTURE.md's size limits");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_function_is_found_with_its_line_and_length() {
        let body = "    x += 1;\n".repeat(5);
        let text = format!(
            "/// Doc.\npub fn short() {{\n}}\n\nfn long(\n    a: u32,\n) -> u32 {{\n{body}    a\n}}\n\n#[cfg(test)]\nmod tests {{\n    fn in_tests() {{\n{body}    }}\n}}\n"
        );
        assert_eq!(long_functions(&text, 5), vec![("long".to_string(), 5, 10)]);
        assert!(long_functions(&text, 10).is_empty());
    }

    #[test]
    fn the_tree_is_within_the_limits() {
        assert_eq!(over(&xtask::process::workspace_root()), Vec::<String>::new());
    }
}
