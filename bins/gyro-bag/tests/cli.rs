//! gyro-bag run as a program on the fixtures of testdata/bag.
//!
//! The fixtures were written once by make_fixtures.py with the Python `rosbags` and `mcap`
//! packages from 300 samples of BROAD; messages.csv holds what every message carries (the
//! float written, its repr, and the times in integer nanoseconds). The expected records are
//! built here from messages.csv by the contract's rules alone (section 8.6: rad/s times
//! 180/pi, m/s^2 over 9.80665, tesla times 1e6, the latest magnetometer and temperature at or
//! before each record), so every format is checked against one independent truth.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

/// The fixtures' three topics, each in its column.
const ALL_TOPICS: &[&str] = &[
    "--topic",
    "/imu/data",
    "--mag-topic",
    "/imu/mag",
    "--temp-topic",
    "/imu/temp",
];

use gyrotest::{Output, run, scratch, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-bag");

/// Every recording of the fixture set, each the same messages.
const RECORDINGS: [&str; 10] = [
    "bag/ros1_plain.bag",
    "bag/ros1_bz2.bag",
    "bag/ros1_lz4.bag",
    "bag/ros2_sqlite3",
    "bag/ros2_mcap",
    "bag/mcap_none.mcap",
    "bag/mcap_zstd.mcap",
    "bag/mcap_lz4.mcap",
    "bag/mcap_be.mcap",
    "bag/mcap_nosummary.mcap",
];

/// Values are converted by one multiplication or division each: 1e-12 relative leaves room
/// for a different but correct order of operations (a few ulp) and nothing else.
const REL: f64 = 1e-12;

#[derive(Debug, Clone)]
struct Message {
    topic: String,
    stamp_ns: i64,
    log_ns: i64,
    v: Vec<f64>,
}

/// gyro-bag on a recording with the flags given.
fn bag(path: &std::path::Path, args: &[&str]) -> Output {
    let mut all = vec![path.to_str().expect("a UTF-8 path")];
    all.extend_from_slice(args);
    run(EXE, &all, "")
}

fn messages() -> Vec<Message> {
    let text = std::fs::read_to_string(testdata("bag/messages.csv")).expect("messages.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Message {
                topic: f[1].to_string(),
                stamp_ns: f[2].parse().unwrap(),
                log_ns: f[3].parse().unwrap(),
                v: f[4..]
                    .iter()
                    .filter(|s| !s.is_empty())
                    .map(|s| s.parse().unwrap())
                    .collect(),
            }
        })
        .collect()
}

/// One topic's messages in time order (stable: equal times keep the file's order).
fn topic(all: &[Message], name: &str, log: bool) -> Vec<(i64, Vec<f64>)> {
    let mut m: Vec<(i64, Vec<f64>)> = all
        .iter()
        .filter(|m| m.topic == name)
        .map(|m| (if log { m.log_ns } else { m.stamp_ns }, m.v.clone()))
        .collect();
    m.sort_by_key(|m| m.0);
    m
}

/// The latest sample at or before `t`.
fn latest(list: &[(i64, Vec<f64>)], t: i64) -> Option<&Vec<f64>> {
    list.iter().rev().find(|(s, _)| *s <= t).map(|(_, v)| v)
}

/// The records the contract asks for by default (section 8.6): those of
/// [`expected_partial`] for which every joined topic has a value.
fn expected(
    imu: &str,
    accel: Option<&str>,
    mag: bool,
    temp: bool,
    log: bool,
) -> Vec<(i64, Vec<Option<f64>>)> {
    let mut all = expected_partial(imu, accel, mag, temp, log);
    all.retain(|(_, v)| v.iter().all(Option::is_some));
    all
}

/// The records with `--keep-partial`: (t in ns, the values, None where empty).
fn expected_partial(
    imu: &str,
    accel: Option<&str>,
    mag: bool,
    temp: bool,
    log: bool,
) -> Vec<(i64, Vec<Option<f64>>)> {
    let all = messages();
    let mags = topic(&all, "/imu/mag", log);
    let temps = topic(&all, "/imu/temp", log);
    let accels = accel.map(|a| topic(&all, a, log));
    topic(&all, imu, log)
        .into_iter()
        .map(|(t, v)| {
            let mut r: Vec<Option<f64>> = v[..3]
                .iter()
                .map(|w| Some(w * 180.0 / std::f64::consts::PI))
                .collect();
            let a = match &accels {
                Some(list) => latest(list, t).map(|a| a[3..6].to_vec()),
                None => Some(v[3..6].to_vec()),
            };
            match a {
                Some(a) => r.extend(a.iter().map(|x| Some(x / 9.80665))),
                None => r.extend([None; 3]),
            }
            if mag {
                match latest(&mags, t) {
                    Some(m) => r.extend(m.iter().map(|x| Some(x * 1e6))),
                    None => r.extend([None; 3]),
                }
            }
            if temp {
                r.push(latest(&temps, t).map(|x| x[0]));
            }
            (t, r)
        })
        .collect()
}

