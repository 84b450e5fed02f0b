//! The rules of the house, checked on the source tree: the libraries' functions stay short,
//! one crate defines the colours, the records crate's modules form a chain, and the
//! algorithms crate neither touches files nor depends on the command line's crates.
#![allow(clippy::unwrap_used, reason = "a test fails loudly")]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Every `.rs` file under DIR, tests and test folders left out.
fn sources(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if name != "tests" && name != "target" {
                    todo.push(p);
                }
            } else if name.ends_with(".rs") && name != "tests.rs" {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The lines of a source file before its test module, with string and character literals
/// and line comments blanked, so that braces can be counted.
fn code_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        if line.starts_with("#[cfg(test)]") {
            break;
        }
        let mut kept = String::with_capacity(line.len());
        let mut chars = line.chars().peekable();
        let mut in_str = false;
        while let Some(c) = chars.next() {
            if in_str {
                match c {
                    '\\' => {
                        chars.next();
                    }
                    '"' => in_str = false,
                    _ => {}
                }
                continue;
            }
            match c {
                '"' => in_str = true,
                '/' if chars.peek() == Some(&'/') => break,
                '\'' => {
                    // A character literal ('{', '\n'), not a lifetime ('a).
                    let rest: String = chars.clone().take(3).collect();
                    if let Some(tail) = rest.strip_prefix('\\') {
                        if let Some(end) = tail.find('\'') {
                            for _ in 0..end + 2 {
                                chars.next();
                            }
                        }
                    } else if rest.chars().nth(1) == Some('\'') {
                        chars.next();
                        chars.next();
                    }
                }
                _ => kept.push(c),
            }
        }
        out.push(kept);
    }
    out
}

/// (lines, name, first line) of every function with a body in LINES.
fn functions(lines: &[String]) -> Vec<(usize, String, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let words: Vec<&str> = lines[i].split_whitespace().collect();
        let Some(at) = words.iter().position(|w| *w == "fn") else {
            i += 1;
            continue;
        };
        let name: String = words
            .get(at + 1)
            .map(|w| {
                w.chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect()
            })
            .unwrap_or_default();
        // Braces for the body; brackets and parentheses so that a `;` inside the signature
        // (an array type) is not taken for the end of a declaration.
        let (mut depth, mut nest, mut opened, mut j) = (0i32, 0i32, false, i);
        'scan: while j < lines.len() {
            for c in lines[j].chars() {
                match c {
                    '{' => {
                        depth += 1;
                        opened = true;
                    }
                    '}' => depth -= 1,
                    '(' | '[' => nest += 1,
                    ')' | ']' => nest -= 1,
                    ';' if !opened && depth == 0 && nest == 0 => break 'scan,
                    _ => {}
                }
                if opened && depth == 0 {
                    break 'scan;
                }
            }
            j += 1;
        }
        if opened {
            out.push((j - i + 1, name, i + 1));
            i = j + 1;
        } else {
            i += 1;
        }
    }
    out
}

