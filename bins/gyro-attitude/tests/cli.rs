//! gyro-attitude run as a program.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{check_bad_inputs, check_bad_invocations, run};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-attitude");

fn field(line: &str, header: &str, name: &str) -> f64 {
    let i = header
        .split(',')
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    line.split(',').nth(i).unwrap().parse().unwrap()
}

#[test]
fn a_turn_about_up_at_90_dps_for_one_second_is_90_deg_of_heading() {
    // Closed form: a constant rate about body z with the body level integrates to heading =
    // rate x time, pitch = roll = 0. 101 records, 10 ms apart: 1 s of rotation.
    let mut input = String::from("t,gx,gy,gz,temp\n");
    for k in 0..=100 {
        input += &format!("{},0,0,90,21\n", k as f64 * 0.01);
    }
    for method in ["exact", "first-order", "coning"] {
        let out = run(
            EXE,
            &["--init", "0,0,0", "--method", method, "--compass"],
            &input,
        );
        out.success();
        let lines = out.lines();
        assert_eq!(
            lines[0],
            "t,gx,gy,gz,temp,q0,q1,q2,q3,pitch,roll,heading,compass"
        );
        let last = lines.last().unwrap();
        // exact: rounding only. first-order (renormalised): 100 steps of theta^3/12 lag,
        // theta = 0.0157 rad, 3.2e-5 rad = 1.8e-3 deg in all; 5e-3 deg bounds both.
        let h = field(last, lines[0], "heading");
        assert!((h - 90.0).abs() < 5e-3, "{method}: heading {h}");
        assert!((field(last, lines[0], "compass") - 270.0).abs() < 5e-3);
        assert!(
            field(last, lines[0], "pitch").abs() < 1e-9
                && field(last, lines[0], "roll").abs() < 1e-9
        );
        assert_eq!(last.split(',').nth(4), Some("21"), "temp passes through");
    }
}

#[test]
fn a_live_capture_whose_frames_share_arrival_times_integrates_with_rate_hz() {
    // 100 Hz samples at 90 deg/s about Up that arrived four at a time (one `t` per read, as
    // gyro-capture stamps them): 101 records are 1 s of rotation, 90 deg of heading with a
    // fixed interval of 10 ms. Integrating on `t` would be wrong, and is refused.
    let mut input = String::from(
        "t,gx,gy,gz
",
    );
    for k in 0..=100 {
        input += &format!(
            "{},0,0,90
",
            1000.0 + (k / 4) as f64 * 0.04
        );
    }
    run(EXE, &["--init", "0,0,0"], &input).fails(1, "see --sample-rate-hz");
    let out = run(EXE, &["--init", "0,0,0", "--sample-rate-hz", "100"], &input);
    out.success();
    let lines = out.lines();
    let h = field(lines.last().unwrap(), lines[0], "heading");
    // The exact method: rounding only.
    assert!((h - 90.0).abs() < 1e-9, "heading {h}");
    // Going back in time is still an error, and so is a gap of more than 10 intervals.
    let back = format!("{input}999,0,0,90\n");
    run(EXE, &["--init", "0,0,0", "--sample-rate-hz", "100"], &back)
        .fails(1, "<stdin>:103: column \"t\": time does not increase");
    let gap = format!("{input}1001.2,0,0,90\n");
    run(EXE, &["--init", "0,0,0", "--sample-rate-hz", "100"], &gap).fails(1, "gap of");
    run(EXE, &["--init", "0,0,0", "--sample-rate-hz", "0"], &input).fails(2, "--sample-rate-hz");
}

