//! gyro-import run as a program on flight logs and CSV layouts.
//!
//! The expected records are built here from other tools' readings of the same files
//! (pyulog 1.3.0's parse of the PX4 logs in testdata/px4/reference, pymavlink's of the
//! DataFlash fixture) or by hand from the fixtures' text, by the contract's rules alone
//! (section 9.1: rad/s times 180/pi, m/s^2 over 9.80665, gauss times 100, milligauss times
//! 0.1; the latest joined value at or before each record).

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrotest::{Output, Table, num, run, scratch, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-import");
const G: f64 = 9.80665;
const SITL: &str = "px4/sample_logging_tagged_and_default_params.ulg";

fn import(path: &str, args: &[&str]) -> Output {
    let p = testdata(path);
    let mut all = vec![p.to_str().unwrap()];
    all.extend_from_slice(args);
    run(EXE, &all, "")
}

/// A reference CSV of pyulog's: its header and rows as numbers.
fn reference(name: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(testdata(format!("px4/reference/{name}"))).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(num).collect()).collect();
    (header, rows)
}

fn field(header: &[String], row: &[f64], name: &str) -> f64 {
    row[header.iter().position(|h| h == name).unwrap()]
}

/// Two numbers equal within `rel` of the larger (or 1e-300 absolute, for zeros).
#[track_caller]
fn close(got: f64, want: f64, rel: f64, what: &str) {
    let tol = rel * got.abs().max(want.abs()) + 1e-300;
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want}");
}

/// A unit conversion is one multiplication (by 180/pi, or by the reciprocal of 9.80665,
/// itself rounded): the record is within 2 ulp of the test's own conversion.
const UNIT_REL: f64 = 4.5e-16;

#[test]
fn ulog_records_are_pyulogs_sensor_combined_in_the_contracts_units() {
    let out = import(SITL, &[]);
    out.success();
    let t = Table::parse(&out.stdout);
    let names: Vec<&str> = t.headers.iter().collect();
    assert_eq!(names, ["t", "gx", "gy", "gz", "ax", "ay", "az"]);
    let (h, rows) = reference("sample_logging_tagged_and_default_params/sensor_combined_0.csv");
    assert_eq!(t.rows.len(), rows.len());
    for (r, want) in t.rows.iter().zip(&rows) {
        assert_eq!(num(&r[0]), field(&h, want, "timestamp") / 1e6);
        for i in 0..3 {
            close(
                num(&r[1 + i]),
                field(&h, want, &format!("gyro_rad[{i}]")).to_degrees(),
                UNIT_REL,
                "gyro",
            );
            close(
                num(&r[4 + i]),
                field(&h, want, &format!("accelerometer_m_s2[{i}]")) / G,
                UNIT_REL,
                "accel",
            );
        }
    }
}

/// The latest row of a reference at or before time `t` (microseconds).
fn latest<'a>(h: &[String], rows: &'a [Vec<f64>], t: f64) -> Option<&'a Vec<f64>> {
    rows.iter().rev().find(|r| field(h, r, "timestamp") <= t)
}

#[test]
fn ulog_instances_and_joined_topics_follow_pyulog_by_the_latest_value_rule() {
    let out = import(
        SITL,
        &[
            "--topic",
            "sensor_gyro:1",
            "--accel-topic",
            "sensor_accel:2",
            "--mag-topic",
            "sensor_mag:1",
            "--keep-partial",
        ],
    );
    out.success();
    let t = Table::parse(&out.stdout);
    let names: Vec<&str> = t.headers.iter().collect();
    assert_eq!(
        names,
        [
            "t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "temp"
        ]
    );
    let base = "sample_logging_tagged_and_default_params";
    let (hg, gyro) = reference(&format!("{base}/sensor_gyro_1.csv"));
    let (ha, accel) = reference(&format!("{base}/sensor_accel_2.csv"));
    let (hm, mag) = reference(&format!("{base}/sensor_mag_1.csv"));
    assert_eq!(t.rows.len(), gyro.len());
    for (r, g) in t.rows.iter().zip(&gyro) {
        let ts = field(&hg, g, "timestamp");
        assert_eq!(num(&r[0]), ts / 1e6);
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            close(
                num(&r[1 + i]),
                field(&hg, g, axis).to_degrees(),
                UNIT_REL,
                "gyro",
            );
            match latest(&ha, &accel, ts) {
                Some(a) => close(num(&r[4 + i]), field(&ha, a, axis) / G, UNIT_REL, "accel"),
                None => assert!(r[4 + i].is_empty()),
            }
            match latest(&hm, &mag, ts) {
                Some(m) => close(num(&r[7 + i]), field(&hm, m, axis) * 100.0, UNIT_REL, "mag"),
                None => assert!(r[7 + i].is_empty()),
            }
        }
        assert_eq!(num(&r[10]), field(&hg, g, "temperature"));
    }
}

