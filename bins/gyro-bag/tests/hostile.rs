//! gyro-bag on recordings made to attack it or damaged on the way: each class of fault has a
//! test here, with the fixed behaviour (contract sections 7 and 8.6). Bombs run under
//! setrlimit (256 MiB of address space, 5 s of CPU) and must end within 5 s of wall time.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use gyrotest::{Output, run, scratch, shell_limited, testdata};

const EXE: &str = env!("CARGO_BIN_EXE_gyro-bag");

/// The memory and time every hostile file must be refused within.
const MEM_MIB: u64 = 256;
const SECONDS: u64 = 5;

fn bag(path: &Path, args: &[&str]) -> Output {
    let mut all = vec![path.to_str().expect("a UTF-8 path")];
    all.extend_from_slice(args);
    run(EXE, &all, "")
}

/// gyro-bag on `path` under the bounds, asserting it ended within them; the run's output.
#[track_caller]
fn bounded(path: &Path, args: &str) -> Output {
    let (out, took) = shell_limited(
        &format!("gyro-bag '{}' {args}", path.display()),
        MEM_MIB,
        SECONDS,
    );
    assert!(
        took.as_secs_f64() < SECONDS as f64,
        "{}: {took:?}\n{}",
        path.display(),
        out.stderr
    );
    out
}

// ---------------------------------------------------------------------------------------------
// Writers of small hostile recordings, from the formats' layouts.

/// A ROS 1 bag that was never closed (index_pos 0) holding one chunk of `compression`
/// whose header states `size` bytes and whose data is `packed`.
fn ros1_bag_with_chunk(compression: &str, size: u32, packed: &[u8]) -> Vec<u8> {
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    let mut h = Vec::new();
    gyrotest::ros1::field(&mut h, "op", &[0x03]);
    gyrotest::ros1::field(&mut h, "index_pos", &0u64.to_le_bytes());
    gyrotest::ros1::field(&mut h, "conn_count", &0u32.to_le_bytes());
    gyrotest::ros1::field(&mut h, "chunk_count", &0u32.to_le_bytes());
    gyrotest::ros1::record(&mut bag, &h, &vec![b' '; 4096 - h.len() - 8]);
    let mut c = Vec::new();
    gyrotest::ros1::field(&mut c, "op", &[0x05]);
    gyrotest::ros1::field(&mut c, "compression", compression.as_bytes());
    gyrotest::ros1::field(&mut c, "size", &size.to_le_bytes());
    gyrotest::ros1::record(&mut bag, &c, packed);
    bag
}

/// A CDR sensor_msgs/msg/Imu with the given stamp and readings.
fn cdr_imu(sec: i32, w: [f64; 3], a: [f64; 3]) -> Vec<u8> {
    let mut b = vec![0x00, 0x01, 0x00, 0x00];
    b.extend(sec.to_le_bytes());
    b.extend(0u32.to_le_bytes());
    b.extend(4u32.to_le_bytes());
    b.extend(b"imu\0");
    // 16 bytes after the encapsulation header: the doubles are aligned already.
    for v in [0.0f64, 0.0, 0.0, 1.0]
        .iter()
        .chain(&[0.0; 9])
        .chain(&w)
        .chain(&[0.0; 9])
        .chain(&a)
        .chain(&[0.0; 9])
    {
        b.extend(v.to_le_bytes());
    }
    b
}

