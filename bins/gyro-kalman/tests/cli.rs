//! gyro-kalman run as a program.

use gyrotest::{check_bad_inputs, check_bad_invocations, run};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-kalman");

#[test]
fn q_zero_gives_the_running_mean_and_keeps_raw() {
    // Closed form: with Q = 0 and the diffuse prior, the estimate is the mean of the samples so
    // far (1, then (1+3)/2, then (1+3+2)/3 on gz, with x and y constant).
    let input = "t,gx,gy,gz,temp\n0,1,5,1,20\n1,1,5,3,20\n2,1,5,2,20\n";
    let out = run(EXE, &["--r", "1", "--q", "0", "--keep-raw"], input);
    out.success().stdout_is(
        // The raw columns are the input's own bytes, not a number written back.
        "t,gx,gy,gz,temp,gx_raw,gy_raw,gz_raw\n0,1.0,5.0,1.0,20,1,5,1\n1,1.0,5.0,2.0,20,1,5,3\n2,1.0,5.0,2.0,20,1,5,2\n",
    );
}

#[test]
fn a_new_seg_restarts_the_filter() {
    let input = "t,gx,gy,gz,seg\n0,1,1,1,0\n1,3,3,3,0\n2,10,10,10,1\n3,12,12,12,1\n";
    let out = run(EXE, &["--bias-stability", "100", "--q", "0"], input);
    // R = 100^2, so no sample is beyond the gate: only the seg change restarts.
    out.success().stdout_is("t,gx,gy,gz,seg\n0,1.0,1.0,1.0,0\n1,2.0,2.0,2.0,0\n2,10.0,10.0,10.0,1\n3,11.0,11.0,11.0,1\n");
    let out = run(
        EXE,
        &["--bias-stability", "100", "--q", "0", "--ignore-seg"],
        input,
    );
    out.success();
    // Without restarts, the third estimate is the mean of 1, 3 and 10 (to the rounding of the
    // recursive update, a few ulps).
    let gx: f64 = out.lines()[3].split(',').nth(1).unwrap().parse().unwrap();
    assert!((gx - 14.0 / 3.0).abs() < 1e-12, "{gx}");
}

#[test]
fn per_axis_r_is_accepted_and_checked() {
    run(EXE, &["--r", "1,2,3"], "t,gx,gy,gz\n0,1,2,3\n").success();
    run(EXE, &["--r", "1,2"], "").fails(2, "expected one value or three");
    run(EXE, &["--r=-1"], "t,gx,gy,gz\n0,1,2,3\n").fails(
        2,
        "gyro-kalman: invalid value '-1' for '--r <VARIANCE>': must be positive",
    );
    run(EXE, &[], "").fails(
        2,
        "give --r VARIANCE, --bias-stability SIGMA or --noise FILE",
    );
}

#[test]
fn a_bad_seg_names_line_and_column() {
    run(
        EXE,
        &["--r", "1"],
        "t,gx,gy,gz,seg\n0,1,2,3,0\n1,1,2,3,1.5\n",
    )
    .fails(1, "<stdin>:3: column \"seg\": not a plateau id");
}

#[test]
fn bad_inputs_stop_with_line_and_column() {
    check_bad_inputs(EXE, &["--r", "0.01"]);
    check_bad_invocations(EXE, &["--r", "0.01"]);
}