/// q rotates v: q v q*, scalar first.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// The simulated vehicle sits on the ground: its specific force, about 1 g up, turned by
/// the recorder's attitude into ENU must point up. 0.03 g is the SITL accelerometer's noise
/// and the estimator's small tilt, far below the 2 g a NED-for-ENU mix-up would leave.
#[test]
fn the_recorders_attitude_takes_the_body_axes_to_east_north_up() {
    let out = import(SITL, &["--attitude-topic", "vehicle_attitude"]);
    out.success();
    let t = Table::parse(&out.stdout);
    let q0 = t.col("ref_q0");
    assert!(t.rows.len() > 1000);
    for r in &t.rows {
        let q = [0, 1, 2, 3].map(|i| num(&r[q0 + i]));
        let a = [num(&r[4]), num(&r[5]), num(&r[6])];
        let up = rotate(q, a);
        assert!(
            up[0].abs() < 0.03 && up[1].abs() < 0.03 && (up[2] - 1.0).abs() < 0.03,
            "{up:?} at t = {}",
            &r[0]
        );
    }
}

#[test]
fn the_appended_data_log_gives_every_record_pyulog_reads() {
    let out = import("px4/sample_appended_multiple.ulg", &[]);
    out.success();
    let (_, rows) = reference("sample_appended_multiple/sensor_combined_0.csv");
    assert_eq!(Table::parse(&out.stdout).rows.len(), rows.len());
}

/// --list counts every instance as pyulog does and shows the calibration parameters with
/// the values pyulog reads.
#[test]
fn list_of_a_ulog_gives_counts_and_calibration_parameters() {
    let out = import(SITL, &["--list"]);
    out.success();
    let t = Table::parse(&out.stdout);
    let dir = testdata("px4/reference/sample_logging_tagged_and_default_params");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
        if stem == "params" {
            continue;
        }
        let (topic, inst) = stem.rsplit_once('_').unwrap();
        let n = std::fs::read_to_string(&p).unwrap().lines().count() - 1;
        let row = t
            .rows
            .iter()
            .find(|r| &r[0] == format!("{topic}:{inst}").as_str())
            .unwrap();
        assert_eq!(num(&row[2]) as usize, n, "{stem}");
    }
    // A sensor's device id, as its messages carry it (pyulog's reference has the field).
    let (h, rows) = reference("sample_logging_tagged_and_default_params/sensor_gyro_0.csv");
    let id = t.rows.iter().find(|r| &r[0] == "sensor_gyro:0").unwrap();
    assert_eq!(num(&id[6]), field(&h, &rows[0], "device_id"));
    let params = std::fs::read_to_string(dir.join("params.csv")).unwrap();
    let mut seen = 0;
    for line in params.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if !(f[0].starts_with("CAL_") || f[0].starts_with("TC_")) {
            continue;
        }
        let row = t
            .rows
            .iter()
            .find(|r| &r[0] == f[0])
            .unwrap_or_else(|| panic!("{} listed", f[0]));
        assert_eq!(&row[1], "parameter");
        assert_eq!(num(&row[6]), num(f[2]), "{}", f[0]);
        seen += 1;
    }
    assert!(seen > 50, "{seen} calibration parameters");
}