/// A record as read back: t in seconds and the other columns, None where empty.
type Got = (f64, Vec<Option<f64>>);

fn parse(out: &Output) -> (Vec<String>, Vec<Got>) {
    let mut lines = out.stdout.lines();
    let header = lines
        .next()
        .expect("a header")
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| {
            let f: Vec<Option<f64>> = l
                .split(',')
                .map(|s| (!s.is_empty()).then(|| s.parse().expect("a number")))
                .collect();
            (f[0].expect("t"), f[1..].to_vec())
        })
        .collect();
    (header, rows)
}

#[track_caller]
fn assert_records(got: &[Got], want: &[(i64, Vec<Option<f64>>)], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: record count");
    for (i, ((t, g), (tn, w))) in got.iter().zip(want).enumerate() {
        // f64 seconds near 40 s resolve 7e-15 s: the nanosecond comes back exactly.
        assert_eq!((t * 1e9).round() as i64, *tn, "{what}: record {i}: t = {t}");
        assert_eq!(g.len(), w.len(), "{what}: record {i}: columns");
        for (c, (g, w)) in g.iter().zip(w).enumerate() {
            match (g, w) {
                (Some(g), Some(w)) => assert!(
                    (g - w).abs() <= REL * w.abs(),
                    "{what}: record {i} column {c}: {g} against {w}"
                ),
                (None, None) => {}
                _ => panic!("{what}: record {i} column {c}: {g:?} against {w:?}"),
            }
        }
    }
}

#[test]
fn every_format_gives_back_the_messages() {
    let want = expected("/imu/data", None, true, true, false);
    let left_out = 300 - want.len();
    assert!(
        left_out > 0,
        "the fixture's first records precede the first temperature"
    );
    // The fixture's stamps are out of file order (make_fixtures.py swaps every 60th pair),
    // so a reader that kept the file's order would fail here.
    let all = messages();
    let stamps: Vec<i64> = all
        .iter()
        .filter(|m| m.topic == "/imu/data")
        .map(|m| m.stamp_ns)
        .collect();
    assert!(stamps.windows(2).any(|w| w[1] < w[0]));
    for rec in RECORDINGS {
        let path = testdata(rec);
        let out = bag(&path, ALL_TOPICS);
        out.success();
        assert!(
            out.stderr
                .contains(&format!("left out the first {left_out} record(s)")),
            "{rec}: {}",
            out.stderr
        );
        let (header, rows) = parse(&out);
        assert_eq!(
            header,
            [
                "t", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz", "temp"
            ],
            "{rec}"
        );
        assert_records(&rows, &want, rec);
    }
}

#[test]
fn log_time_gives_the_recorders_order() {
    let want = expected("/imu/data", None, true, false, true);
    for rec in [
        "bag/ros1_lz4.bag",
        "bag/ros2_sqlite3",
        "bag/mcap_zstd.mcap",
        "bag/mcap_nosummary.mcap",
    ] {
        let path = testdata(rec);
        let out = bag(
            &path,
            &[
                "--topic",
                "/imu/data",
                "--mag-topic",
                "/imu/mag",
                "--time",
                "log",
            ],
        );
        out.success();
        assert_records(&parse(&out).1, &want, rec);
    }
}

#[test]
fn accelerometer_and_gyro_on_separate_topics_are_joined() {
    // /cam/accel publishes every third sample, 0.4 ms after it: the first gyro records have
    // no accelerometer yet (left out, or empty with --keep-partial), the others the latest
    // one.
    let want = expected("/cam/gyro", Some("/cam/accel"), false, false, false);
    let partial = expected_partial("/cam/gyro", Some("/cam/accel"), false, false, false);
    assert!(partial[0].1[3].is_none());
    assert!(want.len() < partial.len());
    for rec in ["bag/ros1_bz2.bag", "bag/ros2_mcap", "bag/mcap_be.mcap"] {
        let path = testdata(rec);
        let out = bag(
            &path,
            &["--topic", "/cam/gyro", "--accel-topic", "/cam/accel"],
        );
        out.success();
        assert_records(&parse(&out).1, &want, rec);
        let out = bag(
            &path,
            &[
                "--topic",
                "/cam/gyro",
                "--accel-topic",
                "/cam/accel",
                "--keep-partial",
            ],
        );
        out.success();
        assert_records(&parse(&out).1, &partial, rec);
    }
}