/// An MCAP file (the mcap crate's writer) of Imu messages on /imu, with or without a summary.
fn write_mcap(
    path: &Path,
    messages: &[Vec<u8>],
    compression: Option<mcap::Compression>,
    summary: bool,
) {
    let file = std::fs::File::create(path).unwrap();
    let mut opts = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2");
    if !summary {
        opts = opts
            .emit_summary_records(false)
            .emit_summary_offsets(false)
            .emit_statistics(false)
            .emit_chunk_indexes(false)
            .emit_message_indexes(false);
    }
    let mut w = opts.create(std::io::BufWriter::new(file)).unwrap();
    let schema = w.add_schema("sensor_msgs/msg/Imu", "ros2msg", b"").unwrap();
    let channel = w
        .add_channel(schema, "/imu", "cdr", &Default::default())
        .unwrap();
    for (i, data) in messages.iter().enumerate() {
        let t = 1_000_000_000 * (i as u64 + 1);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i as u32,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
}

/// The top-level records of an MCAP file: (opcode, start, end) after the magic.
fn mcap_records(bytes: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        let end = at + 9 + len;
        if end > bytes.len() {
            break;
        }
        out.push((bytes[at], at, end));
        at = end;
    }
    out
}

/// The top-level records of a ROS 1 bag: (start, end) after the version line.
fn ros1_records(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut at = 13;
    let len_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    while at + 4 <= bytes.len() {
        let data_at = at + 4 + len_at(at);
        if data_at + 4 > bytes.len() {
            break;
        }
        let end = data_at + 4 + len_at(data_at);
        if end > bytes.len() {
            break;
        }
        out.push((at, end));
        at = end;
    }
    out
}

/// A folder holding `metadata.yaml` with `yaml`, and `files` (name, bytes).
fn bag_folder(name: &str, yaml: &str, files: &[(&str, &[u8])]) -> PathBuf {
    let dir = scratch("gyro-bag-hostile").join(name);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("metadata.yaml"), yaml).unwrap();
    for (f, bytes) in files {
        std::fs::write(dir.join(f), bytes).unwrap();
    }
    dir
}

/// rosbag2's metadata for a sqlite3 bag of `paths`.
fn metadata(paths: &[&str]) -> String {
    let list: String = paths.iter().map(|p| format!("  - {p}\n")).collect();
    format!(
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n  compression_format: ''\n  relative_file_paths:\n{list}"
    )
}

fn fixture_db() -> Vec<u8> {
    std::fs::read(testdata("bag/ros2_sqlite3/ros2_sqlite3.db3")).unwrap()
}

/// A ROS 2 database made by `sql` (rusqlite, the same bundled SQLite).
fn db_of(name: &str, sql: &str) -> PathBuf {
    let path = scratch("gyro-bag-hostile").join(name);
    let db = rusqlite::Connection::open(&path).unwrap();
    db.execute_batch(sql).unwrap();
    drop(db);
    path
}

const TOPICS: &str = "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT);
     INSERT INTO topics VALUES (1, '/imu', 'sensor_msgs/msg/Imu', 'cdr', '');";

// ---------------------------------------------------------------------------------------------
// A ROS 2 folder never reaches outside itself.