/// pyulog's ulog2csv writes each float32 in its shortest decimal: the records from those
/// files equal the records from the log itself within half a float32 ulp (6e-8 relative).
#[test]
fn pyulogs_csv_files_give_the_records_of_the_log_itself() {
    let from_csv = import(
        "import/pyulog/log_sensor_gyro_0.csv",
        &[
            "--accel-topic",
            &testdata("import/pyulog/log_sensor_accel_0.csv")
                .display()
                .to_string(),
        ],
    );
    from_csv.success();
    let from_log = import(
        SITL,
        &[
            "--topic",
            "sensor_gyro:0",
            "--accel-topic",
            "sensor_accel:0",
        ],
    );
    from_log.success();
    let (a, b) = (
        Table::parse(&from_csv.stdout),
        Table::parse(&from_log.stdout),
    );
    assert_eq!(a.headers, b.headers);
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        for (u, v) in x.iter().zip(y) {
            close(num(u), num(v), 6e-8, "pyulog CSV against the log");
        }
    }
    let combined = import("import/pyulog/log_sensor_combined_0.csv", &[]);
    combined.success();
    assert_eq!(Table::parse(&combined.stdout).rows.len(), 2028);
    import("import/pyulog/log_sensor_accel_0.csv", &[]).fails(2, "give the gyro's file as PATH");
}

const DF: &str = "dataflash/fixture.bin";

/// The fixture's IMU samples, as its writer made them (lib/flightlog/tests/dataflash_fixture.rs).
fn df_imu(k: usize, i: usize) -> [f64; 7] {
    let t = k as f64 * 0.0025;
    let s = (i as f64 + 1.0) * 0.1;
    [
        s * (t * 7.0).sin(),
        -s * (t * 5.0).cos(),
        0.01 * k as f64,
        0.3 + s,
        -0.2,
        -G + 0.001 * k as f64,
        35.0 + 0.01 * k as f64 + i as f64,
    ]
}

#[test]
fn a_dataflash_log_gives_each_imu_instance_with_its_temperature_and_names_the_cut_end() {
    for inst in [0usize, 1] {
        let topic = format!("IMU:{inst}");
        let out = import(DF, &["--topic", &topic]);
        out.fails(1, "ends inside its last message");
        let t = Table::parse(&out.stdout);
        let names: Vec<&str> = t.headers.iter().collect();
        assert_eq!(names, ["t", "gx", "gy", "gz", "ax", "ay", "az", "temp"]);
        assert_eq!(
            t.rows.len(),
            40,
            "every whole message is written before the cut is named"
        );
        for (k, r) in t.rows.iter().enumerate() {
            let want = df_imu(k, inst).map(|v| f64::from(v as f32));
            assert_eq!(num(&r[0]), (2_000_000 + 2500 * k) as f64 / 1e6);
            for i in 0..3 {
                close(num(&r[1 + i]), want[i].to_degrees(), UNIT_REL, "gyro");
                close(num(&r[4 + i]), want[3 + i] / G, UNIT_REL, "accel");
            }
            assert_eq!(num(&r[7]), want[6]);
        }
        let accepted = import(DF, &["--topic", &topic, "--accept-cut-end"]);
        accepted.success();
        assert!(accepted.stderr.contains("ends inside its last message"));
        assert_eq!(accepted.stdout, out.stdout);
    }
}