#[test]
fn ndjson_output_holds_the_same_values() {
    let path = testdata("bag/mcap_lz4.mcap");
    let csv = bag(&path, &["--topic", "/imu/data", "--mag-topic", "/imu/mag"]);
    let nd = bag(
        &path,
        &[
            "--topic",
            "/imu/data",
            "--mag-topic",
            "/imu/mag",
            "--output",
            "ndjson",
        ],
    );
    nd.success();
    let (header, rows) = parse(&csv);
    let lines: Vec<&str> = nd.stdout.lines().collect();
    assert_eq!(lines.len(), rows.len());
    // The sixth record has a magnetometer value (the first comes with the second record).
    let first = &lines[5];
    for (name, v) in header.iter().skip(1).zip(&rows[5].1) {
        let v = v.expect("a value");
        let needle = format!("\"{name}\":");
        let at = first
            .find(&needle)
            .unwrap_or_else(|| panic!("{name} in {first}"))
            + needle.len();
        let end = first[at..].find([',', '}']).unwrap() + at;
        assert_eq!(first[at..end].parse::<f64>().unwrap(), v, "{name}");
    }
}

/// The topics of messages.csv with their counts and log-time spans.
fn listed_truth() -> Vec<(String, u64, i64, i64)> {
    let mut out: Vec<(String, u64, i64, i64)> = Vec::new();
    for m in messages() {
        match out.iter_mut().find(|t| t.0 == m.topic) {
            Some(t) => {
                t.1 += 1;
                t.2 = t.2.min(m.log_ns);
                t.3 = t.3.max(m.log_ns);
            }
            None => out.push((m.topic.clone(), 1, m.log_ns, m.log_ns)),
        }
    }
    out
}

#[test]
fn list_gives_topics_types_counts_rates_and_spans() {
    let truth = listed_truth();
    for rec in RECORDINGS {
        let path = testdata(rec);
        let out = bag(&path, &["--list"]);
        out.success();
        let lines = out.lines();
        assert_eq!(
            lines[0], "topic,type,messages,rate_hz,start_s,end_s",
            "{rec}"
        );
        assert_eq!(lines.len(), truth.len() + 1, "{rec}");
        for (name, n, first, last) in &truth {
            let row = lines
                .iter()
                .find(|l| l.starts_with(&format!("{name},")))
                .unwrap_or_else(|| panic!("{rec}: {name} listed"));
            let f: Vec<&str> = row.split(',').collect();
            let ty = f[1].replace("/msg/", "/");
            let want_ty = match name.as_str() {
                "/imu/mag" => "sensor_msgs/MagneticField",
                "/imu/temp" => "sensor_msgs/Temperature",
                "/chatter" => "std_msgs/String",
                _ => "sensor_msgs/Imu",
            };
            assert_eq!(ty, want_ty, "{rec} {name}");
            assert_eq!(f[2].parse::<u64>().unwrap(), *n, "{rec} {name}");
            let start: f64 = f[4].parse().unwrap();
            let end: f64 = f[5].parse().unwrap();
            assert_eq!((start * 1e9).round() as i64, *first, "{rec} {name} start");
            assert_eq!((end * 1e9).round() as i64, *last, "{rec} {name} end");
            let rate: f64 = f[3].parse().unwrap();
            // The same integers through the same formula: only the seconds' f64 rounding
            // (a few ulp of 1 s) separates them.
            let want_rate = (*n - 1) as f64 / ((last - first) as f64 * 1e-9);
            assert!(
                (rate - want_rate).abs() <= 1e-9 * want_rate,
                "{rec} {name} rate {rate}"
            );
        }
    }
}

fn cut(name: &str, from: &str, keep: impl Fn(&[u8]) -> usize) -> PathBuf {
    let bytes = std::fs::read(testdata(from)).unwrap();
    let n = keep(&bytes);
    let path = scratch("gyro-bag").join(name);
    std::fs::write(&path, &bytes[..n]).unwrap();
    path
}

/// The bag header's index_pos field (record at byte 13: header length, then `name=value`s).
fn index_pos(bag: &[u8]) -> usize {
    let field = b"index_pos=";
    let at = bag.windows(field.len()).position(|w| w == field).unwrap() + field.len();
    u64::from_le_bytes(bag[at..at + 8].try_into().unwrap()) as usize
}