#[test]
fn no_function_in_the_libraries_is_longer_than_80_lines() {
    // 80 lines is a screen and a half: a function longer than that does several things, and
    // each deserves a name.
    let mut long = Vec::new();
    for file in sources(&root().join("lib")) {
        let text = std::fs::read_to_string(&file).unwrap();
        for (n, name, line) in functions(&code_lines(&text)) {
            if n > 80 {
                long.push(format!(
                    "{}:{line} {name}: {n} lines",
                    file.strip_prefix(root()).unwrap().display()
                ));
            }
        }
    }
    assert!(
        long.is_empty(),
        "functions over 80 lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_function_counter_counts_what_a_reader_counts() {
    // The counter itself, on a function whose braces hide in literals and comments.
    let text = "fn a() {\n    let s = \"{{\";\n    let c = '{';\n    // }\n}\nfn b();\nfn c<'x>(v: &'x str) {\n}\nfn d(\n    b: [u8; 4],\n) {\n}\n";
    let found = functions(&code_lines(text));
    assert_eq!(
        found,
        vec![
            (5, "a".to_string(), 1),
            (2, "c".to_string(), 7),
            (4, "d".to_string(), 9)
        ]
    );
}

#[test]
fn colours_are_defined_in_the_plot_crate_alone() {
    let mut found = Vec::new();
    for dir in ["lib", "bins"] {
        for file in sources(&root().join(dir)) {
            let text = std::fs::read_to_string(&file).unwrap();
            if text.contains("RGBColor(") && !file.starts_with(root().join("lib/plot")) {
                found.push(file.display().to_string());
            }
        }
    }
    assert!(
        found.is_empty(),
        "colours defined outside lib/plot: {found:?}"
    );
}

#[test]
fn the_records_crate_modules_form_a_chain() {
    // Each module may use only modules below it: a circle would show as a module that both
    // uses and is used by another, directly or through others.
    let dir = root().join("lib/records/src");
    let mut uses: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for file in sources(&dir) {
        let module = file.file_stem().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(&file).unwrap();
        let mut targets: Vec<String> = code_lines(&text)
            .iter()
            .filter_map(|l| l.trim_start().strip_prefix("use crate::"))
            .map(|rest| {
                rest.chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect::<String>()
            })
            .filter(|t| !t.is_empty() && *t != module)
            .collect();
        targets.sort();
        targets.dedup();
        uses.insert(module, targets);
    }
    assert!(uses.len() >= 5, "the modules were found: {uses:?}");
    // Each type keeps its fields to its own module, behind methods.
    for file in sources(&dir) {
        let text = std::fs::read_to_string(&file).unwrap();
        for (i, line) in code_lines(&text).iter().enumerate() {
            let t = line.trim_start();
            let field = t.strip_prefix("pub(crate) ").is_some_and(|rest| {
                rest.split_once(':').is_some_and(|(name, _)| {
                    !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c == '_')
                })
            });
            assert!(
                !field,
                "{}:{}: a field open to the crate: {t}",
                file.display(),
                i + 1
            );
        }
    }
    // Depth-first search for a cycle.
    fn visit<'a>(
        m: &'a str,
        uses: &'a BTreeMap<String, Vec<String>>,
        path: &mut Vec<&'a str>,
        done: &mut Vec<&'a str>,
    ) -> Option<String> {
        if let Some(at) = path.iter().position(|p| *p == m) {
            return Some(path[at..].join(" -> ") + " -> " + m);
        }
        if done.contains(&m) {
            return None;
        }
        path.push(m);
        for t in uses.get(m).map(Vec::as_slice).unwrap_or_default() {
            if let Some(c) = visit(t, uses, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.push(m);
        None
    }
    let mut done = Vec::new();
    for m in uses.keys() {
        if let Some(cycle) = visit(m, &uses, &mut Vec::new(), &mut done) {
            panic!("the records modules use each other in a circle: {cycle}");
        }
    }
}

#[test]
fn the_algorithms_crate_touches_no_file_and_has_no_command_line() {
    let mut found = Vec::new();
    for file in sources(&root().join("lib/gyrocal/src")) {
        let text = std::fs::read_to_string(&file).unwrap();
        for (i, line) in code_lines(&text).iter().enumerate() {
            for what in [
                "std::fs",
                "File::open",
                "File::create",
                "stdout()",
                "stdin()",
                "println!",
                "eprintln!",
            ] {
                if line.contains(what) {
                    found.push(format!("{}:{}: {what}", file.display(), i + 1));
                }
            }
        }
    }
    assert!(
        found.is_empty(),
        "file or terminal access in lib/gyrocal:\n{}",
        found.join("\n")
    );
    let manifest = std::fs::read_to_string(root().join("lib/gyrocal/Cargo.toml")).unwrap();
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .unwrap()
        .split("\n[")
        .next()
        .unwrap();
    for heavy in [
        "clap",
        "indicatif",
        "polars",
        "plotters",
        "csv",
        "gyrocal-cli",
        "gyrocal-records",
    ] {
        assert!(
            !deps.lines().any(|l| l.trim_start().starts_with(heavy)),
            "lib/gyrocal depends on {heavy}"
        );
    }
}
