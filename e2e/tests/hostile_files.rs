//! The programs on files that a trial as a new user found them to mishandle: a test per class,
//! each with the fixed behaviour (contract section 7). The rate test is the golden case
//! testdata/golden/sim-rate-test, as `G` below; the ROS readers' classes are gyro-bag's
//! `tests/hostile.rs`.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use gyrotest::{repo_root, scratch, shell, shell_limited};
use scraper::{Html, Selector};

const G: &str = "testdata/golden/sim-rate-test";

/// A copy of the golden rate test's raw recording under `name` in a fresh folder.
fn raw_as(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch("hostile");
    let path = dir.join(name);
    std::fs::copy(repo_root().join(G).join("raw.csv"), &path).unwrap();
    (dir, path)
}

fn q(p: &Path) -> String {
    // Single quotes for the shell, with a quote inside written as '\''.
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

// ---------------------------------------------------------------------------------------------
// Texts from outside are shown, never run.

#[test]
fn texts_from_outside_never_become_markup_in_a_certificate() {
    let evil = "x`<img src=x onerror=alert(2)>`<script>alert(1)[a](javascript:alert(3)).csv";
    let (dir, raw) = raw_as(evil);
    let noise = dir.join("noise.json");
    let allan = shell(&format!(
        "gyro-sim static --config testdata/sim/paper.toml --duration 60 | gyro-allan --params {} > /dev/null",
        q(&noise)
    ));
    allan.success();
    // The noise file's own texts, as a hostile file would carry them.
    let mut n: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&noise).unwrap()).unwrap();
    n["source"] = "<img src=y onerror=alert(4)>".into();
    n["unit"] = "deg/s<svg onload=alert(5)>".into();
    std::fs::write(&noise, n.to_string()).unwrap();
    let cert = dir.join("c.html");
    let md = dir.join("c.md");
    let out = shell(&format!(
        "gyro-fitk --events {G}/events.ndjson --trim-s 0.2 --noise {} --report {} --report {} {} > /dev/null",
        q(&noise),
        q(&cert),
        q(&md),
        q(&raw)
    ));
    out.success();
    let known = dir.join("k.html");
    // The known-angle fit puts the input's name into its page too; it may refuse the data,
    // but a page it writes must be as safe.
    let _ = shell(&format!(
        "gyro-fitk known-angle --sample-rate-hz 100 --report {} {}",
        q(&known),
        q(&raw)
    ));
    for page in [cert, known].iter().filter(|p| p.exists()) {
        let html = std::fs::read_to_string(page).unwrap();
        let doc = Html::parse_document(&html);
        for tag in ["img", "script", "a", "iframe", "object"] {
            let sel = Selector::parse(tag).unwrap();
            assert_eq!(
                doc.select(&sel).count(),
                0,
                "a live <{tag}> in {}",
                page.display()
            );
        }
        // Inline SVG figures are the page's own; none may carry an event handler.
        assert!(!html.contains("onerror=") || html.contains("onerror=alert(2)&gt;"));
        for needle in ["onload=alert", "javascript:"] {
            for (i, _) in html.match_indices(needle) {
                let before = &html[..i];
                let open = before.rfind('<').unwrap_or(0);
                let close = before.rfind('>').unwrap_or(0);
                assert!(close >= open, "{needle} inside a tag of {}", page.display());
            }
        }
        let csp = Selector::parse("meta[http-equiv=Content-Security-Policy]").unwrap();
        let policy = doc
            .select(&csp)
            .next()
            .and_then(|m| m.value().attr("content"))
            .expect("a Content-Security-Policy");
        assert!(policy.contains("default-src 'none'"), "{policy}");
        assert!(
            !policy.contains("script-src"),
            "no script source is allowed: {policy}"
        );
        // The texts are there, as text.
        let text: String = doc.root_element().text().collect();
        assert!(
            text.contains("<img src=x onerror=alert(2)>"),
            "the file name is shown"
        );
    }
    // The Markdown report quotes the file name in a code span that holds it whole.
    let md = std::fs::read_to_string(&md).unwrap();
    assert!(
        md.contains(&format!("``{}``", raw.display())),
        "{}",
        &md[..300.min(md.len())]
    );
}

// ---------------------------------------------------------------------------------------------
// Outputs never go over an input, and appear whole or not at all.