#[test]
fn a_bag_whose_index_is_cut_off_is_scanned_whole() {
    // Every message is read, and the cut is still damage (exit 1), named as a cut in the
    // index.
    let path = cut("index_cut.bag", "bag/ros1_plain.bag", |b| index_pos(b) + 40);
    let out = bag(&path, &["--topic", "/imu/data"]);
    out.fails(1, "every message was read");
    assert!(out.stderr.contains("scanning the chunks"), "{}", out.stderr);
    assert_records(
        &parse(&out).1,
        &expected("/imu/data", None, false, false, false)
            .iter()
            .map(|(t, v)| (*t, v[..6].to_vec()))
            .collect::<Vec<_>>(),
        "index cut",
    );
    // The index's total loss (the header says the bag was never closed) is the same.
    let mut bytes = std::fs::read(testdata("bag/ros1_plain.bag")).unwrap();
    let field = b"index_pos=";
    let at = bytes.windows(field.len()).position(|w| w == field).unwrap() + field.len();
    bytes[at..at + 8].copy_from_slice(&0u64.to_le_bytes());
    let open = scratch("gyro-bag").join("unclosed.bag");
    std::fs::write(&open, &bytes).unwrap();
    let out = bag(&open, &["--topic", "/imu/data"]);
    out.success();
    assert_eq!(out.lines().len(), 301);
    assert!(out.stderr.contains("not closed"), "{}", out.stderr);
}

/// Records written before a damage are a time-ordered subset of the whole set, each exact.
#[track_caller]
fn assert_partial(out: &Output, what: &str) -> usize {
    let want = expected("/imu/data", None, false, false, false);
    let rows = parse(out).1;
    // A cut at 60 % of a file leaves about 60 % of its chunks whole (each holds 16 KiB of
    // messages, compressed or not): about 180 of the 300 Imu records (179 from the plain bag).
    // At least 50 shows the records before the damage were written; all 300, that it was seen.
    assert!(
        rows.len() >= 50 && rows.len() < 300,
        "{what}: {} records",
        rows.len()
    );
    let mut last = f64::NEG_INFINITY;
    for (t, v) in &rows {
        assert!(*t >= last, "{what}: time order");
        last = *t;
        let tn = (t * 1e9).round() as i64;
        let (_, w) = want
            .iter()
            .find(|(s, _)| *s == tn)
            .unwrap_or_else(|| panic!("{what}: t {t} is a message's"));
        for (g, w) in v.iter().zip(w) {
            assert!((g.unwrap() - w.unwrap()).abs() <= REL * w.unwrap().abs());
        }
    }
    rows.len()
}

#[test]
fn a_truncated_chunk_is_exit_1_after_the_records_before_it() {
    for from in ["bag/ros1_plain.bag", "bag/ros1_bz2.bag", "bag/ros1_lz4.bag"] {
        let path = cut("chunk_cut.bag", from, |b| b.len() * 6 / 10);
        let out = bag(&path, &["--topic", "/imu/data"]);
        out.fails(1, "chunk truncated");
        assert!(out.stderr.contains("gyro-bag: "), "{}", out.stderr);
        assert_partial(&out, from);
    }
}

#[test]
fn a_truncated_mcap_is_exit_1_after_the_records_before_it() {
    for from in [
        "bag/mcap_zstd.mcap",
        "bag/mcap_none.mcap",
        "bag/mcap_nosummary.mcap",
    ] {
        let path = cut("cut.mcap", from, |b| b.len() * 6 / 10);
        let out = bag(&path, &["--topic", "/imu/data"]);
        out.fails(1, "every message before it was written");
        assert_partial(&out, from);
    }
}

#[test]
fn a_damaged_chunk_is_exit_1() {
    // Bytes of the second chunk's compressed data overwritten: bz2's block CRC catches it.
    let mut bytes = std::fs::read(testdata("bag/ros1_bz2.bag")).unwrap();
    let marker = b"compression=bz2";
    let second = bytes
        .windows(marker.len())
        .enumerate()
        .filter(|(_, w)| *w == marker)
        .nth(1)
        .unwrap()
        .0;
    for b in &mut bytes[second + 200..second + 260] {
        *b ^= 0x5a;
    }
    let path = scratch("gyro-bag").join("damaged.bag");
    std::fs::write(&path, &bytes).unwrap();
    let out = bag(&path, &["--topic", "/imu/data"]);
    out.fails(1, "bz2 chunk does not decompress");
}