#[test]
fn initial_attitude_from_accelerometer_and_magnetometer() {
    // At rest, pitched up 30 deg about x: the accelerometer sees Up at (0, sin 30, cos 30) and
    // the field (0, 20, -40) north-down rotated the same way. Expect pitch 30, roll 0, heading 0.
    let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    let mut input = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
    // Body-frame field: C^T m_n with C = Rx(30): m_b = (0, c*20 + s*(-40), -s*20 + c*(-40)).
    let (my, mz) = (c * 20.0 - s * 40.0, -s * 20.0 - c * 40.0);
    for k in 0..300 {
        input += &format!("{},0,0,0,0,{s},{c},0,{my},{mz}\n", k as f64 * 0.01);
    }
    let out = run(EXE, &["--init-s", "2"], &input);
    out.success();
    let lines = out.lines();
    let last = lines.last().unwrap();
    assert!((field(last, lines[0], "pitch") - 30.0).abs() < 1e-9);
    assert!(field(last, lines[0], "roll").abs() < 1e-9);
    assert!(field(last, lines[0], "heading").abs() < 1e-9);
    // All 300 records come out, the 200 of the window included.
    assert_eq!(lines.len(), 301);
}

#[test]
fn motion_during_the_rest_window_is_refused() {
    let mut input = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
    for k in 0..300 {
        let tilt = if k == 50 { 0.3 } else { 0.0 };
        input += &format!("{},0,0,0,{tilt},0,1,0,20,-40\n", k as f64 * 0.01);
    }
    let out = run(EXE, &["--init-s", "2"], &input);
    out.fails(1, "<stdin>:2-201: the instrument moved during the initialisation window: at t = 0.5 the accelerometer");
    assert!(
        out.stdout.is_empty() || out.lines().len() == 1,
        "no attitude is written: {}",
        out.stdout
    );
}

#[test]
fn missing_rest_columns_without_init_is_an_error() {
    run(EXE, &[], "t,gx,gy,gz\n0,0,0,0\n").fails(1, "column \"ax\": not in the input");
}

#[test]
fn time_must_increase_and_gaps_are_bounded() {
    let mut input = String::from("t,gx,gy,gz\n");
    for k in 0..30 {
        input += &format!("{},0,0,1\n", k as f64 * 0.01);
    }
    let back = format!("{input}0.2,0,0,1\n");
    run(EXE, &["--init", "0,0,0"], &back).fails(
        1,
        "<stdin>:32: column \"t\": time does not increase (0.29 then 0.2;",
    );
    // The median interval is 10 ms, so the default limit is 0.1 s; a 0.5 s gap is refused
    // unless --max-gap-s allows it.
    let gap = format!("{input}0.79,0,0,1\n");
    run(EXE, &["--init", "0,0,0"], &gap).fails(1, "<stdin>:32: column \"t\": gap of 0.5");
    let out = run(EXE, &["--init", "0,0,0", "--max-gap-s", "1"], &gap);
    out.success();
    assert_eq!(out.lines().len(), 32);
}

#[test]
fn radians_per_second_are_accepted() {
    let input = "t,gx,gy,gz\n0,0,0,0\n1,0,0,0.5\n";
    let out = run(
        EXE,
        &[
            "--init",
            "0,0,0",
            "--gyro-unit",
            "rad/s",
            "--max-gap-s",
            "2",
        ],
        input,
    );
    out.success();
    let lines = out.lines();
    let h = field(lines[2], lines[0], "heading");
    assert!((h - 0.5f64.to_degrees()).abs() < 1e-9, "{h}");
}

#[test]
fn ndjson_in_ndjson_out() {
    let out = run(
        EXE,
        &["--init", "0,0,0"],
        "{\"t\":0,\"gx\":0,\"gy\":0,\"gz\":0,\"id\":\"a\"}\n",
    );
    out.success().stdout_is("{\"t\":0,\"gx\":0,\"gy\":0,\"gz\":0,\"id\":\"a\",\"q0\":1.0,\"q1\":0.0,\"q2\":0.0,\"q3\":0.0,\"pitch\":0.0,\"roll\":0.0,\"heading\":0.0}\n");
}

#[test]
fn bad_inputs_stop_with_line_and_column() {
    check_bad_inputs(EXE, &["--init", "0,0,0", "--max-gap-s", "10"]);
    check_bad_invocations(EXE, &["--init", "0,0,0", "--max-gap-s", "10"]);
}