#[test]
fn storage_files_outside_the_folder_are_refused() {
    let outside = scratch("gyro-bag-hostile").join("elsewhere.db3");
    std::fs::write(&outside, fixture_db()).unwrap();
    let fifo = scratch("gyro-bag-hostile").join("fifo");
    assert!(
        std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let abs = outside.display().to_string();
    let fifo_s = fifo.display().to_string();
    for (case, path, needle) in [
        ("absolute", abs.as_str(), "not a plain path"),
        ("passwd", "/etc/passwd", "not a plain path"),
        ("dev-zero", "/dev/zero", "not a plain path"),
        ("parent", "../elsewhere.db3", "not a plain path"),
        (
            "nested-parent",
            "sub/../../elsewhere.db3",
            "not a plain path",
        ),
        ("fifo", fifo_s.as_str(), "not a plain path"),
    ] {
        let dir = bag_folder(case, &metadata(&[path]), &[]);
        let out = bounded(&dir, "--topic /imu");
        out.fails(2, needle);
        assert!(out.stdout.is_empty(), "{case}: {}", out.stdout);
    }
    // A link inside the folder to a file or a FIFO outside it.
    let dir = bag_folder("link", &metadata(&["link.db3"]), &[]);
    std::os::unix::fs::symlink(&outside, dir.join("link.db3")).unwrap();
    bounded(&dir, "--topic /imu").fails(2, "leads outside the bag's folder");
    let dir = bag_folder("fifo-inside", &metadata(&["pipe.db3"]), &[]);
    std::fs::rename(&fifo, dir.join("pipe.db3")).unwrap();
    bounded(&dir, "--topic /imu").fails(2, "not a regular file");
}

#[test]
fn a_storage_file_named_twice_is_refused() {
    let db = fixture_db();
    let dir = bag_folder(
        "twice",
        &metadata(&["a.db3", "./a.db3"]),
        &[("a.db3", db.as_slice())],
    );
    bag(&dir, &["--topic", "/imu/data"]).fails(2, "twice");
}

#[test]
fn yaml_aliases_and_deep_nesting_are_refused_at_once() {
    // Nine levels of ten aliases each: 10^9 nodes when expanded, from under 1 KB.
    let mut laughs = String::from("a0: &a0 [lol]\n");
    for i in 1..10 {
        let refs = vec![format!("*a{}", i - 1); 10].join(", ");
        laughs.push_str(&format!("a{i}: &a{i} [{refs}]\n"));
    }
    laughs.push_str("rosbag2_bagfile_information: *a9\n");
    assert!(laughs.len() < 1000);
    let dir = bag_folder("laughs", &laughs, &[]);
    bounded(&dir, "--topic /imu").fails(2, "alias");
    // Deep nesting: yaml-rust2's own recursion limit, or ours, whichever comes first.
    let deep = format!("{}{}", "[".repeat(10_000), "]".repeat(10_000));
    let dir = bag_folder("deep", &deep, &[]);
    let out = bounded(&dir, "--topic /imu");
    out.fails(2, "metadata.yaml");
    assert!(
        out.stderr.contains("nested") || out.stderr.contains("recursion limit"),
        "{}",
        out.stderr
    );
    let mapping: String = (0..40)
        .map(|i| format!("{}k{i}:\n", "  ".repeat(i)))
        .collect();
    let dir = bag_folder("deep-mapping", &mapping, &[]);
    bounded(&dir, "--topic /imu").fails(2, "nested more than 32 levels");
}

// ---------------------------------------------------------------------------------------------
// Bombs: a small file that claims or inflates to gigabytes.

#[test]
fn a_compressed_chunk_that_inflates_far_beyond_its_size_is_refused_within_bounds() {
    use std::io::Write;
    let zeros = vec![0u8; 32 << 20];
    let mut bz = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::best());
    bz.write_all(&zeros).unwrap();
    let bz = bz.finish().unwrap();
    let mut lz = lz4_flex::frame::FrameEncoder::new(Vec::new());
    lz.write_all(&zeros).unwrap();
    let lz = lz.finish().unwrap();
    // bz2 packs 32 MiB of zeros into a few hundred bytes; lz4 cannot pack more than about
    // 255 to 1, so its honest chunk is inflated (within the bounds) and found to hold no record.
    assert!(bz.len() * 256 < zeros.len() && lz.len() * 256 > zeros.len());
    for (kind, packed, honest) in [
        ("bz2", &bz, "times its size"),
        ("lz4", &lz, "record header without op"),
    ] {
        let path = scratch("gyro-bag-hostile").join(format!("honest-{kind}.bag"));
        std::fs::write(&path, ros1_bag_with_chunk(kind, zeros.len() as u32, packed)).unwrap();
        bounded(&path, "--topic /imu").fails(1, honest);
        // The largest size a header can state.
        let path = scratch("gyro-bag-hostile").join(format!("claims-{kind}.bag"));
        std::fs::write(&path, ros1_bag_with_chunk(kind, u32::MAX, packed)).unwrap();
        bounded(&path, "--topic /imu").fails(1, "times its size");
        // A small stated size: decompression stops one byte past it.
        let path = scratch("gyro-bag-hostile").join(format!("liar-{kind}.bag"));
        std::fs::write(&path, ros1_bag_with_chunk(kind, 1000, packed)).unwrap();
        bounded(&path, "--topic /imu").fails(1, "its header says 1000");
    }
}