#[test]
fn a_damaged_database_is_exit_1() {
    let dir = scratch("gyro-bag").join("db_cut");
    std::fs::create_dir_all(&dir).unwrap();
    let db = std::fs::read(testdata("bag/ros2_sqlite3/ros2_sqlite3.db3")).unwrap();
    std::fs::write(dir.join("ros2_sqlite3.db3"), &db[..db.len() / 2]).unwrap();
    std::fs::copy(
        testdata("bag/ros2_sqlite3/metadata.yaml"),
        dir.join("metadata.yaml"),
    )
    .unwrap();
    let out = bag(&dir, &["--topic", "/imu/data"]);
    out.fails(1, "the database is cut off");
}

#[test]
fn a_bag_of_several_files_is_read_in_order() {
    // The sqlite3 fixture split in two files at its 400th message, as rosbag2 splits a long
    // recording; metadata.yaml lists both.
    let dir = scratch("gyro-bag").join("split");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let src = testdata("bag/ros2_sqlite3/ros2_sqlite3.db3");
    for (name, keep) in [("part_0.db3", "id <= 400"), ("part_1.db3", "id > 400")] {
        std::fs::copy(&src, dir.join(name)).unwrap();
        let db = rusqlite::Connection::open(dir.join(name)).unwrap();
        db.execute(&format!("DELETE FROM messages WHERE NOT ({keep})"), [])
            .unwrap();
    }
    let meta = std::fs::read_to_string(testdata("bag/ros2_sqlite3/metadata.yaml"))
        .unwrap()
        .replace(
            "  relative_file_paths:\n  - ros2_sqlite3.db3",
            "  relative_file_paths:\n  - part_0.db3\n  - part_1.db3",
        );
    assert!(meta.contains("part_1.db3"));
    std::fs::write(dir.join("metadata.yaml"), meta).unwrap();
    let out = bag(&dir, ALL_TOPICS);
    out.success();
    assert_records(
        &parse(&out).1,
        &expected("/imu/data", None, true, true, false),
        "split",
    );
    let list = bag(&dir, &["--list"]);
    list.success();
    assert!(
        list.stdout.contains("/imu/data,sensor_msgs/msg/Imu,300,"),
        "{}",
        list.stdout
    );
}

#[test]
fn a_topic_that_is_absent_or_of_another_type_is_exit_2() {
    for rec in RECORDINGS {
        let path = testdata(rec);
        let p = path.to_str().unwrap();
        let out = run(EXE, &[p, "--topic", "/imu"], "");
        out.fails(2, "--topic /imu: no such topic");
        assert!(
            out.stderr.contains("/imu/data (sensor_msgs/"),
            "{rec}: {}",
            out.stderr
        );
        assert!(out.stdout.is_empty());
        run(EXE, &[p, "--topic", "/imu/mag"], "").fails(2, "--topic /imu/mag: is sensor_msgs/");
        run(
            EXE,
            &[p, "--topic", "/imu/data", "--mag-topic", "/cam/gyro"],
            "",
        )
        .fails(2, "not sensor_msgs/MagneticField");
        run(EXE, &[p, "--topic", "/chatter"], "").fails(2, "String, not sensor_msgs/Imu");
    }
}

#[test]
fn what_is_no_recording_is_exit_2() {
    // gyro-bag is gyro-import: a CSV file is a recording too, of one source that PATH names.
    let csv = testdata("broad/slow_rotation_B_cut.csv");
    bag(&csv, &["--topic", "/imu"]).fails(2, "a CSV file is one source");
    run(EXE, &["/no/such/file.bag", "--topic", "/imu"], "").fails(2, "/no/such/file.bag");
    let empty = scratch("gyro-bag").join("empty.bag");
    std::fs::write(&empty, b"").unwrap();
    bag(&empty, &["--topic", "/imu"]).fails(2, "not a recording gyro-import knows");
    let garbage = scratch("gyro-bag").join("garbage.bag");
    std::fs::write(&garbage, b"\x00\x01\x02binary").unwrap();
    bag(&garbage, &["--topic", "/imu"]).fails(2, "not a recording gyro-import knows");
    let dir = scratch("gyro-bag").join("not_a_bag_dir");
    std::fs::create_dir_all(&dir).unwrap();
    bag(&dir, &["--topic", "/imu"]).fails(2, "neither a ROS 2 bag");
    let old = scratch("gyro-bag").join("old.bag");
    std::fs::write(&old, b"#ROSBAG V1.2\n....").unwrap();
    bag(&old, &["--topic", "/imu"]).fails(2, "only 2.0 is read");
    // Flags: --topic is needed unless --list; one topic cannot serve two roles.
    let plain = testdata("bag/ros1_plain.bag");
    bag(&plain, &[]).fails(2, "--topic");
    bag(
        &plain,
        &["--topic", "/imu/data", "--accel-topic", "/imu/data"],
    )
    .fails(2, "name the same topic");
}