/// An initialisation window longer than the recording, and readings too large to
/// take a direction from, are refused with what is wrong.
#[test]
fn impossible_initial_windows_are_refused() {
    let mut rest = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
    for k in 0..50 {
        rest += &format!("{},0,0,0,0,0,1,0,20,-40\n", k as f64 * 0.01);
    }
    run(EXE, &["--init-s", "10"], &rest).fails(1, "within the --init-s window of 10 s");
    let huge = rest.replace(",0,0,1,0,20,-40", ",0,0,1e300,0,20,-40");
    run(EXE, &["--init-s", "0.2"], &huge).fails(1, "the accelerometer holds values up to 1e300");
    run(EXE, &["--init-s=-1"], &rest).fails(
        2,
        "gyro-attitude: invalid value '-1' for '--init-s <SECONDS>'",
    );
}

/// `n` records 10 ms apart of an instrument at rest, level, in a field of 20 uT horizontal and
/// 40 uT down whose horizontal part lies along body `(hx, hy)`.
fn level_at_rest(n: usize, hx: f64, hy: f64) -> String {
    let mut input = String::from("t,gx,gy,gz,ax,ay,az,mx,my,mz\n");
    for k in 0..n {
        input += &format!(
            "{},0,0,0,0,0,1,{},{},-40\n",
            k as f64 * 0.01,
            20.0 * hx,
            20.0 * hy
        );
    }
    input
}

#[test]
fn fusion_converges_to_the_attitude_the_vectors_give() {
    // Level, the field's horizontal part along body +x: north is body x, so body y (eq. 8's
    // forward axis) points west, heading +90 deg. Fusion starts at the identity (heading 0)
    // and its start-up gain (10 falling to 0.5 over 3 s) closes the 90 deg within the 5 s
    // run to far below 1e-3 deg (the error decays as exp(-integral of the gain), e^-16).
    let out = run(EXE, &["--fusion", "--flags"], &level_at_rest(500, 1.0, 0.0));
    out.success();
    let lines = out.lines();
    assert_eq!(
        lines[0],
        "t,gx,gy,gz,ax,ay,az,mx,my,mz,q0,q1,q2,q3,pitch,roll,heading,accel_rejected,mag_rejected"
    );
    let first = lines[1];
    assert!(
        field(first, lines[0], "heading").abs() < 1e-9,
        "starts at the identity"
    );
    let last = lines.last().unwrap();
    assert!(
        (field(last, lines[0], "heading") - 90.0).abs() < 1e-3,
        "{last}"
    );
    assert!(
        field(last, lines[0], "pitch").abs() < 1e-9 && field(last, lines[0], "roll").abs() < 1e-9
    );
    assert_eq!(field(last, lines[0], "accel_rejected"), 0.0);
    assert_eq!(field(last, lines[0], "mag_rejected"), 0.0);
}

#[test]
fn fusion_takes_a_declination_and_a_given_start() {
    // The field along body y: magnetic heading 0. With the declination 10 deg east, true
    // north lies 10 deg west of magnetic north, so body y points 10 deg east of true north:
    // heading -10 (counter-clockwise positive). Given --init, there is no start-up: the first
    // record already holds it.
    // Tolerances: after 4 s the start-up has closed the heading to e^-16 of its start (1e-3
    // deg is far above that); from --init nothing turns the attitude (exact readings, zero
    // rates), so only rounding moves it (1e-9).
    let input = level_at_rest(400, 0.0, 1.0);
    let out = run(EXE, &["--fusion", "--declination-deg", "10"], &input);
    out.success();
    let lines = out.lines();
    let h = field(lines.last().unwrap(), lines[0], "heading");
    assert!((h + 10.0).abs() < 1e-3, "heading {h}");
    let out = run(
        EXE,
        &["--fusion", "--declination-deg", "10", "--init", "0,0,-10"],
        &input,
    );
    out.success();
    let lines = out.lines();
    for line in [lines[1], lines[200], *lines.last().unwrap()] {
        let h = field(line, lines[0], "heading");
        assert!((h + 10.0).abs() < 1e-9, "heading {h} in {line}");
    }
}