#[test]
fn an_event_log_restarts_the_filter_at_each_plateau() {
    // Plateau 0 from t = 1 to 3, plateau 1 from t = 3 to 5 (settled/dwell_end pairs). With a
    // huge R no sample passes the gate, so only the plateau starts restart the running mean.
    let dir = gyrotest::scratch("kalman-events");
    let log = dir.join("events.ndjson");
    std::fs::write(
        &log,
        concat!(
            "{\"t\":1.0,\"event\":\"settled\",\"seg\":0,\"axis\":\"z\",\"rate\":10.0}\n",
            "{\"t\":3.0,\"event\":\"dwell_end\",\"seg\":0,\"axis\":\"z\",\"rate\":10.0}\n",
            "{\"t\":3.0,\"event\":\"settled\",\"seg\":1,\"axis\":\"z\",\"rate\":20.0}\n",
            "{\"t\":5.0,\"event\":\"dwell_end\",\"seg\":1,\"axis\":\"z\",\"rate\":20.0}\n"
        ),
    )
    .unwrap();
    let input = "t,gx,gy,gz\n1,1,1,1\n2,3,3,3\n3,10,10,10\n4,12,12,12\n";
    let out = run(
        EXE,
        &["--r", "1e6", "--q", "0", "--events", log.to_str().unwrap()],
        input,
    );
    out.success().stdout_is(
        "t,gx,gy,gz\n1,1.0,1.0,1.0\n2,2.0,2.0,2.0\n3,10.0,10.0,10.0\n4,11.0,11.0,11.0\n",
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn r_can_come_from_a_gyro_allan_parameters_file() {
    let dir = gyrotest::scratch("kalman-noise");
    let noise = dir.join("noise.json");
    // A report as gyro-allan writes it (`gyrocal::allan::NoiseReport`), R = 1e6 on each axis.
    let axis = r#"{"angle_random_walk_per_rt_hz": null, "bias_instability": 1.0, "bias_instability_tau_s": 1.0, "rate_random_walk_per_rt_s": null, "quantisation_s": null, "allan_minimum": 1.0, "zero_bias_stability": 1000.0}"#;
    let report = |r: &str| {
        format!(
            r#"{{"kind": "gyrocal.noise.v1", "source": "static.csv", "samples": 1000, "tau0_s": 0.01, "unit": "counts", "axes": {{"gx": {axis}, "gy": {axis}, "gz": {axis}}}, "kalman_r": {r}, "method": "test"}}"#
        )
    };
    std::fs::write(&noise, report("[1e6, 1e6, 1e6]")).unwrap();
    let out = run(
        EXE,
        &["--noise", noise.to_str().unwrap(), "--q", "0"],
        "t,gx,gy,gz\n0,1,1,1\n1,3,3,3\n",
    );
    out.success()
        .stdout_is("t,gx,gy,gz\n0,1.0,1.0,1.0\n1,2.0,2.0,2.0\n");
    std::fs::write(&noise, report("[1, 2]")).unwrap();
    run(EXE, &["--noise", noise.to_str().unwrap()], "").fails(
        2,
        "not a gyro-allan noise report: invalid length 2, expected an array of length 3",
    );
    std::fs::write(&noise, report("[1, 0, 2]")).unwrap();
    run(EXE, &["--noise", noise.to_str().unwrap()], "").fails(
        2,
        "kalman_r: the measurement variances must be positive numbers",
    );
    std::fs::write(&noise, "{\"kalman_r\": [1, 1, 1]}").unwrap();
    run(EXE, &["--noise", noise.to_str().unwrap()], "")
        .fails(2, "not a gyro-allan noise report: missing field");
    let _ = std::fs::remove_dir_all(dir);
}

/// A prior variance that is not one, and records out of time order against an event
/// log, are refused.
#[test]
fn bad_priors_and_time_order_are_refused() {
    run(EXE, &["--r", "1", "--p0=-5"], "t,gx,gy,gz\n0,1,2,3\n").fails(
        2,
        "gyro-kalman: invalid value '-5' for '--p0 <VARIANCE>': must be a positive number",
    );
    run(
        EXE,
        &["--r", "1", "--gate-count", "0"],
        "t,gx,gy,gz\n0,1,2,3\n",
    )
    .fails(2, "must be a whole number >= 1");
    let dir = gyrotest::scratch("kalman-order");
    let ev = dir.join("events.ndjson");
    std::fs::write(
        &ev,
        "{\"t\":0,\"event\":\"settled\",\"seg\":0,\"axis\":\"z\",\"rate\":10}\n{\"t\":5,\"event\":\"dwell_end\",\"seg\":0,\"axis\":\"z\",\"rate\":10}\n",
    )
    .unwrap();
    let out = run(
        EXE,
        &["--r", "1", "--events", ev.to_str().unwrap()],
        "t,gx,gy,gz\n0,1,2,3\n1,1,2,3\n0.5,1,2,3\n",
    );
    out.fails(1, "<stdin>:4: column \"t\": time goes back (1 then 0.5)");
    assert_eq!(out.lines().len(), 3, "{}", out.stdout);
    let _ = std::fs::remove_dir_all(dir);
}
