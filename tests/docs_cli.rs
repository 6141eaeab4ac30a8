//! `docs/cli.md` agrees with the binary: every user command `rover --help` lists has a
//! section there, and every flag a section names is one that command's `--help` knows.
//!
//! A section is a heading `## rover <command> [<subcommand>]`; the flags are the
//! `--long-name` tokens in its text up to the next heading of the same or a higher level.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn rover_help(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_rover"))
        .args(args)
        .arg("--help")
        .output()
        .expect("run rover --help");
    assert!(
        out.status.success(),
        "rover {} --help failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("help is UTF-8")
}

/// The subcommands of a `--help` text's `Commands:` block, with their one-line text.
fn commands(help: &str) -> Vec<(String, String)> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| {
            let l = l.trim();
            let (name, text) = l.split_once(char::is_whitespace).unwrap_or((l, ""));
            (name != "help").then(|| (name.to_string(), text.trim().to_string()))
        })
        .collect()
}

/// `## rover X [Y]` sections of docs/cli.md and the `--flags` each names.
fn sections(doc: &str) -> BTreeMap<String, Vec<String>> {
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in doc.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            current = h.trim().trim_matches('`').strip_prefix("rover ").map(|c| {
                c.split_whitespace()
                    .take_while(|w| !w.starts_with(['-', '[', '<']))
                    .collect::<Vec<_>>()
                    .join(" ")
            });
            if let Some(c) = &current {
                out.entry(c.clone()).or_default();
            }
            continue;
        }
        if line.starts_with("# ") {
            current = None;
            continue;
        }
        let Some(c) = &current else { continue };
        let bytes = line.as_bytes();
        let mut i = 0;
        while let Some(at) = line[i..].find("--") {
            let start = i + at;
            let before_ok = start == 0
                || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'-');
            let mut end = start + 2;
            while end < bytes.len() && (bytes[end].is_ascii_alphanumeric() || bytes[end] == b'-') {
                end += 1;
            }
            if before_ok && end > start + 2 && bytes[start + 2].is_ascii_lowercase() {
                out.get_mut(c).unwrap().push(line[start..end].to_string());
            }
            i = end.max(start + 2);
        }
    }
    out
}

#[test]
fn every_flag_in_docs_cli_exists_and_every_command_is_documented() {
    let doc_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cli.md");
    let doc = std::fs::read_to_string(&doc_path).expect("docs/cli.md exists");
    let documented = sections(&doc);

    // Every user command (not the roles `rover up` spawns) has a section, and so does
    // every subcommand of a command group such as `rover bench`.
    let mut wanted = Vec::new();
    for (name, text) in commands(&rover_help(&[])) {
        if text.starts_with("Role:") {
            continue;
        }
        let subs = commands(&rover_help(&[&name]));
        if subs.is_empty() {
            wanted.push(name);
        } else {
            wanted.extend(subs.into_iter().map(|(s, _)| format!("{name} {s}")));
        }
    }
    let missing: Vec<_> = wanted
        .iter()
        .filter(|c| !documented.contains_key(*c))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/cli.md has no section for: {missing:?}"
    );

    // Every flag a section names is in that command's --help.
    let mut unknown = Vec::new();
    for (cmd, flags) in &documented {
        let args: Vec<&str> = cmd.split_whitespace().collect();
        let help = rover_help(&args);
        for f in flags {
            let known = help
                .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
                .any(|w| w == f);
            if !known && f != "--help" {
                unknown.push(format!("rover {cmd}: {f}"));
            }
        }
    }
    assert!(
        unknown.is_empty(),
        "docs/cli.md names flags the binary does not have: {unknown:?}"
    );
    assert!(
        documented.len() >= 8,
        "docs/cli.md documents too few commands: {documented:?}"
    );
}

/// Repository paths named in `code` spans of README.md and docs/*.md.
fn named_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, span) in text.split('`').enumerate() {
        if i % 2 == 0 {
            continue;
        }
        let s = span.trim();
        let looks_like_path = s.contains('/')
            && !s.contains(char::is_whitespace)
            && s.chars()
                .all(|c| c.is_ascii_alphanumeric() || "_.-/*".contains(c))
            && s.split('/').next().is_some_and(|first| {
                // Placeholders (`RUN_DIR/summary.json`) and build outputs are not
                // files of the repository.
                !first.is_empty()
                    && !first.chars().all(|c| c.is_ascii_uppercase() || c == '_')
                    && !["target", "runs", "rover", "tmp"].contains(&first)
            })
            && (s.ends_with('/') || s.rsplit('/').next().is_some_and(|last| last.contains('.')));
        if looks_like_path {
            out.push(s.trim_end_matches('/').to_string());
        }
    }
    out
}

#[test]
fn every_file_the_docs_name_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut docs = vec![root.join("README.md")];
    for e in std::fs::read_dir(root.join("docs")).expect("docs/ exists") {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            docs.push(p);
        }
    }
    let mut missing = Vec::new();
    let mut checked = 0;
    for d in &docs {
        let text = std::fs::read_to_string(d).unwrap();
        for p in named_paths(&text) {
            checked += 1;
            let ok = if p.contains('*') {
                // `missions/ext-*.toml`: at least one file matches.
                let (dir, pat) = p.rsplit_once('/').unwrap();
                let (pre, post) = pat.split_once('*').unwrap();
                std::fs::read_dir(root.join(dir)).is_ok_and(|rd| {
                    rd.flatten().any(|e| {
                        let n = e.file_name().to_string_lossy().into_owned();
                        n.starts_with(pre) && n.ends_with(post)
                    })
                })
            } else {
                root.join(&p).exists()
            };
            if !ok {
                missing.push(format!("{}: {p}", d.strip_prefix(root).unwrap().display()));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "the docs name files that do not exist: {missing:#?}"
    );
    assert!(
        checked >= 20,
        "too few paths checked ({checked}): is the span parser right?"
    );
}
