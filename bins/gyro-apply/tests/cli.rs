//! gyro-apply run as a program.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{check_bad_inputs, check_bad_invocations, run, scratch, testdata};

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
    let bodies = [
        [1000.0, 0.0, 0.0],
        [0.0, -2500.0, 0.0],
        [0.0, 0.0, 1782.3],
        [-120.5, 333.0, 4000.0],
    ];
    let mut input = String::from("t,gx,gy,gz,temp\n");
    for (i, wb) in bodies.iter().enumerate() {
        let wg: Vec<f64> = (0..3)
            .map(|r| P[r][0] * wb[0] + P[r][1] * wb[1] + P[r][2] * wb[2] + W0[r])
            .collect();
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
            assert!(
                (got - wb[a]).abs() <= 1e-10 * wb.iter().fold(1.0_f64, |m, v| m.max(v.abs())),
                "{line}: axis {a}"
            );
        }
    }
}

#[test]
fn ndjson_in_ndjson_out_with_extra_keys_in_place() {
    let out = run(
        EXE,
        &["--cal", &cal("identity.json")],
        "{\"t\":1,\"gx\":1.5,\"note\":\"a\",\"gy\":2,\"gz\":-3}\n",
    );
    out.success()
        .stdout_is("{\"t\":1,\"gx\":1.5,\"note\":\"a\",\"gy\":2.0,\"gz\":-3.0}\n");
}

#[test]
fn csv_extra_columns_pass_through_byte_for_byte() {
    let out = run(
        EXE,
        &["--cal", &cal("identity.json")],
        "t,note,gx,gy,gz,x\n0.100,\"a, b\",1,2,3,007\n",
    );
    out.success()
        .stdout_is("t,note,gx,gy,gz,x\n0.100,\"a, b\",1.0,2.0,3.0,007\n");
}

#[test]
fn output_format_can_be_chosen() {
    let out = run(
        EXE,
        &["--cal", &cal("identity.json"), "--output", "ndjson"],
        "t,gx,gy,gz\n0,1,2,3\n",
    );
    out.success()
        .stdout_is("{\"t\":0,\"gx\":1.0,\"gy\":2.0,\"gz\":3.0}\n");
}

#[test]
fn bad_inputs_stop_with_line_and_column() {
    check_bad_inputs(EXE, &["--cal", &cal("identity.json")]);
    check_bad_invocations(EXE, &["--cal", &cal("identity.json")]);
}

#[test]
fn skip_bad_reports_the_count() {
    let out = run(
        EXE,
        &["--cal", &cal("identity.json"), "--skip-bad"],
        "t,gx,gy,gz\n0,1,2,3\n1,x,2,3\n2,1,2,3\n",
    );
    out.success();
    assert_eq!(out.lines().len(), 3);
    assert!(
        out.stderr.contains(
            "skipped 1 bad row(s) of 3 (first: <stdin>:3: column \"gx\": not a number: \"x\")"
        ),
        "{}",
        out.stderr
    );
}

#[test]
fn bad_calibration_files_are_usage_errors() {
    let cases = [
        (
            "bad-kind.json",
            "kind: unknown calibration kind \"gyrocal.gyro.v0\"",
        ),
        ("bad-shape.json", "matrix: expected 3 rows of 3 numbers"),
        ("bad-singular.json", "matrix: singular"),
        ("bad-unit.json", "output_unit: \"rad/s\""),
        ("bad-json.json", "not valid JSON"),
        ("bad-nonfinite.json", "not valid JSON: number out of range"),
        ("no-such-file.json", "no-such-file.json: No such file"),
        // Serde_json alone would keep the second bias without a word.
        ("bad-duplicate.json", "key \"bias\" appears twice"),
        (".", "is a folder, not a file"),
    ];
    for (file, needle) in cases {
        let out = run(EXE, &["--cal", &cal(file)], "t,gx,gy,gz\n0,1,2,3\n");
        out.fails(2, needle);
        assert!(out.stdout.is_empty(), "{file}: nothing on stdout");
    }
}