#[test]
fn an_mcap_chunk_that_claims_gigabytes_is_refused_within_bounds() {
    let msgs: Vec<Vec<u8>> = (0..50)
        .map(|i| cdr_imu(i, [0.1; 3], [0.0, 0.0, 9.8]))
        .collect();
    let path = scratch("gyro-bag-hostile").join("claims.mcap");
    write_mcap(&path, &msgs, Some(mcap::Compression::Zstd), false);
    let mut bytes = std::fs::read(&path).unwrap();
    let (_, start, _) = *mcap_records(&bytes)
        .iter()
        .find(|r| r.0 == 0x06)
        .expect("a chunk");
    // The chunk's uncompressed_size: after the opcode, the length and two times.
    let at = start + 9 + 16;
    bytes[at..at + 8].copy_from_slice(&(4u64 << 30).to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let out = bounded(&path, "--topic /imu");
    assert_eq!(out.code, Some(1), "{}", out.stderr);
}

#[test]
fn a_summary_channel_string_that_states_gigabytes_is_refused_within_bounds() {
    // The input the MCAP fuzz target found: one byte of the fixture changed, in a Channel
    // record of the summary, makes its message encoding state 4.1 GB in a record of a few
    // dozen bytes.
    let file = testdata("bag/mcap_zstd.mcap");
    let whole = bag(&file, &["--topic", "/imu/data", "--time", "log"]);
    whole.success();
    let mut bytes = std::fs::read(&file).unwrap();
    bytes[49_403] ^= 0xf5;
    let path = scratch("gyro-bag-hostile").join("summary-channel.mcap");
    std::fs::write(&path, &bytes).unwrap();
    let out = bounded(&path, "--topic /imu/data --time log");
    // The summary's CRC no longer matches, so the data section is read through: every
    // message is there, and the damaged record after them is named.
    assert_prefix(&out, &whole.lines(), "summary channel");
    out.fails(
        1,
        "Channel record's message encoding needs 4110417923 bytes",
    );
    assert_eq!(out.lines().len(), whole.lines().len(), "every message");
    bounded(&path, "--list").fails(1, "Channel record's message encoding");
}

/// An MCAP file of 20 messages in one uncompressed chunk and no summary, with its CRCs zero
/// (not stored), so that a change to its bytes is not given away by a checksum: the path, the
/// bytes and where the chunk record starts.
fn mcap_without_crcs(name: &str) -> (PathBuf, Vec<u8>, usize) {
    let msgs: Vec<Vec<u8>> = (0..20)
        .map(|i| cdr_imu(i, [0.1; 3], [0.0, 0.0, 9.8]))
        .collect();
    let path = scratch("gyro-bag-hostile").join(name);
    write_mcap(&path, &msgs, None, false);
    let mut bytes = std::fs::read(&path).unwrap();
    let records = mcap_records(&bytes);
    let &(_, chunk, _) = records.iter().find(|r| r.0 == 0x06).expect("a chunk");
    let &(_, data_end, _) = records.iter().find(|r| r.0 == 0x0f).expect("a data end");
    // The chunk's uncompressed CRC follows the opcode, the length, two times and a size.
    bytes[chunk + 9 + 24..chunk + 9 + 28].fill(0);
    bytes[data_end + 9..data_end + 13].fill(0);
    (path, bytes, chunk)
}

#[test]
fn a_channel_string_that_overruns_its_record_inside_a_chunk_is_refused_within_bounds() {
    // The topic's length prefix in the chunk's Channel record states 4.1 GB.
    let (path, mut bytes, _) = mcap_without_crcs("chunk-channel.mcap");
    let topic = bytes
        .windows(8)
        .position(|w| w == b"\x04\x00\x00\x00/imu")
        .expect("the topic");
    bytes[topic..topic + 4].copy_from_slice(&0xF5F5_0004u32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let out = bounded(&path, "--topic /imu");
    out.fails(1, "Channel record's topic");
    assert!(out.stderr.contains("4126474244"), "{}", out.stderr);
}

#[test]
fn a_record_longer_than_its_chunk_is_damage_naming_the_chunk() {
    // The fuzz target's finding: a record inside an uncompressed chunk that states more
    // bytes than the chunk has left (the mcap crate's own walk of a chunk underflows there).
    let (path, mut bytes, chunk) = mcap_without_crcs("long-record.mcap");
    // The chunk's records follow its header: two times, a size, the CRC, the compression
    // string (empty) and the compressed size. The first is the Schema; make it a mile long.
    let first = chunk + 9 + 8 + 8 + 8 + 4 + 4 + 8;
    assert_eq!(bytes[first], 0x03, "the chunk starts with its schema");
    bytes[first + 1..first + 9].copy_from_slice(&(1u64 << 20).to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let out = bounded(&path, "--topic /imu");
    out.fails(1, "record at byte 0 of chunk 1 states 1048576 bytes");
    assert!(
        out.stdout.lines().count() <= 1,
        "no message: {}",
        out.stdout
    );
}

#[test]
fn database_views_generated_columns_and_missing_tables_are_refused() {
    let rows = "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);";
    for (case, sql, needle) in [
        (
            "endless-view",
            format!(
                "{TOPICS} CREATE VIEW messages AS WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c) SELECT x AS id, 1 AS topic_id, x AS timestamp, zeroblob(100) AS data FROM c;"
            ),
            "is a view",
        ),
        (
            "zeroblob-view",
            format!(
                "{TOPICS} CREATE VIEW messages AS SELECT 1 AS id, 1 AS topic_id, 0 AS timestamp, zeroblob(900000000) AS data;"
            ),
            "is a view",
        ),
        (
            "topics-view",
            format!(
                "CREATE VIEW topics AS SELECT 1 AS id, '/imu' AS name, 'sensor_msgs/msg/Imu' AS type, 'cdr' AS serialization_format; {rows}"
            ),
            "is a view",
        ),
        (
            "generated",
            format!(
                "{TOPICS} CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB GENERATED ALWAYS AS (zeroblob(900000000)) VIRTUAL); INSERT INTO messages(id, topic_id, timestamp) VALUES (1, 1, 0);"
            ),
            "computed",
        ),
        ("no-topics", rows.to_string(), "no table \"topics\""),
    ] {
        let path = db_of(&format!("{case}.db3"), &sql);
        let out = bounded(&path, "--topic /imu");
        out.fails(2, needle);
        assert!(out.stdout.is_empty(), "{case}: {}", out.stdout);
    }
}

// ---------------------------------------------------------------------------------------------
// Damage is an error, never data.

#[test]
fn a_flipped_bit_in_an_mcap_chunk_is_damage() {
    let mut bytes = std::fs::read(testdata("bag/mcap_none.mcap")).unwrap();
    bytes[1186] ^= 0x40;
    let path = scratch("gyro-bag-hostile").join("flipped.mcap");
    std::fs::write(&path, &bytes).unwrap();
    bag(&path, &["--topic", "/imu/data"]).fails(1, "CRC");
}

/// splitmix64: a fixed sequence of offsets.
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) % n.max(1) as u64) as usize
    }
}

