//! gyro-plot run as a program.

use gyrotest::{run, scratch};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-plot");

#[test]
fn draws_the_named_columns_and_refuses_unknown_ones() {
    let dir = scratch("plot");
    let svg = dir.join("f.svg");
    let mut input = String::from("t,a,b\n");
    for i in 0..10_000 {
        input += &format!(
            "{i},{},{}\n",
            (i as f64 * 0.01).sin(),
            if i % 7 == 0 {
                String::new()
            } else {
                "1".into()
            }
        );
    }
    run(
        EXE,
        &[
            "--y",
            "a,b",
            "--out",
            svg.to_str().unwrap(),
            "--title",
            "sine",
        ],
        &input,
    )
    .success();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("sine"));
    run(EXE, &["--y", "c", "--out", svg.to_str().unwrap()], &input)
        .fails(1, "column \"c\": not in the input");
    let _ = std::fs::remove_dir_all(dir);
}

/// Counts and files that cannot be are usage errors.
#[test]
fn bad_flags_are_usage_errors() {
    let dir = scratch("plot-bad");
    let out = dir.join("p.svg");
    run(
        EXE,
        &["--y", "gx", "--out", out.to_str().unwrap(), "--points", "0"],
        "t,gx\n0,1\n",
    )
    .fails(
        2,
        "gyro-plot: invalid value '0' for '--points <POINTS>': must be a whole number >= 1",
    );
    gyrotest::check_usage_errors(EXE, &["--y", "gx", "--out", out.to_str().unwrap()]);
    let _ = std::fs::remove_dir_all(dir);
}

/// A figure is not a record stream, so `--output` (which it would ignore) is not a
/// flag of gyro-plot, nor of gyro-fitk and gyro-magfit, whose output is a file of their own.
#[test]
fn output_format_is_not_a_flag_of_programs_that_write_no_records() {
    run(
        EXE,
        &["--y", "a", "--out", "/dev/null", "--output", "csv"],
        "t,a\n0,1\n",
    )
    .fails(2, "--output");
}

/// The time axis says its unit (the contract's `t` is in seconds).
#[test]
fn the_time_axis_names_its_unit() {
    let dir = scratch("plot-x-label");
    let svg = dir.join("t.svg");
    run(
        EXE,
        &["--y", "a", "--relative-x", "--out", svg.to_str().unwrap()],
        "t,a\n5,1\n6,2\n",
    )
    .success();
    assert!(
        std::fs::read_to_string(&svg)
            .unwrap()
            .contains("time from the start, s")
    );
    run(
        EXE,
        &[
            "--y",
            "a",
            "--x-label",
            "minutes",
            "--out",
            svg.to_str().unwrap(),
        ],
        "t,a\n5,1\n6,2\n",
    )
    .success();
    assert!(std::fs::read_to_string(&svg).unwrap().contains("minutes"));
}