#[test]
fn an_output_named_as_an_input_is_refused_and_the_input_kept() {
    let (dir, raw) = raw_as("raw.csv");
    let before = std::fs::read(&raw).unwrap();
    let rest = dir.join("rest.csv");
    shell(&format!(
        "gyro-sim static --config testdata/sim/paper.toml --duration 20 > {}",
        q(&rest)
    ))
    .success();
    let rest_before = std::fs::read(&rest).unwrap();
    let cal = dir.join("c.json");
    std::fs::copy(repo_root().join("testdata/cal/identity.json"), &cal).unwrap();
    let cal_before = std::fs::read(&cal).unwrap();
    for (line, file) in [
        (
            format!(
                "gyro-fitk --events {G}/events.ndjson --report {} {}",
                q(&raw),
                q(&raw)
            ),
            &raw,
        ),
        (
            format!(
                "gyro-fitk --events {G}/events.ndjson --report {} < {}",
                q(&raw),
                q(&raw)
            ),
            &raw,
        ),
        (
            format!("gyro-plot --y gx --out {} {}", q(&raw), q(&raw)),
            &raw,
        ),
        (
            format!("gyro-allan --params {} {}", q(&rest), q(&rest)),
            &rest,
        ),
        (
            format!(
                "gyro-magfit --cal {} --report {} {}",
                q(&cal),
                q(&cal),
                q(&raw)
            ),
            &cal,
        ),
        (
            format!(
                "gyro-apply --cal {} {} > {}",
                q(&cal),
                q(&raw),
                q(&dir.join("link.csv"))
            ),
            &raw,
        ),
    ] {
        if line.contains("link.csv") {
            // A redirection of stdout onto the input, through another name.
            let _ = std::fs::remove_file(dir.join("link.csv"));
            std::fs::hard_link(&raw, dir.join("link.csv")).unwrap();
            // The shell empties the file before the program starts: refused, not processed.
            let out = shell(&line);
            out.fails(2, "never writes over its own input");
            std::fs::write(&raw, &before).unwrap();
            continue;
        }
        shell(&line).fails(2, "never writes over its own input");
        let want = if *file == raw {
            &before
        } else if *file == rest {
            &rest_before
        } else {
            &cal_before
        };
        assert_eq!(&std::fs::read(file).unwrap(), want, "{line}");
    }
}

#[test]
fn a_failed_run_leaves_every_old_report_as_it_was() {
    let dir = scratch("hostile-reports");
    let ok = dir.join("ok.md");
    std::fs::write(&ok, "the old report\n").unwrap();
    let out = shell(&format!(
        "gyro-fitk --events {G}/events.ndjson --report {} --report /nonexistent/x.html {G}/raw.csv",
        q(&ok)
    ));
    out.fails(2, "/nonexistent/x.html");
    assert!(out.stdout.is_empty(), "no calibration: {}", out.stdout);
    assert_eq!(std::fs::read_to_string(&ok).unwrap(), "the old report\n");
    // A file-size limit that stops the page half-way: the old page stays whole.
    let page = dir.join("page.html");
    std::fs::write(&page, "the old page\n").unwrap();
    let out = shell(&format!(
        "ulimit -f 8; gyro-fitk --events {G}/events.ndjson --report {} {G}/raw.csv > /dev/null",
        q(&page)
    ));
    assert_ne!(out.code, Some(0), "{}", out.stderr);
    assert_eq!(std::fs::read_to_string(&page).unwrap(), "the old page\n");
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        left.len(),
        2,
        "no partial file is left beside them: {left:?}"
    );
}

#[test]
fn a_closed_stdout_is_an_error_not_a_silent_loss() {
    let out = shell(&format!(
        "gyro-fitk --events {G}/events.ndjson {G}/raw.csv 1>&-"
    ));
    out.fails(2, "standard output is closed");
    assert!(
        !out.stderr.contains("plateaus from"),
        "no summary of lost work: {}",
        out.stderr
    );
    shell("gyro-apply --cal testdata/cal/identity.json testdata/golden/apply-eq2/input.csv 1>&-")
        .fails(2, "standard output is closed");
}

// ---------------------------------------------------------------------------------------------
// Inputs read once, lines bounded.

#[test]
fn gyro_allan_reads_a_fifo_or_a_process_substitution_once() {
    let out = shell(
        "gyro-allan <(gyro-sim static --config testdata/sim/paper.toml --duration 30) > /dev/null",
    );
    out.success();
    assert!(
        out.stderr.contains("bias instability") || out.stderr.contains("gx"),
        "{}",
        out.stderr
    );
    let dir = scratch("hostile-fifo");
    let fifo = dir.join("in.csv");
    shell(&format!("mkfifo {}", q(&fifo))).success();
    let out = shell(&format!(
        "gyro-sim static --config testdata/sim/paper.toml --duration 30 > {} & gyro-allan {} > /dev/null",
        q(&fifo),
        q(&fifo)
    ));
    out.success();
}

