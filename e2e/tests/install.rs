//! `make install`'s own step run into a scratch prefix with the test build's programs: every
//! program lands in `bin/` with a manual page and bash, zsh and fish completions that the
//! program made from its own flag definitions; and every option of every program (and of
//! every subcommand) has a description in `--help`.

use std::path::Path;

use gyrotest::{programs, scratch, shell, workspace_bin};

#[test]
fn install_puts_programs_man_pages_and_completions_under_the_prefix() {
    let prefix = scratch("install");
    let bin_dir = workspace_bin("gyro-apply").parent().unwrap().to_path_buf();
    let out = shell(&format!(
        "make -s install-bins BIN_DIR={} PREFIX={}",
        bin_dir.display(),
        prefix.display()
    ));
    out.success();
    assert!(programs().len() >= 11, "{:?}", programs());
    let has_man = shell("command -v man").code == Some(0);
    for p in programs() {
        let exe = prefix.join("bin").join(&p);
        assert!(exe.is_file(), "{}", exe.display());
        let man = std::fs::read_to_string(prefix.join(format!("share/man/man1/{p}.1"))).unwrap();
        assert!(
            man.starts_with(".ie") || man.contains(".TH"),
            "{p}: {}",
            &man[..80.min(man.len())]
        );
        assert!(man.contains(&p), "{p}: the page names its program");
        // Every long option of --help is in the page (roff writes a dash as \-).
        let help = shell(&format!("{} --help", exe.display()));
        help.success();
        for flag in long_options(&help.stdout) {
            assert!(
                man.contains(&flag.replace('-', "\\-")),
                "{p}: {flag} is not in the man page"
            );
        }
        if has_man {
            shell(&format!(
                "MANWIDTH=80 man -l {} > /dev/null",
                prefix.join(format!("share/man/man1/{p}.1")).display()
            ))
            .success();
        }
        let bash = prefix.join(format!("share/bash-completion/completions/{p}"));
        shell(&format!("bash -n {}", bash.display())).success();
        assert!(std::fs::read_to_string(&bash).unwrap().contains("complete"));
        for f in [
            format!("share/zsh/site-functions/_{p}"),
            format!("share/fish/vendor_completions.d/{p}.fish"),
        ] {
            let text = std::fs::read_to_string(prefix.join(&f)).unwrap();
            assert!(text.contains(&p), "{f}");
        }
    }
    assert!(Path::new(&prefix.join("share/man/man1/gyro-fitk.1")).exists());
}

/// The long options (`--name`) that a `--help` text lists, in its option lines.
fn long_options(help: &str) -> Vec<String> {
    help.lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t
                .strip_prefix('-')
                .filter(|r| !r.starts_with('-'))
                .map_or(t, |r| r.split_once(", ").map_or(t, |(_, rest)| rest));
            let name = t.strip_prefix("--")?;
            let end = name
                .find(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
                .unwrap_or(name.len());
            Some(format!("--{}", &name[..end]))
        })
        .filter(|f| f != "--")
        .collect()
}

/// The option lines of a long `--help` that have no description: an option line whose text
/// after the flag is empty and whose next line is not an indented description.
fn undescribed(help: &str) -> Vec<String> {
    let lines: Vec<&str> = help.lines().collect();
    let mut missing = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let indent = l.len() - t.len();
        // Clap indents an option line by two (a short flag) or six (a long one alone);
        // description lines, which may also begin with a flag's name, sit further in.
        let flag =
            t.starts_with("--") || (t.starts_with('-') && t.len() > 1 && t.as_bytes()[1] != b' ');
        if !flag || indent > 6 {
            continue;
        }
        // Clap puts the description two spaces or more after the flag, or on the lines below,
        // indented further.
        let inline = t
            .split_once("  ")
            .is_some_and(|(_, d)| !d.trim().is_empty());
        let below = lines.get(i + 1).is_some_and(|n| {
            let nt = n.trim_start();
            !nt.is_empty() && n.len() - nt.len() > indent && !nt.starts_with('-')
        });
        if !inline && !below {
            missing.push(t.to_string());
        }
    }
    missing
}

