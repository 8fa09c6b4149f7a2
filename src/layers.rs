//! The crate's layers, checked: which folder of `src/` may use which (the README's table of
//! *Invariants* says the same, and a test holds the two together).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Each folder of `src/` and the folders its code may name (`crate::FOLDER`): a folder uses
/// only folders listed before it, so there is no cycle between them.
pub(crate) const LAYERS: &[(&str, &[&str])] = &[
    ("util", &[]),
    ("syntax", &[]),
    ("host", &[]),
    ("data", &["util"]),
    ("ir", &["syntax"]),
    ("calc", &["util", "syntax", "ir", "host"]),
    ("jit", &["util", "syntax", "ir", "host", "calc"]),
    ("transform", &["util", "syntax", "ir", "calc"]),
    ("lint", &["util", "syntax", "ir", "host", "calc"]),
    ("rcalc", &["util", "syntax", "ir", "host", "calc", "jit"]),
    (
        "material",
        &[
            "util", "syntax", "ir", "host", "calc", "jit", "data", "lint",
        ],
    ),
    (
        "fit",
        &[
            "util",
            "syntax",
            "ir",
            "host",
            "calc",
            "jit",
            "transform",
            "data",
            "material",
        ],
    ),
    (
        "cli",
        &[
            "util",
            "syntax",
            "ir",
            "host",
            "calc",
            "jit",
            "transform",
            "data",
            "material",
            "fit",
            "lint",
            "rcalc",
        ],
    ),
];

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("src/ is readable") {
        let path = entry.expect("src/ is readable").path();
        if path.is_dir() {
            files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The code of a file without comments and without its unit tests (which may use anything).
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]\nmod tests").next().unwrap_or(text);
    text.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level modules a piece of code names as `crate::NAME` or `crate::{NAME, ...}`.
fn named(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut start = true;
            for (k, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => start = true,
                    c if c.is_whitespace() => {}
                    _ if start && depth == 0 => {
                        out.insert(ident(&group[k..]));
                        start = false;
                    }
                    _ => {}
                }
            }
        } else {
            out.insert(ident(rest));
        }
    }
    out
}

#[test]
fn every_folder_uses_only_the_folders_below_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    files(&src, &mut all);
    all.sort();
    let folders: BTreeSet<&str> = LAYERS.iter().map(|l| l.0).collect();
    let mut wrong = Vec::new();
    for path in &all {
        let rel = path.strip_prefix(&src).expect("under src/");
        let mut parts = rel.components();
        let first = parts.next().expect("a path").as_os_str().to_string_lossy();
        if parts.next().is_none() {
            continue; // lib.rs, main.rs and this file see everything
        }
        let Some(&(folder, allowed)) = LAYERS.iter().find(|l| l.0 == first) else {
            wrong.push(format!(
                "{}: folder {first} is not in LAYERS",
                rel.display()
            ));
            continue;
        };
        let text = std::fs::read_to_string(path).expect("readable source");
        for name in named(&code(&text)) {
            if name != folder && folders.contains(name.as_str()) && !allowed.contains(&&*name) {
                wrong.push(format!("{}: {folder} uses {name}", rel.display()));
            }
        }
    }
    assert!(wrong.is_empty(), "layering broken:\n{}", wrong.join("\n"));
}

/// The longest a source file may be (the README's code map promises files a reader can take in).
const MAX_FILE_LINES: usize = 800;

#[test]
fn no_source_file_is_over_800_lines() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    files(&src, &mut all);
    let long: Vec<String> = all
        .iter()
        .filter_map(|p| {
            let n = std::fs::read_to_string(p)
                .expect("readable source")
                .lines()
                .count();
            (n > MAX_FILE_LINES).then(|| format!("{}: {n} lines", p.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "files over {MAX_FILE_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn every_folder_is_in_the_table() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(&src).expect("src/ is readable") {
        let path = entry.expect("src/ is readable").path();
        let name = path
            .file_name()
            .expect("a name")
            .to_string_lossy()
            .into_owned();
        if path.is_dir() && !LAYERS.iter().any(|l| l.0 == name) {
            missing.push(name);
        }
    }
    assert!(missing.is_empty(), "folders not in LAYERS: {missing:?}");
}

#[test]
fn the_readme_states_the_same_layers() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md"))
        .expect("README.md is readable");
    let mut stated = Vec::new();
    for line in readme.lines() {
        // | `calc/` | util, syntax, ir, host |
        let Some(rest) = line.strip_prefix("| `") else {
            continue;
        };
        let Some((folder, rest)) = rest.split_once("/` | ") else {
            continue;
        };
        if !LAYERS.iter().any(|l| l.0 == folder) {
            continue;
        }
        let uses: Vec<String> = rest
            .trim_end_matches('|')
            .trim()
            .split(", ")
            .filter(|s| !s.is_empty() && *s != "nothing")
            .map(str::to_owned)
            .collect();
        stated.push((folder.to_owned(), uses));
    }
    let table: Vec<(String, Vec<String>)> = LAYERS
        .iter()
        .map(|(f, u)| ((*f).to_owned(), u.iter().map(|s| (*s).to_owned()).collect()))
        .collect();
    assert_eq!(stated, table, "README's layer table differs from LAYERS");
}

#[test]
fn every_source_file_is_in_the_code_map() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md is readable");
    // The code map's rows: `| `src/...` | what it holds |`, a file or a folder.
    let rows: Vec<&str> = readme
        .lines()
        .filter_map(|l| l.strip_prefix("| `src/")?.split_once('`').map(|(p, _)| p))
        .collect();
    let mut all = Vec::new();
    files(&root.join("src"), &mut all);
    let missing: Vec<String> = all
        .iter()
        .filter_map(|p| {
            let rel = p
                .strip_prefix(root.join("src"))
                .ok()?
                .to_string_lossy()
                .into_owned();
            // (A folder's `mod.rs` that only declares the files beside it goes with them.)
            let folder = rel.strip_suffix("mod.rs");
            let named = rows.iter().any(|r| {
                *r == rel
                    || (r.ends_with('/') && rel.starts_with(r))
                    || folder.is_some_and(|f| !f.is_empty() && r.starts_with(f))
            }) || rel == "main.rs";
            (!named).then_some(rel)
        })
        .collect();
    assert!(
        missing.is_empty(),
        "source files the README's code map does not name: {missing:?}"
    );
}

#[test]
fn brace_groups_and_comments_are_read() {
    let found = named(&code(
        "use crate::{calc::Calc, ir};\n// crate::fit\nlet x = crate::jit::Compiled::outputs;",
    ));
    assert_eq!(
        found.into_iter().collect::<Vec<_>>(),
        vec!["calc", "ir", "jit"]
    );
}
