//! The map of ARCHITECTURE.md, kept true: every path into the core from a core file names a
//! group at or below its own (the layering rule), the core never names the GUI crates, the
//! renderer never names the core or the app, and ARCHITECTURE.md lists the groups in the order
//! this test enforces. Reads the source text (the `use` lines and every inline
//! `crate::core::…` path outside comments); no dependency needed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The core's groups from the bottom up; a file may name groups of its rank or lower.
const GROUPS: [(&str, usize); 9] = [
    ("error", 0),
    ("files", 0),
    ("config", 1),
    ("numerics", 2),
    ("model", 3),
    ("verify", 4),
    ("sim", 5),
    ("design", 6),
    ("analysis", 7),
];

const GUI_CRATES: [&str; 5] = ["egui", "egui_wgpu", "egui_winit", "wgpu", "winit"];

fn rank(group: &str) -> Option<usize> {
    GROUPS.iter().find(|(g, _)| *g == group).map(|(_, r)| *r)
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("a source directory") {
        let path = entry.expect("an entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The code of a file without its comments (line comments, doc comments, and block comments),
/// keeping string literals as they are: a path in a comment or a doc link is not an import.
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let b = text.as_bytes();
    let (mut i, mut depth, mut in_str) = (0, 0usize, false);
    while i < b.len() {
        if depth > 0 {
            if b[i..].starts_with(b"*/") {
                depth -= 1;
                i += 2;
            } else if b[i..].starts_with(b"/*") {
                depth += 1;
                i += 2;
            } else {
                if b[i] == b'\n' {
                    out.push('\n');
                }
                i += 1;
            }
            continue;
        }
        if in_str {
            if b[i] == b'\\' && i + 1 < b.len() {
                out.push(b[i] as char);
                out.push(b[i + 1] as char);
                i += 2;
                continue;
            }
            if b[i] == b'"' {
                in_str = false;
            }
            out.push(b[i] as char);
            i += 1;
            continue;
        }
        if b[i..].starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        if b[i..].starts_with(b"/*") {
            depth = 1;
            i += 2;
            continue;
        }
        if b[i] == b'"' {
            in_str = true;
        }
        // Character literals such as '"' would open a string: skip them whole.
        if b[i] == b'\'' && i + 2 < b.len() && b[i + 2] == b'\'' {
            out.push_str("' '");
            i += 3;
            continue;
        }
        out.push(b[i] as char);
        i += 1;
    }
    out
}

/// The groups of the core a piece of code names (`crate::core::G`, or `super::…` climbing out
/// of a group is not used in this crate, so only absolute paths count).
fn core_groups_named(code: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (line_no, line) in code.lines().enumerate() {
        let mut rest = line;
        while let Some(at) = rest.find("crate::core::") {
            let tail = &rest[at + "crate::core::".len()..];
            let name: String = tail
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            found.push((line_no + 1, name));
            rest = tail;
        }
        // A grouped import: `use crate::core::{a, b}`.
        if let Some(at) = line.find("crate::core::{") {
            for part in line[at + "crate::core::{".len()..].split([',', '}']) {
                let name = part.trim().split("::").next().unwrap_or("").to_string();
                if !name.is_empty() {
                    found.push((line_no + 1, name));
                }
            }
        }
    }
    found
}

/// The core group a file belongs to: `src/core/<group>/…` or `src/core/<group>.rs`.
fn group_of(path: &Path, core: &Path) -> Option<String> {
    let rel = path.strip_prefix(core).ok()?;
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .into_owned();
    Some(first.trim_end_matches(".rs").to_string())
}

#[test]
fn the_core_imports_only_down_the_layers() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let core = root.join("src/core");
    let mut files = Vec::new();
    rust_files(&core, &mut files);
    assert!(files.len() > 30, "the core's files were not found");
    let mut violations = Vec::new();
    let mut seen_groups = BTreeMap::new();
    for path in &files {
        let Some(group) = group_of(path, &core) else {
            continue;
        };
        if group == "mod" {
            continue;
        }
        let own = rank(&group).unwrap_or_else(|| {
            panic!(
                "{}: group `{group}` is not in the map (tests/architecture.rs, ARCHITECTURE.md)",
                path.display()
            )
        });
        *seen_groups.entry(group.clone()).or_insert(0) += 1;
        let code = code_of(&std::fs::read_to_string(path).expect("readable"));
        for (line, named) in core_groups_named(&code) {
            match rank(&named) {
                Some(r) if r <= own => {}
                Some(_) => violations.push(format!(
                    "{}:{line}: `{group}` names `{named}`, a group above it",
                    path.strip_prefix(root).unwrap_or(path).display()
                )),
                None => violations.push(format!(
                    "{}:{line}: `crate::core::{named}` is not a group of the map",
                    path.strip_prefix(root).unwrap_or(path).display()
                )),
            }
        }
        for krate in GUI_CRATES.iter().chain(&["crate::app", "crate::render"]) {
            let needle = format!("{krate}::");
            if code
                .lines()
                .any(|l| l.contains(&needle) && !l.contains(&format!("_{needle}")))
            {
                violations.push(format!(
                    "{}: the core names `{krate}`",
                    path.strip_prefix(root).unwrap_or(path).display()
                ));
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
    for (g, _) in GROUPS {
        assert!(seen_groups.contains_key(g), "group `{g}` has no file");
    }
}

#[test]
fn the_renderer_names_neither_the_core_nor_the_app() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    rust_files(&root.join("src/render"), &mut files);
    assert!(!files.is_empty());
    for path in &files {
        let code = code_of(&std::fs::read_to_string(path).expect("readable"));
        for needle in ["crate::core", "crate::app"] {
            assert!(!code.contains(needle), "{} names {needle}", path.display());
        }
    }
}

#[test]
fn the_map_lists_the_groups_in_the_enforced_order() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let map = std::fs::read_to_string(root.join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    let line = map
        .lines()
        .find(|l| l.contains("→") && l.contains("numerics") && l.contains("analysis"))
        .expect("the layering line of ARCHITECTURE.md");
    let listed: Vec<&str> = line
        .split(['→', ','])
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
    let mut expected: Vec<(&str, usize)> = GROUPS.to_vec();
    expected.sort_by_key(|(_, r)| *r);
    let ranks: Vec<usize> = listed
        .iter()
        .map(|g| rank(g).unwrap_or_else(|| panic!("`{g}` in ARCHITECTURE.md is not a group")))
        .collect();
    assert!(
        ranks.windows(2).all(|w| w[0] <= w[1]),
        "ARCHITECTURE.md's order {listed:?} is not the enforced one"
    );
    assert_eq!(listed.len(), GROUPS.len(), "{listed:?}");
}

#[test]
fn the_comment_stripper_keeps_code_and_drops_comments() {
    let code = code_of(
        "use crate::core::model; // crate::core::analysis\n/* crate::core::app */ let s = \"//x\";\n/// [`crate::core::design`]\nlet c = '\"'; crate::core::verify::x();",
    );
    let named: Vec<String> = core_groups_named(&code).into_iter().map(|x| x.1).collect();
    assert_eq!(named, ["model", "verify"]);
    assert!(code.contains("\"//x\""));
}