#[test]
fn every_option_of_every_program_is_described() {
    let mut commands: Vec<(String, Vec<&str>)> =
        programs().into_iter().map(|p| (p, Vec::new())).collect();
    for sub in ["serve", "record", "handheld", "static"] {
        commands.push(("gyro-sim".into(), vec![sub]));
    }
    for sub in ["rate-test", "multi-position", "thermal", "known-angle"] {
        commands.push(("gyro-fitk".into(), vec![sub]));
    }
    let mut missing = Vec::new();
    for (p, sub) in &commands {
        let exe = workspace_bin(p);
        let mut line = exe.display().to_string();
        for s in sub {
            line.push(' ');
            line.push_str(s);
        }
        let out = shell(&format!("{line} --help"));
        out.success();
        let options = out
            .stdout
            .split_once("Options:")
            .map_or("", |(_, rest)| rest)
            .split("\nExample")
            .next()
            .unwrap_or("");
        for flag in undescribed(options) {
            missing.push(format!("{p} {}: {flag}", sub.join(" ")));
        }
        // The help ends with an example.
        if !out.stdout.contains("Example") {
            missing.push(format!("{p} {}: no example in --help", sub.join(" ")));
        }
    }
    assert!(
        missing.is_empty(),
        "options without a description, or help without an example:\n{}",
        missing.join("\n")
    );
}

/// The names retired for one flag vocabulary (contract section 6): none is a visible option
/// any more, and each still works for this version, with a warning that names its successor.
#[test]
fn retired_flag_names_are_hidden_and_still_work_with_a_warning() {
    let dir = scratch("retired");
    let d = dir.display();
    let rest = format!("{d}/rest.csv");
    shell(&format!(
        "gyro-sim static --config testdata/sim/paper.toml --duration 20 > {rest}"
    ))
    .success();
    // (program and subcommand, old name, new name, a run with the old name)
    let cases = [
        ("gyro-allan", "unit", "gyro-unit", format!("gyro-allan --unit counts {rest}")),
        (
            "gyro-apply",
            "input-unit",
            "gyro-unit",
            "gyro-apply --cal testdata/cal/paper-eq2.json --input-unit counts testdata/golden/apply-eq2/input.csv".to_string(),
        ),
        (
            "gyro-fitk",
            "input-unit",
            "gyro-unit",
            "gyro-fitk --events testdata/golden/sim-rate-test/events.ndjson --input-unit counts testdata/golden/sim-rate-test/raw.csv".to_string(),
        ),
        (
            "gyro-fitk known-angle",
            "rate-hz",
            "sample-rate-hz",
            "gyro-fitk known-angle --rate-hz 204.8 testdata/imucal/sessionA.csv".to_string(),
        ),
        (
            "gyro-attitude",
            "rate-hz",
            "sample-rate-hz",
            format!("gyro-attitude --init-s 2 --rate-hz 200 {rest}"),
        ),
        (
            "gyro-sim static",
            "seconds",
            "duration",
            "gyro-sim static --config testdata/sim/paper.toml --seconds 1".to_string(),
        ),
        (
            "gyro-sim record",
            "rest-s",
            "idle-s",
            format!(
                "gyro-sim record --config testdata/sim/paper.toml --plan testdata/sim/table1-plan-fast.toml --rest-s 1 --out {d}/run"
            ),
        ),
    ];
    for (program, old, new, line) in &cases {
        let help = shell(&format!("{program} --help"));
        help.success();
        assert!(
            !long_options(&help.stdout).contains(&format!("--{old}")),
            "{program}: --{old} is still shown in --help"
        );
        assert!(
            long_options(&help.stdout).contains(&format!("--{new}")),
            "{program}: --{new} is not in --help"
        );
        let out = shell(&format!("{line} > /dev/null"));
        assert_eq!(out.code, Some(0), "{line}: {}", out.stderr);
        assert!(
            out.stderr.contains(&format!("--{old} is now --{new}")),
            "{line}: no warning: {}",
            out.stderr
        );
    }
    // gyro-sim handheld keeps --rest-s, with its own meaning (each rest): no warning there.
    let out = shell(&format!(
        "gyro-sim handheld --config testdata/sim/handheld.toml --turns 2 --rest-s 3 --out {d}/session"
    ));
    out.success();
    assert!(!out.stderr.contains("is now"), "{}", out.stderr);
}