/// The records of `out` are the first records of `whole` (the header included), exactly.
#[track_caller]
fn assert_prefix(out: &Output, whole: &[&str], what: &str) {
    let got = out.lines();
    assert!(got.len() <= whole.len(), "{what}: {} records", got.len());
    for (i, (g, w)) in got.iter().zip(whole).enumerate() {
        assert_eq!(g, w, "{what}: line {i} differs from the whole recording's");
    }
}

#[test]
fn random_flips_in_mcap_files_never_change_a_value() {
    for (file, seed) in [
        ("bag/mcap_none.mcap", 1),
        ("bag/mcap_zstd.mcap", 2),
        ("bag/mcap_lz4.mcap", 3),
        ("bag/mcap_nosummary.mcap", 4),
    ] {
        let original = std::fs::read(testdata(file)).unwrap();
        let whole = bag(&testdata(file), &["--topic", "/imu/data", "--time", "log"]);
        whole.success();
        let whole = whole.lines();
        let mut rng = Rng(seed);
        let path = scratch("gyro-bag-hostile").join("flip.mcap");
        for case in 0..40 {
            let mut bytes = original.clone();
            let at = rng.below(bytes.len());
            bytes[at] ^= 1 << rng.below(8);
            std::fs::write(&path, &bytes).unwrap();
            let out = bag(&path, &["--topic", "/imu/data", "--time", "log"]);
            let what = format!("{file} case {case}, byte {at}");
            match out.code {
                // Nothing changed that the reader uses (an index, a statistic, padding).
                Some(0) => assert_eq!(out.lines(), whole, "{what}"),
                Some(1) | Some(2) => assert_prefix(&out, &whole, &what),
                c => panic!("{what}: exit {c:?}\n{}", out.stderr),
            }
        }
    }
}

