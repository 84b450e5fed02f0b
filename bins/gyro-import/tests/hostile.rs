//! gyro-import on hostile logs as a program, under a 256 MiB address space and 5 s of CPU:
//! exit 1 after the good records, the place named, never a panic or an abort.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrocal_flightlog::write::ULogWriter;
use gyrotest::{Output, scratch, shell_limited, testdata};

fn bounded(path: &std::path::Path, args: &str) -> Output {
    let (out, took) = shell_limited(&format!("gyro-import '{}' {args}", path.display()), 256, 5);
    assert!(took.as_secs() < 10, "took {took:?}");
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    out
}

#[test]
fn a_log_cut_in_a_message_writes_every_whole_one_then_exits_1() {
    let bytes =
        std::fs::read(testdata("px4/sample_logging_tagged_and_default_params.ulg")).unwrap();
    let p = scratch("gyro-import-hostile").join("cut.ulg");
    std::fs::write(&p, &bytes[..bytes.len() * 2 / 3 + 1]).unwrap();
    let out = bounded(&p, "");
    out.fails(1, "ends inside its last message");
    let records = out.stdout.lines().count() - 1;
    assert!(
        records > 1000 && records < 2028,
        "{records} records before the cut"
    );
    bounded(&p, "--accept-cut-end").success();
}

#[test]
fn formats_that_flatten_into_gigabytes_are_refused_within_bounds() {
    let mut w = ULogWriter::new(Vec::new(), 0).unwrap();
    w.format("s:uint8_t v;").unwrap();
    for i in 0..3000 {
        w.format(&format!("t{i}:uint64_t timestamp;s[60000] x;"))
            .unwrap();
    }
    for i in 0..3000u16 {
        w.subscribe(i, 0, &format!("t{i}")).unwrap();
    }
    let p = scratch("gyro-import-hostile").join("wide.ulg");
    std::fs::write(&p, w.finish().unwrap()).unwrap();
    bounded(&p, "--list").fails(1, "more than a log of this size can state");
}

#[test]
fn a_csv_value_beyond_the_records_range_is_an_error_at_its_line() {
    let p = scratch("gyro-import-hostile").join("euroc.csv");
    let good = "1403636579758555392,0.1,0.2,0.3,0,0,9.8\n";
    std::fs::write(
        &p,
        format!("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n{good}{good}1403636579768555392,1e308,0,0,0,0,9.8\n"),
    )
    .unwrap();
    let out = bounded(&p, "");
    out.fails(1, ":4");
    assert_eq!(
        out.stdout.lines().count(),
        3,
        "the two good records are written"
    );
}

#[test]
fn what_is_no_recording_is_a_usage_error() {
    let p = scratch("gyro-import-hostile").join("noise.bin");
    std::fs::write(&p, [0u8, 159, 146, 150, 7, 7, 7]).unwrap();
    bounded(&p, "").fails(2, "not a recording gyro-import knows");
    let dir = scratch("gyro-import-hostile").join("empty_dir");
    std::fs::create_dir_all(&dir).unwrap();
    bounded(&dir, "").fails(2, "neither a ROS 2 bag");
}

#[test]
fn the_loggers_dropouts_are_named_on_stderr() {
    let mut w = ULogWriter::new(Vec::new(), 0).unwrap();
    w.format("sensor_combined:uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;")
        .unwrap();
    w.subscribe(0, 0, "sensor_combined").unwrap();
    for k in 0u64..4 {
        let mut b = (k * 5000).to_le_bytes().to_vec();
        b.extend([0u8; 24]);
        w.data(0, &b).unwrap();
        if k == 1 {
            w.message(b'O', &250u16.to_le_bytes()).unwrap();
            w.message(b'O', &100u16.to_le_bytes()).unwrap();
        }
    }
    let p = scratch("gyro-import-hostile").join("dropouts.ulg");
    std::fs::write(&p, w.finish().unwrap()).unwrap();
    let out = bounded(&p, "");
    out.success();
    assert!(
        out.stderr.contains("2 dropout(s), 350 ms"),
        "{}",
        out.stderr
    );
    assert_eq!(out.stdout.lines().count(), 5, "every record is written");
}
