//! Progress on long work: with stderr on a terminal each program draws a bar (its name, then
//! how far it is, a rate and the time left); with stderr a pipe or a file it prints nothing
//! more than it did before. The inputs are the largest of `testdata/` (over the 1 MiB below
//! which a file reads too fast for a bar), or simulated runs.

use gyrotest::{Output, scratch, shell, shell_with_terminal_stderr};

/// The bar's own words: every bar ends with the time it expects to take still.
fn has_bar(program: &str, stderr: &str) -> bool {
    stderr.contains(program) && stderr.contains(" left")
}

/// Runs `line` both ways, checks the bar appears on the terminal only, and that both runs
/// succeed with the same stdout.
fn bar_on_terminal_only(program: &str, line: &str) {
    let tty = shell_with_terminal_stderr(line);
    let plain = shell(line);
    let show = |o: &Output| format!("exit {:?}\n{}", o.code, o.stderr);
    assert_eq!(tty.code, Some(0), "{line}: {}", show(&tty));
    assert_eq!(plain.code, Some(0), "{line}: {}", show(&plain));
    assert!(
        has_bar(program, &tty.stderr),
        "{line}: no bar on the terminal:\n{}",
        tty.stderr
    );
    assert!(
        !has_bar(program, &plain.stderr) && !plain.stderr.contains('\x1b'),
        "{line}: a bar or an escape code without a terminal:\n{}",
        plain.stderr
    );
    assert_eq!(
        tty.stdout, plain.stdout,
        "{line}: the output depends on the terminal"
    );
}

const BROAD: &str = "testdata/broad/slow_rotation_B_cut.csv";

#[test]
fn gyro_import_shows_its_reading_of_a_log_on_a_terminal() {
    bar_on_terminal_only(
        "gyro-import",
        "gyro-import testdata/px4/sample_logging_tagged_and_default_params.ulg --topic sensor_gyro:0 --accel-topic sensor_accel:0 --keep-partial",
    );
}

#[test]
fn gyro_allan_shows_its_reading_on_a_terminal() {
    bar_on_terminal_only("gyro-allan", &format!("gyro-allan {BROAD}"));
}

#[test]
fn gyro_fitk_shows_its_reading_on_a_terminal() {
    bar_on_terminal_only(
        "gyro-fitk",
        "gyro-fitk multi-position testdata/imu_tk_xsens/xsens.csv",
    );
}

#[test]
fn gyro_magfit_shows_its_reading_on_a_terminal() {
    bar_on_terminal_only("gyro-magfit", &format!("gyro-magfit {BROAD}"));
}

#[test]
fn gyro_plot_shows_its_reading_on_a_terminal() {
    let dir = scratch("progress-plot");
    bar_on_terminal_only(
        "gyro-plot",
        &format!(
            "gyro-plot --y gx,gy,gz --out {}/p.svg {BROAD}",
            dir.display()
        ),
    );
}

#[test]
fn a_stream_to_a_file_shows_its_reading_on_a_terminal() {
    // The calibration: the identity, so that the stream is the input again.
    bar_on_terminal_only(
        "gyro-apply",
        &format!("gyro-apply --cal testdata/cal/identity.json {BROAD} | md5sum"),
    );
}

#[test]
fn gyro_sim_shows_a_recording_being_made_on_a_terminal() {
    bar_on_terminal_only(
        "gyro-sim",
        "gyro-sim static --config testdata/sim/paper.toml --duration 60 | md5sum",
    );
    let dir = scratch("progress-record");
    bar_on_terminal_only(
        "gyro-sim",
        &format!(
            "gyro-sim record --config testdata/sim/paper.toml --plan testdata/sim/table1-plan-fast.toml --out {}/run && md5sum {}/run/raw.csv",
            dir.display(),
            dir.display()
        ),
    );
}