#[test]
fn a_recording_cut_anywhere_is_exit_1_with_the_records_before_the_cut() {
    for file in [
        "bag/ros1_plain.bag",
        "bag/ros1_bz2.bag",
        "bag/ros1_lz4.bag",
        "bag/mcap_none.mcap",
        "bag/mcap_zstd.mcap",
        "bag/mcap_nosummary.mcap",
        "bag/ros2_sqlite3/ros2_sqlite3.db3",
    ] {
        let bytes = std::fs::read(testdata(file)).unwrap();
        let whole = bag(&testdata(file), &["--topic", "/imu/data", "--time", "log"]);
        whole.success();
        let whole = whole.lines();
        // Every record boundary, each one byte later (inside the next record), and random
        // offsets.
        let mut cuts: Vec<usize> = if file.ends_with(".bag") {
            ros1_records(&bytes).iter().map(|r| r.1).collect()
        } else if file.ends_with(".mcap") {
            mcap_records(&bytes).iter().map(|r| r.2).collect()
        } else {
            let page = usize::from(u16::from_be_bytes([bytes[16], bytes[17]]));
            (1..bytes.len() / page).map(|p| p * page).collect()
        };
        cuts.extend(cuts.clone().iter().map(|c| c + 1));
        let mut rng = Rng(bytes.len() as u64);
        cuts.extend((0..30).map(|_| rng.below(bytes.len())));
        cuts.retain(|&c| c < bytes.len());
        let path = scratch("gyro-bag-hostile").join(Path::new(file).file_name().unwrap());
        for cut in cuts {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let out = bag(&path, &["--topic", "/imu/data", "--time", "log"]);
            let what = format!("{file} cut at {cut} of {}", bytes.len());
            match out.code {
                Some(1) => assert_prefix(&out, &whole, &what),
                // Too little is left to tell what the file is.
                Some(2) => assert!(out.stdout.is_empty(), "{what}: {}", out.stdout),
                c => panic!("{what}: exit {c:?}\n{}\n{}", out.stdout, out.stderr),
            }
        }
    }
}

#[test]
fn a_cut_inside_the_index_data_after_a_chunk_loses_no_chunk_in_silence() {
    let bytes = std::fs::read(testdata("bag/ros1_lz4.bag")).unwrap();
    let path = scratch("gyro-bag-hostile").join("cut.bag");
    std::fs::write(&path, &bytes[..19000]).unwrap();
    let out = bag(&path, &["--topic", "/imu/data"]);
    out.fails(1, "cut off");
    assert!(
        !out.stderr.contains("every message was read"),
        "{}",
        out.stderr
    );
    bag(&path, &["--list"]).fails(1, "cut off");
}

