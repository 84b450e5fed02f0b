//! The README's examples run as written. Every fenced `sh` block that needs nothing
//! but the programs and `testdata/` (no `make`, `cargo`, serial device or `cd`) is run by bash
//! in a scratch folder where `testdata` is the repository's, with the workspace's programs
//! first on PATH; each must exit 0.

use gyrotest::{repo_root, scratch, shell};

/// The fenced `sh` blocks of the README, with the line each starts on.
fn sh_blocks(text: &str) -> Vec<(usize, String)> {
    let mut blocks = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (i, line) in text.lines().enumerate() {
        match (&mut current, line.trim_end()) {
            (None, "```sh") => current = Some((i + 2, String::new())),
            (Some(_), "```") => blocks.extend(current.take()),
            (Some((_, body)), l) => {
                body.push_str(l);
                body.push('\n');
            }
            _ => {}
        }
    }
    blocks
}

/// A block that needs more than the programs and testdata/: builds, fuzzing, devices.
fn needs_more(block: &str) -> bool {
    block.lines().any(|l| {
        let l = l.trim_start();
        l.starts_with("make ") || l.starts_with("cargo ") || l.starts_with("cd ")
    }) || block.contains("/dev/")
}

#[test]
fn every_example_that_needs_only_testdata_runs() {
    let text = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    let blocks = sh_blocks(&text);
    let runnable: Vec<_> = blocks.iter().filter(|(_, b)| !needs_more(b)).collect();
    // The page has examples of the calibration, the known-angle, multi-position and thermal
    // modes at least: a parser that found none would pass vacuously.
    assert!(
        runnable.len() >= 4,
        "found {} runnable blocks",
        runnable.len()
    );
    for (line, block) in runnable {
        let dir = scratch("readme");
        std::os::unix::fs::symlink(repo_root().join("testdata"), dir.join("testdata")).unwrap();
        let out = shell(&format!("set -e\ncd {}\n{block}", dir.display()));
        assert_eq!(
            out.code,
            Some(0),
            "README.md:{line}: the example failed\n{block}\n{}",
            out.stderr
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