/// MAG's milligauss become microtesla (FMTU's 1e-3 to gauss, then 100); ATT's roll, pitch
/// and yaw (body FRD to NED) become a body-to-ENU quaternion that moves the body's axes
/// where the Euler angles, turned into a rotation matrix here and mapped from NED to ENU,
/// put them.
#[test]
fn dataflash_magnetometer_and_attitude_come_in_the_records_frame_and_units() {
    let out = import(
        DF,
        &[
            "--mag-topic",
            "MAG",
            "--attitude-topic",
            "ATT",
            "--accept-cut-end",
        ],
    );
    out.success();
    let t = Table::parse(&out.stdout);
    let (mx, q0) = (t.col("mx"), t.col("ref_q0"));
    let first = &t.rows[0];
    close(num(&first[mx]), 20.0, 1e-15, "200 mG");
    close(num(&first[mx + 1]), -15.0, 1e-15, "-150 mG");
    let (roll, pitch, yaw) = (
        1.25f64.to_radians(),
        3.0f64.to_radians(),
        92.5f64.to_radians(),
    );
    let (cr, sr, cp, sp, cy, sy) = (
        roll.cos(),
        roll.sin(),
        pitch.cos(),
        pitch.sin(),
        yaw.cos(),
        yaw.sin(),
    );
    // Body to NED: Rz(yaw) Ry(pitch) Rx(roll).
    let ned = [
        [cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
        [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
        [-sp, sr * cp, cr * cp],
    ];
    let q = [0, 1, 2, 3].map(|i| num(&first[q0 + i]));
    for axis in 0..3 {
        let e = [0, 1, 2].map(|i| f64::from(u8::from(i == axis)));
        let n = ned.map(|row| row[axis]);
        let want = [n[1], n[0], -n[2]];
        let got = rotate(q, e);
        for i in 0..3 {
            assert!(
                (got[i] - want[i]).abs() < 1e-12,
                "axis {axis}: {got:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn list_of_a_dataflash_log_gives_instances_and_ins_and_compass_parameters() {
    let out = import(DF, &["--list", "--accept-cut-end"]);
    out.success();
    let t = Table::parse(&out.stdout);
    let count = |name: &str| t.rows.iter().find(|r| &r[0] == name).map(|r| num(&r[2]));
    assert_eq!(count("IMU:0"), Some(40.0));
    assert_eq!(count("IMU:1"), Some(40.0));
    assert_eq!(count("MAG:0"), Some(4.0));
    let value = |name: &str| t.rows.iter().find(|r| &r[0] == name).map(|r| num(&r[6]));
    assert_eq!(value("INS_GYROFFS_X"), Some(f64::from(0.0123f32)));
    assert_eq!(value("COMPASS_DIA_X"), Some(f64::from(1.01f32)));
    assert_eq!(value("INS_TCAL1_ENABLE"), Some(1.0));
}

/// The rows of a record stream as numbers (empty fields as NaN).
fn numbers(out: &Output) -> Vec<Vec<f64>> {
    Table::parse(&out.stdout)
        .rows
        .iter()
        .map(|r| {
            r.iter()
                .map(|f| if f.is_empty() { f64::NAN } else { num(f) })
                .collect()
        })
        .collect()
}

#[test]
fn euroc_imu_data_is_read_with_its_nanosecond_clock() {
    let out = import("import/euroc/data.csv", &[]);
    out.success();
    let rows = numbers(&out);
    assert_eq!(rows.len(), 4);
    // By hand from the file's second line: 1403636579 s and 758555392 ns.
    assert_eq!(rows[0][0], 1403636579.0 + 758555392.0 / 1e9);
    close(
        rows[0][1],
        num("-0.099134701513277898").to_degrees(),
        UNIT_REL,
        "w_x",
    );
    close(rows[0][4], num("8.1476917083333333") / G, UNIT_REL, "a_x");
    close(rows[3][6], num("-2.4680069166666665") / G, UNIT_REL, "a_z");
}

#[test]
fn an_xio_file_is_read_as_it_is_in_the_records_units() {
    let out = import("import/xio/sensor_data.csv", &[]);
    out.success();
    let t = Table::parse(&out.stdout);
    let names: Vec<&str> = t.headers.iter().collect();
    assert_eq!(
        names,
        ["t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"]
    );
    let text = std::fs::read_to_string(testdata("import/xio/sensor_data.csv")).unwrap();
    for (line, r) in text.lines().skip(1).zip(&t.rows) {
        let want: Vec<f64> = line.split(',').map(num).collect();
        let got: Vec<f64> = r.iter().map(num).collect();
        assert_eq!(got, want, "deg/s, g and uT are the records' own units");
    }
    assert_eq!(t.rows.len(), 100);
}

/// x-IMU3's folder: Inertial.csv joined with the magnetometer and the temperature at or
/// before each time (worked out here by hand from the fixture's three files).
#[test]
fn an_ximu3_export_folder_is_joined_on_its_timestamps() {
    let out = import("import/ximu3", &["--keep-partial"]);
    out.success();
    let rows = numbers(&out);
    let want: [[f64; 11]; 5] = [
        [
            1.0,
            0.125,
            -0.25,
            0.5,
            0.01,
            -0.02,
            0.998,
            f64::NAN,
            f64::NAN,
            f64::NAN,
            31.5,
        ],
        [
            1.001, 0.1875, -0.3125, 0.4375, 0.011, -0.021, 0.999, 0.25, 0.5, -0.75, 31.5,
        ],
        [
            1.002, 0.25, -0.375, 0.375, 0.012, -0.022, 1.0, 0.25, 0.5, -0.75, 31.5,
        ],
        [
            1.003, 0.3125, -0.4375, 0.3125, 0.013, -0.023, 1.001, 0.3, 0.55, -0.7, 31.5,
        ],
        [
            1.004, 0.375, -0.5, 0.25, 0.014, -0.024, 1.002, 0.3, 0.55, -0.7, 31.75,
        ],
    ];
    assert_eq!(rows.len(), 5);
    for (r, w) in rows.iter().zip(&want) {
        for (a, b) in r.iter().zip(w) {
            assert!(a == b || (a.is_nan() && b.is_nan()), "{r:?} vs {w:?}");
        }
    }
    let partial = import("import/ximu3", &[]);
    partial.success();
    assert_eq!(numbers(&partial).len(), 4);
    assert!(partial.stderr.contains("left out the first 1 record"));
}

#[test]
fn an_imucal_recording_takes_its_times_from_the_sample_rate() {
    import("import/imucal/example_ferraris_session.csv", &[]).fails(2, "--sample-rate-hz");
    let out = import(
        "import/imucal/example_ferraris_session.csv",
        &["--sample-rate-hz", "102.4"],
    );
    out.success();
    let rows = numbers(&out);
    assert_eq!(rows.len(), 200);
    let text =
        std::fs::read_to_string(testdata("import/imucal/example_ferraris_session.csv")).unwrap();
    // n_samples,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z: deg/s as they are, m/s^2 over g.
    for (k, (line, r)) in text.lines().skip(1).zip(&rows).enumerate() {
        let f: Vec<f64> = line.split(',').map(num).collect();
        close(r[0], k as f64 / 102.4, 1e-15, "t");
        assert_eq!(&r[1..4], &f[1..4]);
        for i in 0..3 {
            close(r[4 + i], f[4 + i] / G, UNIT_REL, "acc");
        }
    }
}

#[test]
fn a_layout_file_says_which_column_is_which() {
    let layout = testdata("import/layout/logger.toml").display().to_string();
    let out = import("import/layout/logger.csv", &["--layout", &layout]);
    out.success();
    let rows = numbers(&out);
    // By hand: t from the first sample, counts over 131, milli-g over 1000.
    let want = [
        [0.0, 1.0, -2.0, 0.0, 0.012, -0.003, 1.001, 28.25],
        [
            0.01,
            150.0 / 131.0,
            -250.0 / 131.0,
            16.0 / 131.0,
            0.011,
            -0.004,
            1.0,
            28.25,
        ],
        [
            0.02,
            164.0 / 131.0,
            -240.0 / 131.0,
            33.0 / 131.0,
            0.013,
            -0.002,
            0.999,
            28.5,
        ],
    ];
    assert_eq!(rows.len(), 3);
    for (r, w) in rows.iter().zip(&want) {
        for (a, b) in r.iter().zip(w) {
            close(*a, *b, 1e-15, "layout");
        }
    }
    let bad = scratch("gyro-import").join("bad.toml");
    std::fs::write(&bad, "[gx]\ncolumn = \"wx_raw\"\nunit = \"furlongs\"\n").unwrap();
    import(
        "import/layout/logger.csv",
        &["--layout", bad.to_str().unwrap()],
    )
    .fails(2, "furlongs");
    std::fs::write(&bad, "colour = \"red\"\n").unwrap();
    import(
        "import/layout/logger.csv",
        &["--layout", bad.to_str().unwrap()],
    )
    .fails(2, "colour");
    import("import/layout/logger.csv", &[]).fails(2, "--layout FILE says which column is which");
}
