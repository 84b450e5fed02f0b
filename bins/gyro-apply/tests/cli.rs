//! gyro-apply run as a program.

use gyrotest::{check_bad_inputs, run, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-apply");

fn cal(name: &str) -> String {
    testdata(format!("cal/{name}")).display().to_string()
}

/// The literal eq. (2) matrix P and bias of testdata/cal/paper-eq2.json.
const P: [[f64; 3]; 3] = [
    [0.05628079, 1.0794006e-05, 0.00071179],
    [0.00046929, 0.02025715, 0.00037781],
    [0.00022129, 0.00027298, 0.05610513],
];
const W0: [f64; 3] = [-22.67454166, 100.7170000, -44.60041666];

#[test]
fn paper_eq2_corrects_to_rates_worked_out_by_the_forward_model() {
    // Pick body rates, make the sensor output with the forward model w_g = P w_b + w_0 written
    // out term by term here (the program solves the system instead), and expect the body rates
    // back. The matrix's condition number is about 3, so the solve loses at most a digit:
    // 1e-10 relative leaves a wide margin over rounding and still catches a transposed M.
    let bodies = [[1000.0, 0.0, 0.0], [0.0, -2500.0, 0.0], [0.0, 0.0, 1782.3], [-120.5, 333.0, 4000.0]];
    let mut input = String::from("t,gx,gy,gz,temp\n");
    for (i, wb) in bodies.iter().enumerate() {
        let wg: Vec<f64> = (0..3).map(|r| P[r][0] * wb[0] + P[r][1] * wb[1] + P[r][2] * wb[2] + W0[r]).collect();
        input += &format!("{i},{},{},{},25.5\n", wg[0], wg[1], wg[2]);
    }
    let out = run(EXE, &["--cal", &cal("paper-eq2.json")], &input);
    out.success();
    let lines = out.lines();
    assert_eq!(lines[0], "t,gx,gy,gz,temp");
    for (line, wb) in lines[1..].iter().zip(bodies) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f[4], "25.5", "temp passes through");
        for a in 0..3 {
            let got: f64 = f[a + 1].parse().unwrap();
            assert!((got - wb[a]).abs() <= 1e-10 * wb.iter().fold(1.0_f64, |m, v| m.max(v.abs())), "{line}: axis {a}");
        }
    }
}

#[test]
fn ndjson_in_ndjson_out_with_extra_keys_in_place() {
    let out = run(EXE, &["--cal", &cal("identity.json")], "{\"t\":1,\"gx\":1.5,\"note\":\"a\",\"gy\":2,\"gz\":-3}\n");
    out.success().stdout_is("{\"t\":1,\"gx\":1.5,\"note\":\"a\",\"gy\":2.0,\"gz\":-3.0}\n");
}

#[test]
fn csv_extra_columns_pass_through_byte_for_byte() {
    let out = run(EXE, &["--cal", &cal("identity.json")], "t,note,gx,gy,gz,x\n0.100,\"a, b\",1,2,3,007\n");
    out.success().stdout_is("t,note,gx,gy,gz,x\n0.100,\"a, b\",1.0,2.0,3.0,007\n");
}

#[test]
fn output_format_can_be_chosen() {
    let out = run(EXE, &["--cal", &cal("identity.json"), "--output", "ndjson"], "t,gx,gy,gz\n0,1,2,3\n");
    out.success().stdout_is("{\"t\":0,\"gx\":1.0,\"gy\":2.0,\"gz\":3.0}\n");
}

#[test]
fn bad_inputs_stop_with_line_and_column() {
    check_bad_inputs(EXE, &["--cal", &cal("identity.json")]);
}

#[test]
fn skip_bad_reports_the_count() {
    let out = run(EXE, &["--cal", &cal("identity.json"), "--skip-bad"], "t,gx,gy,gz\n0,1,2,3\n1,x,2,3\n2,1,2,3\n");
    out.success();
    assert_eq!(out.lines().len(), 3);
    assert!(out.stderr.contains("skipped 1 bad row(s) of 3 (first: <stdin>:3: column \"gx\": not a number: \"x\")"), "{}", out.stderr);
}

#[test]
fn bad_calibration_files_are_usage_errors() {
    let cases = [
        ("bad-kind.json", "kind: unknown calibration kind \"gyrocal.gyro.v0\""),
        ("bad-shape.json", "matrix: expected 3 rows of 3 numbers"),
        ("bad-singular.json", "matrix: singular"),
        ("bad-unit.json", "output_unit: \"rad/s\""),
        ("bad-json.json", "not valid JSON"),
        ("bad-nonfinite.json", "not valid JSON: number out of range"),
        ("no-such-file.json", "no-such-file.json: No such file"),
    ];
    for (file, needle) in cases {
        let out = run(EXE, &["--cal", &cal(file)], "t,gx,gy,gz\n0,1,2,3\n");
        out.fails(2, needle);
        assert!(out.stdout.is_empty(), "{file}: nothing on stdout");
    }
}

#[test]
fn unit_mismatch_is_refused() {
    let out = run(EXE, &["--cal", &cal("paper-eq2.json"), "--input-unit", "deg/s"], "t,gx,gy,gz\n0,1,2,3\n");
    out.fails(2, "input_unit: the file expects \"counts\", the input is in \"deg/s\"");
}

#[test]
fn missing_input_file_is_a_usage_error() {
    run(EXE, &["--cal", &cal("identity.json"), "/no/such/input.csv"], "").fails(2, "/no/such/input.csv");
}