#[test]
fn unit_mismatch_is_refused() {
    let out = run(
        EXE,
        &["--cal", &cal("paper-eq2.json"), "--gyro-unit", "deg/s"],
        "t,gx,gy,gz\n0,1,2,3\n",
    );
    out.fails(
        2,
        "input_unit: the file expects \"counts\", the input is in \"deg/s\"",
    );
}

#[test]
fn missing_input_file_is_a_usage_error() {
    run(
        EXE,
        &["--cal", &cal("identity.json"), "/no/such/input.csv"],
        "",
    )
    .fails(2, "/no/such/input.csv");
}

#[test]
fn live_input_is_passed_on_without_waiting_for_more() {
    // A capture feeding the pipe: one record in, stdin left open. The record must come out
    // while the program still waits for input (contract section 1: flushed within 100 ms when
    // input is slower than that; 5 s here only bounds a failing test).
    use std::io::{BufRead, BufReader, Write};
    use std::process::{Command, Stdio};
    use std::sync::mpsc;
    let mut child = Command::new(EXE)
        .args(["--cal", &cal("identity.json")])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(b"t,gx,gy,gz\n0,1,2,3\n").unwrap();
    stdin.flush().unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut lines = BufReader::new(stdout).lines();
        let _ = tx.send((lines.next(), lines.next()));
    });
    let got = rx.recv_timeout(std::time::Duration::from_secs(5));
    drop(stdin);
    let _ = child.wait();
    let (header, record) = got.expect("the record came out before the input ended");
    assert_eq!(header.unwrap().unwrap(), "t,gx,gy,gz");
    assert_eq!(record.unwrap().unwrap(), "0,1.0,2.0,3.0");
}

#[test]
fn a_reader_that_goes_away_is_not_an_error() {
    // `gyro-apply big.csv | head -1`: the pipe closes early; exit 0, nothing on stderr.
    use std::process::{Command, Stdio};
    let dir = gyrotest::scratch("broken-pipe");
    let input = dir.join("big.csv");
    let mut text = String::from("t,gx,gy,gz\n");
    for i in 0..200_000 {
        text += &format!("{i},1,2,3\n");
    }
    std::fs::write(&input, text).unwrap();
    let script = format!(
        "{EXE} --cal {} {} | head -n 1",
        cal("identity.json"),
        input.display()
    );
    let out = Command::new("bash")
        .args(["-c", &format!("set -o pipefail; {script}")])
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(String::from_utf8_lossy(&out.stdout), "t,gx,gy,gz\n");
    assert!(
        out.stderr.is_empty(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "pipefail status {:?}", out.status);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_full_disk_on_stdout_is_a_clear_error() {
    // /dev/full fails every write with ENOSPC.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full on Linux");
    let out = std::process::Command::new(EXE)
        .args(["--cal", &cal("identity.json")])
        .stdin(std::process::Stdio::piped())
        .stdout(full)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write;
            c.stdin
                .take()
                .unwrap()
                .write_all(b"t,gx,gy,gz\n0,1,2,3\n")?;
            c.wait_with_output()
        })
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("gyro-apply: <stdout>: No space left on device"),
        "{err}"
    );
}

/// A correction that overflows is an error naming the line and the column (it was
/// written as an empty field with exit 0), after the good records.
#[test]
fn a_correction_that_overflows_is_an_error() {
    // eq. (2)'s matrix divides by about 0.02 to 0.06: 1.7e308 counts have no finite rate.
    let out = run(
        EXE,
        &["--cal", &cal("paper-eq2.json")],
        "t,gx,gy,gz\n0,1,2,3\n0.01,1.7e308,2,3\n0.02,1,2,3\n",
    );
    out.fails(
        1,
        "<stdin>:3: column \"gx\": the result is not a finite number (inf)",
    );
    assert_eq!(
        out.lines().len(),
        2,
        "the header and the good record\n{}",
        out.stdout
    );
}

