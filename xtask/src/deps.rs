//! The dependency checks of `cargo xtask test`: every member's normal dependencies are allowed by
//! its row of ARCHITECTURE.md's crate table ("may use", and not "must not use"), and the
//! unused-dependency check: every dependency a member crate declares
//! must be named somewhere in its Rust files (`src/`, `tests/`, ...; the end-to-end crate's
//! dependencies serve its tests), as `name::` or `use name` would name it. A declared crate that nothing
//! names only costs build time and hides what a crate really touches (ARCHITECTURE.md's "may
//! use" column).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// Dependencies used without being named in the code, with the reason.
const IMPLICIT: &[(&str, &str, &str)] = &[("client-wasm", "wasm-bindgen-futures", "#[wasm_bindgen] async fns expand to it")];

/// The files under `dir` whose name ends `.ext`, build outputs (`target/`) and the fuzz
/// targets (outside the workspace) left out.
pub(crate) fn files_with(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() && p.file_name().is_some_and(|n| n != "target" && n != "fuzz") {
            files_with(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

fn names(text: &str, crate_name: &str) -> bool {
    let bytes = text.as_bytes();
    let word = |b: u8| b.is_ascii_alphanumeric() || b == b'_';
    text.match_indices(crate_name).any(|(i, _)| {
        let end = i + crate_name.len();
        (i == 0 || !word(bytes[i - 1])) && (end == bytes.len() || !word(bytes[end]))
    })
}

fn declared(table: Option<&toml::Value>) -> Vec<String> {
    table.and_then(toml::Value::as_table).map(|t| t.keys().cloned().collect()).unwrap_or_default()
}

/// The workspace's members: each one's folder (as the workspace names it) and its Cargo.toml.
fn members(root: &Path) -> Result<Vec<(String, toml::Value)>> {
    let workspace: toml::Value = toml::from_str(&std::fs::read_to_string(root.join("Cargo.toml"))?).context("Cargo.toml")?;
    let names = workspace["workspace"]["members"].as_array().cloned().unwrap_or_default();
    names
        .iter()
        .filter_map(toml::Value::as_str)
        .map(|member| {
            let manifest = root.join(member).join("Cargo.toml");
            let t = toml::from_str(&std::fs::read_to_string(&manifest)?).with_context(|| manifest.display().to_string())?;
            Ok((member.to_string(), t))
        })
        .collect()
}

/// A member's normal dependencies: `[dependencies]` and every target's.
fn normal_dependencies(t: &toml::Value) -> Vec<String> {
    let mut deps = declared(t.get("dependencies"));
    if let Some(targets) = t.get("target").and_then(toml::Value::as_table) {
        for target in targets.values() {
            deps.extend(declared(target.get("dependencies")));
        }
    }
    deps
}

/// The members' unused dependencies, as "crate: dependency" lines.
pub fn unused(root: &Path) -> Result<Vec<String>> {
    let mut found = Vec::new();
    for (member, t) in members(root)? {
        let dir = root.join(&member);
        let deps = normal_dependencies(&t);
        let dev = declared(t.get("dev-dependencies"));
        let read =
            |files: Vec<PathBuf>| -> String { files.iter().filter_map(|f| std::fs::read_to_string(f).ok()).collect::<Vec<_>>().join("\n") };
        let mut files = Vec::new();
        files_with(&dir, "rs", &mut files);
        let all = read(files);
        let implicit = |d: &str| IMPLICIT.iter().any(|(m, dep, _)| *m == member && *dep == d);
        for d in deps.iter().filter(|d| !implicit(d)) {
            if !names(&all, &d.replace('-', "_")) {
                found.push(format!("{member}: {d}"));
            }
        }
        for d in dev.iter().filter(|d| !implicit(d)) {
            if !names(&all, &d.replace('-', "_")) {
                found.push(format!("{member}: {d} (dev)"));
            }
        }
    }
    Ok(found)
}

/// A row of ARCHITECTURE.md's crate table: the crate, what it may use and what it must not.
#[derive(Debug, PartialEq)]
struct Row {
    name: String,
    may: Vec<String>,
    must_not: Vec<String>,
}

/// The words in backticks of a table cell.
fn ticked(cell: &str) -> Vec<String> {
    cell.split('`').skip(1).step_by(2).map(str::to_string).collect()
}

/// The crate table of ARCHITECTURE.md (`| \`crate\` | path | job | may use | must not use |`).
fn table(text: &str) -> Vec<Row> {
    text.lines()
        .filter(|l| l.starts_with("| `"))
        .filter_map(|l| {
            // Cells split at every '|' but an escaped one (`\\|`, inside a cell's text).
            let mut cells = vec![String::new()];
            let mut chars = l.chars().peekable();
            while let Some(c) = chars.next() {
                match c {
                    '\\' if chars.peek() == Some(&'|') => cells.last_mut()?.extend(chars.next()),
                    '|' => cells.push(String::new()),
                    c => cells.last_mut()?.push(c),
                }
            }
            let name = ticked(cells.get(1)?).into_iter().next()?;
            Some(Row { name, may: ticked(cells.get(4)?), must_not: ticked(cells.get(5)?) })
        })
        .collect()
}

/// Each member's normal dependencies against its row of the table: a dependency its row does
/// not list under "may use", or lists under "must not use", and a member without a row, as
/// lines.
pub fn forbidden(root: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).context("ARCHITECTURE.md")?;
    let rows = table(&text);
    let mut found = Vec::new();
    for (member, t) in members(root)? {
        let name = t.get("package").and_then(|p| p.get("name")).and_then(toml::Value::as_str).unwrap_or(&member);
        let Some(row) = rows.iter().find(|r| r.name == name) else {
            found.push(format!("{name} ({member}/) has no row in ARCHITECTURE.md's crate table"));
            continue;
        };
        for d in normal_dependencies(&t) {
            if row.must_not.contains(&d) {
                found.push(format!("{name} depends on {d}, which its row says it must not use"));
            } else if !row.may.contains(&d) {
                found.push(format!("{name} depends on {d}, which its row does not list under \"may use\""));
            }
        }
    }
    Ok(found)
}

pub fn check(root: &Path) -> Result<()> {
    let wrong = forbidden(root)?;
    if !wrong.is_empty() {
        bail!(
            "dependencies that ARCHITECTURE.md's crate table does not allow (change the dependency, or the table with the reason):\n  {}",
            wrong.join("\n  ")
        );
    }
    eprintln!("every crate's dependencies are as ARCHITECTURE.md's table allows");
    let found = unused(root)?;
    if !found.is_empty() {
        bail!(
            "dependencies declared but never named in the code (remove them, or list them in xtask/src/deps.rs with the reason):\n  {}",
            found.join("\n  ")
        );
    }
    eprintln!("every declared dependency is used");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crate_is_named_only_as_a_whole_word() {
        assert!(names("use serde_json::json;", "serde_json"));
        assert!(names("x = tokio::spawn(f);", "tokio"));
        assert!(!names("use serde::Serialize;", "serde_json"));
        assert!(!names("let my_tokio_thing = 1;", "tokio"));
    }

    #[test]
    fn the_crate_table_reads_what_each_crate_may_and_must_not_use() {
        let text = "| crate | path | job | may use | must not use |\n|---|---|---|---|---|\n| `a` | `a/` | the `x` job | `serde`, `b` | `tokio` |\n| `c` | `c/` | `run \\| stop` | | |\n";
        assert_eq!(
            table(text),
            vec![
                Row { name: "a".into(), may: vec!["serde".into(), "b".into()], must_not: vec!["tokio".into()] },
                Row { name: "c".into(), may: vec![], must_not: vec![] },
            ]
        );
    }

    #[test]
    fn every_crate_uses_only_what_architecture_md_allows() {
        let root = xtask::process::workspace_root();
        assert_eq!(forbidden(&root).expect("reads the manifests"), Vec::<String>::new());
    }

    #[test]
    fn the_workspace_declares_no_unused_dependency() {
        let root = xtask::process::workspace_root();
        assert_eq!(unused(&root).expect("reads the manifests"), Vec::<String>::new());
    }
}