#[test]
fn a_database_cut_inside_a_page_is_damage() {
    let db = fixture_db();
    let path = scratch("gyro-bag-hostile").join("cut.db3");
    std::fs::write(&path, &db[..db.len() - 300]).unwrap();
    let out = bag(&path, &["--topic", "/imu/data"]);
    out.fails(1, "cut off");
    assert!(out.stdout.is_empty(), "{}", out.stdout);
}

#[test]
fn a_nan_or_infinite_reading_is_an_error_at_its_message() {
    for (bad, shown) in [(f64::NAN, "NaN"), (f64::INFINITY, "inf")] {
        let msgs = vec![
            cdr_imu(1, [0.1, 0.2, 0.3], [0.0, 0.0, 9.8]),
            cdr_imu(2, [0.1, bad, 0.3], [0.0, 0.0, 9.8]),
            cdr_imu(3, [0.1, 0.2, 0.3], [0.0, 0.0, 9.8]),
        ];
        let path = scratch("gyro-bag-hostile").join("nan.mcap");
        write_mcap(&path, &msgs, None, true);
        let out = bag(&path, &["--topic", "/imu"]);
        out.fails(1, &format!("/imu message 2: angular_velocity.y is {shown}"));
        assert_eq!(
            out.lines().len(),
            2,
            "the header and the record before: {}",
            out.stdout
        );
    }
}

#[test]
fn bytes_after_a_message_are_an_error() {
    let mut long = cdr_imu(1, [0.1; 3], [0.0, 0.0, 9.8]);
    long.extend([0u8; 8]);
    let path = scratch("gyro-bag-hostile").join("long.mcap");
    write_mcap(&path, &[long], None, true);
    bag(&path, &["--topic", "/imu"]).fails(1, "8 more than a sensor_msgs/Imu holds");
}

// ---------------------------------------------------------------------------------------------
// What is no recording, and what holds nothing.

#[test]
fn a_pipe_is_refused_as_a_usage_error() {
    let out = gyrotest::shell(&format!(
        "cat '{}' | gyro-bag /dev/stdin --topic /imu/data",
        testdata("bag/ros1_plain.bag").display()
    ));
    out.fails(2, "save it to a file first");
}

#[test]
fn a_database_that_is_not_a_bag_is_a_usage_error() {
    let mut garbage = b"SQLite format 3\0".to_vec();
    garbage.extend([0x5a; 4000]);
    let path = scratch("gyro-bag-hostile").join("garbage.db3");
    std::fs::write(&path, &garbage).unwrap();
    bag(&path, &["--topic", "/imu"]).fails(2, "not a SQLite database");
    let path = db_of("empty-schema.db3", "CREATE TABLE other(x);");
    bag(&path, &["--topic", "/imu"]).fails(2, "no table \"topics\"");
}

#[test]
fn a_topic_without_messages_is_exit_1_naming_it() {
    let path = db_of(
        "no-messages.db3",
        &format!(
            "{TOPICS} CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB);"
        ),
    );
    let out = bag(&path, &["--topic", "/imu"]);
    out.fails(1, "--topic /imu: the topic has 0 messages");
    assert!(
        out.stdout.is_empty(),
        "no header-only output: {}",
        out.stdout
    );
}

#[test]
fn a_wal_database_is_read_without_writing_beside_it() {
    let dir = scratch("gyro-bag-hostile").join("wal");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bag.db3");
    std::fs::write(&path, fixture_db()).unwrap();
    {
        let db = rusqlite::Connection::open(&path).unwrap();
        let mode: String = db
            .query_row("PRAGMA journal_mode=WAL", [], |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal");
    }
    let before: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let out = bag(&path, &["--topic", "/imu/data"]);
    out.success();
    assert_eq!(out.lines().len(), 301);
    let after: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "the folder is as it was");
}