#[test]
fn fusion_without_a_magnetometer_holds_heading_from_the_gyro() {
    // No mx my mz columns: heading stays 0 through the start-up, then follows the gyro alone
    // (nothing turns it). The same with --no-mag on a recording that has them. Heading is set
    // to zero during start-up and no rate or feedback turns it after: 1e-9 is rounding.
    let mut input = String::from("t,gx,gy,gz,ax,ay,az\n");
    for k in 0..400 {
        input += &format!("{},0,0,0,0,0,1\n", k as f64 * 0.01);
    }
    let out = run(EXE, &["--fusion", "--flags"], &input);
    out.success();
    let lines = out.lines();
    let last = lines.last().unwrap();
    assert!(field(last, lines[0], "heading").abs() < 1e-9);
    assert_eq!(
        field(last, lines[0], "mag_rejected"),
        1.0,
        "no field: left out"
    );
    let out = run(
        EXE,
        &["--fusion", "--no-mag"],
        &level_at_rest(400, 1.0, 0.0),
    );
    out.success();
    let lines = out.lines();
    assert!(field(lines.last().unwrap(), lines[0], "heading").abs() < 1e-9);
}

#[test]
fn fusion_refusals() {
    let rest = level_at_rest(50, 0.0, 1.0);
    // Fusion's flags without --fusion, or gyro-only flags with it.
    run(EXE, &["--fusion-gain", "1"], &rest).fails(2, "--fusion");
    run(EXE, &["--fusion", "--method", "coning"], &rest).fails(2, "cannot be used with");
    run(EXE, &["--fusion", "--accel-rejection-deg", "120"], &rest).fails(
        2,
        "--accel-rejection-deg <DEG>': must be a number from 0 to 90",
    );
    run(EXE, &["--fusion", "--no-mag", "--init-s", "0.2"], &rest)
        .fails(2, "--init-s: takes the initial heading from mx my mz");
    // Columns: the accelerometer is needed; a partial field is named, not passed over.
    run(EXE, &["--fusion"], "t,gx,gy,gz\n0,0,0,0\n").fails(1, "column \"ax\": not in the input");
    run(
        EXE,
        &["--fusion"],
        "t,gx,gy,gz,ax,ay,az,mx\n0,0,0,0,0,0,1,5\n",
    )
    .fails(1, "column \"my\": not in the input");
    // A rate no attitude can follow: exit 1 at its line and column, the records before it
    // written.
    let huge = rest.replacen("\n0.2,0,0,0,", "\n0.2,1e300,0,0,", 1);
    let out = run(EXE, &["--fusion"], &huge);
    out.fails(
        1,
        "<stdin>:22: column \"gx\": the gyro rate reaches 1e300 deg/s",
    );
    assert_eq!(
        out.lines().len(),
        21,
        "the header and the 20 records before the fault"
    );
}

/// Readings of any size are directions, down to the smallest subnormal: a specific force of
/// 5e-324 g straight up is level, as 1 g is. (The reciprocal of 5e-324 overflows; it used to
/// turn the attitude into NaN and be blamed on the gyro.)
#[test]
fn a_subnormal_reading_is_a_direction() {
    let input = "t,gx,gy,gz,ax,ay,az,mx,my,mz\n\
                 0,0,0,0,0,0,1,0,20,-40\n\
                 0.01,0,0,0,0,0,5e-324,0,5e-324,0\n\
                 0.02,0,0,0,0,0,1,0,20,-40\n";
    let out = run(EXE, &["--fusion"], input);
    out.success();
    let lines = out.lines();
    assert_eq!(lines.len(), 4);
    for line in &lines[1..] {
        // Level and facing north throughout: the identity, to rounding (of order 1e-16; the
        // bounds leave several orders of magnitude and still fail for any real turn).
        assert!((field(line, lines[0], "q0") - 1.0).abs() < 1e-12, "{line}");
        assert!(field(line, lines[0], "pitch").abs() < 1e-9, "{line}");
        assert!(field(line, lines[0], "roll").abs() < 1e-9, "{line}");
    }
}
