//! Damaged recordings never panic or hang: every fixture of testdata/bag, cut at random
//! places and with random bytes replaced, is opened, listed and read; each attempt must end
//! with a value or an error within 10 s. The seeds are fixed, so a failure is reproducible.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use gyrocal_bag::msg;

fn testdata(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../testdata")
        .join(rel)
}

/// splitmix64: a fixed sequence of positions and bytes.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Opens, lists and reads `path`, decoding every message of the IMU topic; the outcome
/// itself does not matter, only that there is one.
fn exercise(path: &Path) {
    let Ok(mut rec) = gyrocal_bag::open(path) else {
        return;
    };
    let _ = rec.indexed_topics();
    let _ = rec.list();
    let Ok(mut rec) = gyrocal_bag::open(path) else {
        return;
    };
    let wanted = ["/imu/data".to_string(), "/imu/mag".to_string()];
    let _ = rec.read(&wanted, &mut |w, _, _, enc, data| {
        let ty = if w == 0 {
            msg::MsgType::Imu
        } else {
            msg::MsgType::MagneticField
        };
        let _ = msg::decode(ty, enc, data);
        Ok(())
    });
}

/// Runs [`exercise`] on a thread and fails the test if it has no answer within 10 s (none
/// takes a tenth of that on these small files): a hang must fail, not stall CI.
fn within_time(path: &Path, case: usize) {
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.to_path_buf();
    std::thread::spawn(move || {
        exercise(&p);
        let _ = tx.send(());
    });
    match rx.recv_timeout(std::time::Duration::from_secs(10)) {
        Ok(()) => {}
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
            panic!("case {case} on {}: no answer within 10 s", path.display())
        }
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            panic!("case {case} on {}: the reader panicked", path.display())
        }
    }
}

fn damage_each(fixture: &str, cases: usize, seed: u64) {
    let original = std::fs::read(testdata(fixture)).expect("the fixture");
    // A folder of its own for each call: the tests run on parallel threads.
    let dir =
        std::env::temp_dir().join(format!("gyrocal-bag-hostile-{}-{seed}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let name = Path::new(fixture)
        .file_name()
        .unwrap()
        .to_string_lossy()
        .to_string();
    let path = dir.join(name);
    let mut rng = Rng(seed);
    for case in 0..cases {
        let mut bytes = original.clone();
        match case % 3 {
            0 => bytes.truncate(rng.below(bytes.len())),
            1 => {
                for _ in 0..1 + rng.below(8) {
                    let at = rng.below(bytes.len());
                    bytes[at] = rng.next() as u8;
                }
            }
            _ => {
                // A run of bytes overwritten: a length field or a whole header lost.
                let at = rng.below(bytes.len());
                let end = (at + 1 + rng.below(64)).min(bytes.len());
                for b in &mut bytes[at..end] {
                    *b = rng.next() as u8;
                }
            }
        }
        std::fs::write(&path, &bytes).unwrap();
        within_time(&path, case);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_ros1_bags_end_in_a_value_or_an_error() {
    for (i, f) in ["bag/ros1_plain.bag", "bag/ros1_bz2.bag", "bag/ros1_lz4.bag"]
        .iter()
        .enumerate()
    {
        damage_each(f, 150, 17 + i as u64);
    }
}

#[test]
fn damaged_mcap_files_end_in_a_value_or_an_error() {
    for (i, f) in [
        "bag/mcap_none.mcap",
        "bag/mcap_zstd.mcap",
        "bag/mcap_lz4.mcap",
        "bag/mcap_nosummary.mcap",
    ]
    .iter()
    .enumerate()
    {
        damage_each(f, 150, 101 + i as u64);
    }
}

#[test]
fn damaged_databases_end_in_a_value_or_an_error() {
    damage_each("bag/ros2_sqlite3/ros2_sqlite3.db3", 150, 7);
}

#[test]
fn random_bytes_decode_to_a_value_or_an_error() {
    let mut rng = Rng(3);
    for _ in 0..20_000 {
        let len = rng.below(400);
        let bytes: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
        for ty in [
            msg::MsgType::Imu,
            msg::MsgType::MagneticField,
            msg::MsgType::Temperature,
        ] {
            for enc in [msg::Encoding::Ros1, msg::Encoding::Cdr] {
                let _ = msg::decode(ty, enc, &bytes);
            }
        }
    }
}