/// 400 recordings (CSV and NDJSON, in turn) each with one byte
/// replaced (a structural byte every other time) never give exit 0 with fewer records out
/// than in, never a panic, and never run past 10 s (a hang: a run takes a few milliseconds).
/// The library's property test covers 10,000 cases of the same in-process.
#[test]
fn one_byte_replaced_never_loses_records_silently() {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        // xorshift64*: a fixed sequence, so every run sees the same cases.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        state.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    let structural = b"\",\n\r{}:- .e0";
    for case in 0..400 {
        let ndjson = case % 2 == 1;
        let rows = 1 + (next() % 20) as usize;
        let mut text = String::new();
        if !ndjson {
            text += "t,gx,gy,gz,note\n";
        }
        for k in 0..rows {
            if ndjson {
                text += &format!(
                    "{{\"t\":{k},\"gx\":{},\"gy\":2.5,\"gz\":-3,\"note\":\"n{k}\"}}\n",
                    k * 7
                );
            } else {
                text += &format!("{k},{},2.5,-3,n{k}\n", k * 7);
            }
        }
        let mut bytes = text.into_bytes();
        let at = (next() % bytes.len() as u64) as usize;
        bytes[at] = if next() % 2 == 0 {
            structural[(next() % structural.len() as u64) as usize]
        } else {
            next() as u8
        };
        let cal = cal("identity.json");
        let out = gyrotest::run_bytes_within(
            EXE,
            &["--cal", &cal],
            &bytes,
            std::time::Duration::from_secs(10),
        )
        .unwrap_or_else(|| {
            panic!(
                "case {case}: no end within 10 s on {:?}",
                String::from_utf8_lossy(&bytes)
            )
        });
        assert!(
            !out.stderr.contains("panicked"),
            "case {case}: {}",
            out.stderr
        );
        assert!(
            matches!(out.code, Some(0 | 1)),
            "case {case}: exit {:?} {}",
            out.code,
            out.stderr
        );
        if out.code == Some(0) {
            let records = if ndjson {
                out.lines().len()
            } else {
                out.lines().len() - 1
            };
            assert_eq!(
                records,
                rows,
                "case {case}: exit 0 with records lost, from {:?}",
                String::from_utf8_lossy(&bytes)
            );
        }
    }
}

/// A magnetometer file (kind gyrocal.mag.v1) in a scratch folder: S = diag(2, 0.5, 1) with
/// a rotation-free off-diagonal term, b_m = (10, -5, 3), field 45.
fn mag_file(dir: &std::path::Path) -> String {
    let path = dir.join("mag.json");
    std::fs::write(
        &path,
        r#"{"kind":"gyrocal.mag.v1","mag":{"matrix":[[2,0.1,0],[0.1,0.5,0],[0,0,1]],"bias":[10,-5,3],"field":45}}"#,
    )
    .unwrap();
    path.display().to_string()
}