#[test]
fn gyro_allan_on_a_header_alone_says_there_are_no_records() {
    let out = shell("printf 't,gx,gy,gz\\n' | gyro-allan");
    out.fails(1, "no records");
    assert!(!out.stderr.contains("--tau0"), "{}", out.stderr);
}

#[test]
fn a_line_over_a_mebibyte_is_an_error_at_its_line_in_bounded_memory() {
    // 64 MiB without a line end after a header and one good record: stopped at line 3, in
    // memory far below the line's size.
    for prog in [
        "gyro-apply --cal testdata/cal/identity.json",
        "gyro-allan",
        "gyro-magfit",
        "gyro-fitk --events testdata/golden/sim-rate-test/events.ndjson",
    ] {
        let (out, took) = shell_limited(
            &format!(
                "{{ printf 't,gx,gy,gz,mx,my,mz\\n0,1,2,3,4,5,6\\n'; head -c 67108864 /dev/zero | tr '\\0' 7; }} | {prog}"
            ),
            128,
            10,
        );
        out.fails(1, "<stdin>:3: a line of more than 1 MiB");
        assert!(took.as_secs() < 10, "{prog}: {took:?}");
        assert!(out.stderr.len() < 1000, "{prog}: the line is not echoed");
    }
    // NDJSON too.
    let (out, _) = shell_limited(
        "{ printf '{\"t\":0,\"gx\":1,\"gy\":2,\"gz\":3}\\n{\"t\":'; head -c 67108864 /dev/zero | tr '\\0' 7; } | gyro-apply --cal testdata/cal/identity.json",
        128,
        10,
    );
    out.fails(1, "<stdin>:2: a line of more than 1 MiB");
}

// ---------------------------------------------------------------------------------------------
// Messages that say what is wrong, and codes that match.

#[test]
fn numeric_flags_outside_their_sense_are_usage_errors() {
    for flags in [
        "--fusion --fusion-gain 1e6",
        "--fusion --fusion-gain 1e200",
        "--fusion --accel-rejection-deg 400",
        "--declination-deg 1000",
    ] {
        shell(&format!(
            "gyro-attitude {flags} testdata/golden/fusion-attitude/input.csv"
        ))
        .fails(2, "must be a number from");
    }
    shell("gyro-allan --tau0 1e300 testdata/golden/allan-phase-dat/input.csv")
        .fails(2, "must be a positive number up to");
}

#[test]
fn a_huge_header_or_utf16_input_is_named_briefly() {
    let out = shell(
        "{ head -c 1000000 /dev/zero | tr '\\0' a; printf '\\n1\\n'; } | gyro-apply --cal testdata/cal/identity.json",
    );
    out.fails(1, "not in the input");
    assert!(
        out.stderr.len() < 1000,
        "{} bytes on stderr",
        out.stderr.len()
    );
    let out = shell(
        "printf 't,gx,gy,gz\\n0,1,2,3\\n' | iconv -f UTF-8 -t UTF-16 | gyro-apply --cal testdata/cal/identity.json",
    );
    out.fails(1, "UTF-16");
    assert!(!out.stderr.contains('\0'), "no raw NUL on stderr");
}

#[test]
fn a_calibration_file_with_a_byte_order_mark_or_a_tiny_scale_is_read() {
    let dir = scratch("hostile-cal");
    let bom = dir.join("bom.json");
    let mut text = b"\xef\xbb\xbf".to_vec();
    text.extend(std::fs::read(repo_root().join("testdata/cal/identity.json")).unwrap());
    std::fs::write(&bom, text).unwrap();
    shell(&format!(
        "printf 't,gx,gy,gz\\n0,1,2,3\\n' | gyro-apply --cal {}",
        q(&bom)
    ))
    .success();
    // 1e-200 I is far from singular (every singular value equal): its inverse is 1e200 I,
    // which turns a reading of 1 count into 1e200 deg/s.
    let tiny = dir.join("tiny.json");
    std::fs::write(
        &tiny,
        r#"{"kind": "gyrocal.gyro.v1", "matrix": [[1e-200, 0, 0], [0, 1e-200, 0], [0, 0, 1e-200]], "bias": [0, 0, 0], "input_unit": "counts", "output_unit": "deg/s"}"#,
    )
    .unwrap();
    let out = shell(&format!(
        "printf 't,gx,gy,gz\\n0,1,2,3\\n' | gyro-apply --cal {}",
        q(&tiny)
    ));
    assert!(!out.stderr.contains("singular"), "{}", out.stderr);
    out.success();
    assert!(out.stdout.contains("1e+200"), "{}", out.stdout);
}
