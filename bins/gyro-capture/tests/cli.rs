//! gyro-capture run as a program on recorded bytes (`--port FILE` replays them).
//!
//! The expected values come from the protocol's documented scaling (rate `w / 32768 * 2000`
//! deg/s, acceleration `w / 32768 * 16` g, temperature in hundredths of a degree), with words
//! chosen so that the scaled values are exact in binary: the comparisons are exact.

use gyrocal_records::wit::{ACCEL, MAG, RATE, encode};
use gyrotest::{run, run_bytes, scratch};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-capture");

/// A record's cells as numbers, `None` for an empty cell.
fn nums(line: &str) -> Vec<Option<f64>> {
    line.split(',')
        .map(|c| (!c.is_empty()).then(|| c.parse().unwrap_or_else(|e| panic!("{c}: {e}"))))
        .collect()
}

fn some(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().copied().map(Some).collect()
}

/// Accel, field and rate frames for one sample.
fn sample(rate: [i16; 3], acc: [i16; 3], mag: [i16; 3]) -> Vec<u8> {
    let mut v = Vec::new();
    v.extend(encode(ACCEL, [acc[0], acc[1], acc[2], 2512]));
    v.extend(encode(MAG, [mag[0], mag[1], mag[2], 0]));
    v.extend(encode(RATE, [rate[0], rate[1], rate[2], 2512]));
    v
}

#[test]
fn a_replayed_wit_recording_gives_one_record_per_rate_frame_in_documented_units() {
    let mut bytes = sample([16384, -8192, 0], [0, 0, 2048], [100, -200, 300]);
    bytes.extend(sample([-16384, 4096, 1], [2048, 0, 0], [1, 2, 3]));
    let dir = scratch("capture-replay");
    let file = dir.join("imu.bin");
    std::fs::write(&file, &bytes).unwrap();
    let out = run(EXE, &["--port", file.to_str().unwrap(), "--scaled"], "");
    out.success();
    let lines = out.lines();
    assert_eq!(lines[0], "t,gx,gy,gz,ax,ay,az,mx,my,mz,temp,t_dev");
    assert_eq!(lines.len(), 3, "two rate frames, two records: {lines:?}");
    let a = nums(lines[1]);
    // 16384 is half of full scale: 1000 deg/s; -8192 a quarter: -500; 2048 counts are 1 g.
    let want = [1000.0, -500.0, 0.0, 0.0, 0.0, 1.0, 100.0, -200.0, 300.0];
    assert_eq!(a[1..10], some(&want));
    assert_eq!(a[10], Some(25.12));
    assert_eq!(a[11], None, "no time frame, so no device time");
    let b = nums(lines[2]);
    // 4096 counts: 250 deg/s; 1 count: 2000/32768 = 0.06103515625 deg/s exactly.
    assert_eq!(b[1..5], some(&[-1000.0, 250.0, 0.06103515625, 1.0]));
    // The host clock is a Unix time of this century.
    let t = a[0].unwrap();
    assert!(t > 1.6e9 && t < 4.1e9, "t = {t}");
}

#[test]
fn raw_counts_are_written_unless_scaled() {
    let bytes = sample([16384, -8192, 7], [1, 2, 3], [4, 5, 6]);
    let out = run_bytes(EXE, &["--port", "-"], &bytes);
    out.success();
    let lines = out.lines();
    assert_eq!(lines.len(), 2);
    let want = [16384.0, -8192.0, 7.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    assert_eq!(nums(lines[1])[1..10], some(&want));
}

#[test]
fn a_damaged_frame_is_counted_and_never_recorded() {
    let mut bytes = sample([100, 200, 300], [0, 0, 2048], [0, 0, 0]);
    let mut bad = encode(RATE, [111, 222, 333, 0]);
    bad[5] ^= 0x10; // one flipped bit: the checksum fails
    bytes.extend(bad);
    bytes.extend([0x00, 0xFF, 0x55, 0x13]); // garbage, with a header byte that is not one
    bytes.extend(encode(RATE, [400, 500, 600, 0]));
    let out = run_bytes(EXE, &["--port", "-"], &bytes);
    out.success();
    let gx: Vec<Option<f64>> = out.lines()[1..].iter().map(|l| nums(l)[1]).collect();
    assert_eq!(
        gx,
        some(&[100.0, 400.0]),
        "the damaged frame must not appear"
    );
    // Two candidates failed their checksum: the flipped frame and the false header 0x55 0x13;
    // the 11 bytes of the one and the 4 garbage bytes were skipped.
    assert!(
        out.stderr
            .contains("4 frames, 2 bad checksums, 15 bytes skipped"),
        "{}",
        out.stderr
    );
}

#[test]
fn the_csv_protocol_records_lines_of_three_six_or_nine_numbers() {
    let text = "gx,gy,gz\n1,2,3\n4,5,6,0,0,1\nnot,a,line\n7,8,9,0,0,1,10,20,30\n1,2\n";
    let out = run(EXE, &["--port", "-", "--protocol", "csv"], text);
    out.success();
    let lines = out.lines();
    assert_eq!(lines.len(), 4, "{lines:?}");
    let mut first = some(&[1.0, 2.0, 3.0]);
    first.push(None);
    assert_eq!(nums(lines[1])[1..5], first);
    assert_eq!(nums(lines[2])[1..7], some(&[4.0, 5.0, 6.0, 0.0, 0.0, 1.0]));
    assert_eq!(nums(lines[3])[7..10], some(&[10.0, 20.0, 30.0]));
    // The header, the words and the short line.
    assert!(
        out.stderr.contains("3 lines not understood"),
        "{}",
        out.stderr
    );
}

#[test]
fn bad_usage_exits_2() {
    run(EXE, &[], "").fails(2, "--port");
    run(EXE, &["--port", "/nonexistent/imu"], "").fails(2, "/nonexistent/imu");
    run(EXE, &["--port", "-", "--duration", "0"], "").fails(2, "--duration");
    run(EXE, &["--port", "-", "--protocol", "nmea"], "").fails(2, "nmea");
}