#[test]
fn several_files_apply_every_part_in_one_pass() {
    // Section 8.4. The magnetometer's forward model m_raw = S m + b_m worked out by hand for
    // m = (1, 2, 3): S m = (2 + 0.2, 0.1 + 1, 3) = (2.2, 1.1, 3), plus b_m = (12.2, -3.9, 6).
    // The gyro part is eq. (2): its rates come back as in the first test.
    let dir = gyrotest::scratch("apply-several");
    let mag = mag_file(&dir);
    let wb = [0.0, 0.0, 1782.3];
    let wg: Vec<f64> = (0..3)
        .map(|r| P[r][0] * wb[0] + P[r][1] * wb[1] + P[r][2] * wb[2] + W0[r])
        .collect();
    let input = format!(
        "t,gx,gy,gz,mx,my,mz\n0,{},{},{},12.2,-3.9,6\n",
        wg[0], wg[1], wg[2]
    );
    let out = run(
        EXE,
        &["--cal", &cal("paper-eq2.json"), "--cal", &mag],
        &input,
    );
    out.success();
    let row: Vec<f64> = out.lines()[1]
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    for (got, want) in row[1..4].iter().zip(wb) {
        assert!(
            (got - want).abs() < 1e-9 * 1782.3,
            "rate {got} against {want}"
        );
    }
    for (got, want) in row[4..7].iter().zip([1.0, 2.0, 3.0]) {
        // S's condition number is about 4: 1e-12 is rounding with room.
        assert!((got - want).abs() < 1e-12, "field {got} against {want}");
    }
    // The magnetometer file alone: the rates pass through untouched (and need not be there).
    let out = run(EXE, &["--cal", &mag], "t,mx,my,mz,gx\n0,12.2,-3.9,6,7.25\n");
    out.success();
    assert!(out.lines()[1].ends_with(",7.25"), "{}", out.lines()[1]);
    // The same part twice, and a field part without its columns.
    run(EXE, &["--cal", &mag, "--cal", &mag], &input)
        .fails(2, "holds the magnetometer part, which");
    run(
        EXE,
        &[
            "--cal",
            &cal("paper-eq2.json"),
            "--cal",
            &cal("identity.json"),
        ],
        &input,
    )
    .fails(2, "holds the gyro part, which");
    run(EXE, &["--cal", &mag], "t,gx,gy,gz\n0,1,2,3\n").fails(1, "column \"mx\": not in the input");
    let _ = std::fs::remove_dir_all(dir);
}

/// A temperature part takes each record's bias at its `temp`, clamped to the
/// file's range, and needs the column. The expected rates are the contract's formula worked
/// by hand: w = M^-1 (w_g - b - sum_k c_k (clamp(T) - T_ref)^k) with M = 2 I.
#[test]
fn a_temperature_part_uses_each_record_temp() {
    let dir = scratch("apply-temperature");
    let path = dir.join("thermal.json");
    std::fs::write(
        &path,
        r#"{"kind":"gyrocal.gyro.v1","matrix":[[2,0,0],[0,2,0],[0,0,2]],"bias":[1,2,3],"input_unit":"counts","output_unit":"deg/s","temperature":{"t_ref_c":20,"t_min_c":0,"t_max_c":40,"bias_poly":[[0.1,0,0],[0,0.01,0]]}}"#,
    )
    .unwrap();
    let cal = path.to_str().unwrap();
    // At 30 deg C: x bias 1 + 0.1 * 10 = 2, y 2 + 0.01 * 100 = 3, z 3. At 60 deg C the
    // temperature is held at 40: x 1 + 2 = 3, y 2 + 4 = 6.
    let out = run(
        EXE,
        &["--cal", cal],
        "t,gx,gy,gz,temp\n0,6,7,9,30\n1,7,10,9,60\n",
    );
    out.success();
    assert_eq!(
        out.lines(),
        ["t,gx,gy,gz,temp", "0,2.0,2.0,3.0,30", "1,2.0,2.0,3.0,60"]
    );
    run(EXE, &["--cal", cal], "t,gx,gy,gz\n0,1,2,3\n")
        .fails(1, "column \"temp\": not in the input");
    // A bad temperature part is a usage error.
    std::fs::write(
        &path,
        r#"{"kind":"gyrocal.gyro.v1","matrix":[[1,0,0],[0,1,0],[0,0,1]],"bias":[0,0,0],"input_unit":"counts","output_unit":"deg/s","temperature":{"t_ref_c":50,"t_min_c":0,"t_max_c":40,"bias_poly":[]}}"#,
    )
    .unwrap();
    run(EXE, &["--cal", cal], "t,gx,gy,gz,temp\n0,1,2,3,4\n").fails(2, "t_ref_c 50 is not within");
}
