//! The README is followed as a newcomer would follow it: its Install command, run in a fresh
//! clone of the repository into a scratch prefix, then every example, in the order of the
//! page, with the installed programs first on PATH. An example is a fenced `sh` block or an
//! inline code span that starts with one of the programs; those that need more than the
//! programs and `testdata/` (a build, a serial device) are left out. Each must exit 0.
//!
//! The install runs the Makefile's own recipe with the compiler step made a no-op
//! (`CARGO=true`) and the release folder pointed at this test build's programs: the same
//! programs, manual pages and completions land where the README says, without a second
//! release build of the workspace inside the test.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::Path;

use gyrotest::{programs, repo_root, scratch, shell, workspace_bin};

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

/// The inline code spans outside fenced blocks that start with a program's name and a space:
/// the commands the prose gives, with their line.
fn inline_commands(text: &str, programs: &[String]) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    let mut fenced = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        // Spans are the odd pieces between backticks (the README uses single backticks).
        for span in line.split('`').skip(1).step_by(2) {
            let first = span.split(' ').next().unwrap_or("");
            if span.contains(' ') && programs.iter().any(|p| p == first) {
                found.push((i + 1, span.replace("\\|", "|")));
            }
        }
    }
    found
}

/// An example that needs more than the programs and testdata/: builds, devices.
fn needs_more(block: &str) -> bool {
    block.lines().any(|l| {
        let l = l.trim_start();
        l.starts_with("make ") || l.starts_with("cargo ") || l.starts_with("cd ")
    }) || block.contains("/dev/")
}

/// The README's Install command, run in a fresh clone: returns the prefix it installed into.
fn install_as_the_readme_says(readme: &str) -> std::path::PathBuf {
    let install = sh_blocks(readme)
        .into_iter()
        .find_map(|(_, b)| {
            b.lines()
                .find(|l| l.starts_with("make install"))
                .map(str::to_string)
        })
        .expect("the README has an install command");
    assert!(
        install.starts_with("make install PREFIX=~/.local"),
        "the Install section's command: {install}"
    );
    let dir = scratch("readme-install");
    let prefix = dir.join("prefix");
    let clone = dir.join("clone");
    let source = if shell("git rev-parse --is-inside-work-tree").code == Some(0) {
        shell(&format!("git clone -q . {}", clone.display())).success();
        clone
    } else {
        // Not a git checkout (a source archive): the tree itself stands for the clone.
        repo_root()
    };
    let bin_dir = workspace_bin("gyro-apply").parent().unwrap().to_path_buf();
    let command = install.replace("~/.local", &prefix.display().to_string());
    shell(&format!(
        "cd {} && {command} CARGO=true RELEASE_BIN={} > /dev/null",
        source.display(),
        bin_dir.display()
    ))
    .success();
    prefix
}

#[test]
fn a_newcomer_installs_and_every_example_runs_as_written() {
    let readme = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    assert!(
        readme.lines().count() <= 250,
        "the README is a page, at most 250 lines"
    );
    let prefix = install_as_the_readme_says(&readme);
    for p in programs() {
        assert!(prefix.join("bin").join(&p).is_file(), "{p} installed");
    }
    let man = prefix.join("share/man/man1/gyro-fitk.1");
    assert!(man.is_file(), "man gyro-fitk finds {}", man.display());
    if shell("command -v man").code == Some(0) {
        shell(&format!("MANWIDTH=80 man -l {} > /dev/null", man.display())).success();
    }
    assert!(Path::new(&prefix.join("share/bash-completion/completions/gyro-fitk")).is_file());

    let programs = programs();
    let blocks: Vec<_> = sh_blocks(&readme)
        .into_iter()
        .filter(|(_, b)| !needs_more(b))
        .collect();
    let inline: Vec<_> = inline_commands(&readme, &programs)
        .into_iter()
        .filter(|(_, c)| !needs_more(c))
        .collect();
    // A quick start for the rate table, the hand-held rests, the magnetometer, noise and
    // temperature, and a ROS recording: a parser that found fewer would pass vacuously.
    assert!(blocks.len() >= 5, "found {} runnable blocks", blocks.len());

    let work = scratch("readme-examples");
    std::os::unix::fs::symlink(repo_root().join("testdata"), work.join("testdata")).unwrap();
    for (line, example) in blocks.iter().chain(&inline) {
        let out = shell(&format!(
            "set -e\nexport PATH={}:$PATH\ncd {}\n{example}",
            prefix.join("bin").display(),
            work.display()
        ));
        assert_eq!(
            out.code,
            Some(0),
            "README.md:{line}: the example failed\n{example}\n{}",
            out.stderr
        );
    }
    let _ = std::fs::remove_dir_all(&work);
}

#[test]
fn the_inline_commands_are_found() {
    let text = "Run `gyro-fitk --help` or `gyro-apply`, not `make demo`.\n```sh\ngyro-x a\n```\n";
    let programs = vec!["gyro-fitk".to_string(), "gyro-apply".to_string()];
    assert_eq!(
        inline_commands(text, &programs),
        vec![(1, "gyro-fitk --help".to_string())]
    );
}
