//! Both readers on damaged and crafted logs (contract section 7): every cut of a log, byte
//! flips, and files written to lie about their lengths, nesting and offsets. A reader may
//! refuse or stop, naming the place; it never panics, and what it hands over before it
//! stops is what the whole file gives, in order.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use gyrocal_flightlog::dataflash::DataFlash;
use gyrocal_flightlog::ulog::{End, Event, ULog};
use gyrocal_flightlog::write::{DataFlashWriter, ULogWriter, Value};
use gyrotest::{scratch, testdata};

/// What a ULog read hands over: (slot, offset) of every data message, how it ended.
fn ulog_read(path: &Path) -> Result<(Vec<(usize, u64)>, End), String> {
    let mut log = ULog::open(path).map_err(|e| e.to_string())?;
    let mut got = Vec::new();
    let r = log.read(&mut |e| {
        if let Event::Data(d) = e {
            got.push((d.slot, d.offset));
        }
        Ok(true)
    });
    match r {
        Ok((_, end)) => Ok((got, end)),
        Err(e) => Err(format!("{e} after {} messages", got.len())),
    }
}

fn df_read(path: &Path) -> Result<(Vec<(u8, u64)>, End), String> {
    let mut log = DataFlash::open(path).map_err(|e| e.to_string())?;
    let mut got = Vec::new();
    let end = log
        .read(&mut |m| {
            got.push((m.format.type_id, m.offset));
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    Ok((got, end))
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = scratch("flightlog-hostile").join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Cut anywhere, a log gives the messages before the cut and says where it ends; cut inside
/// its definitions, it is refused with the offset named.
#[test]
fn every_cut_of_a_log_gives_the_messages_before_it_and_names_the_end() {
    let full_path = testdata("px4/sample_logging_tagged_and_default_params.ulg");
    let bytes = std::fs::read(&full_path).unwrap();
    let (full, end) = ulog_read(&full_path).unwrap();
    assert_eq!(end, End::Whole);
    let step = bytes.len() / 400;
    for cut in (0..bytes.len())
        .step_by(step)
        .chain([17, 18, 19, bytes.len() - 1])
    {
        let p = write("cut.ulg", &bytes[..cut]);
        match ulog_read(&p) {
            Ok((got, end)) => {
                assert!(got.len() <= full.len());
                assert_eq!(&full[..got.len()], &got[..], "cut at {cut}");
                if cut < bytes.len() {
                    assert!(
                        matches!(end, End::Cut(at) if at < cut as u64)
                            || got.len() == full.len()
                            || end == End::Whole,
                        "cut at {cut}: {end:?}"
                    );
                }
            }
            Err(e) => assert!(
                e.contains("offset") || e.contains("not a ULog"),
                "cut at {cut}: {e}"
            ),
        }
    }
    let fixture = std::fs::read(testdata("dataflash/fixture.bin")).unwrap();
    let (full, _) = df_read(&testdata("dataflash/fixture.bin")).unwrap();
    for cut in 0..fixture.len() {
        let p = write("cut.bin", &fixture[..cut]);
        match df_read(&p) {
            Ok((got, end)) => {
                assert_eq!(&full[..got.len()], &got[..], "cut at {cut}");
                assert!(end == End::Whole || matches!(end, End::Cut(_)));
            }
            Err(e) => assert!(e.contains("not a DataFlash log"), "cut at {cut}: {e}"),
        }
    }
}

/// A tiny linear congruential generator: the flips are the same on every run.
fn lcg(state: &mut u64) -> u64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    *state >> 33
}

/// A flipped byte anywhere is read past or refused, never a panic; both readers.
#[test]
fn flipped_bytes_are_refused_or_read_past_without_a_panic() {
    let mut state = 7;
    let logs = [
        (testdata("px4/sample_appended_multiple.ulg"), true),
        (testdata("dataflash/fixture.bin"), false),
    ];
    for (path, is_ulog) in logs {
        let bytes = std::fs::read(&path).unwrap();
        for _ in 0..300 {
            let mut b = bytes.clone();
            let at = (lcg(&mut state) as usize) % b.len();
            b[at] ^= 1 + (lcg(&mut state) % 255) as u8;
            let p = write(if is_ulog { "flip.ulg" } else { "flip.bin" }, &b);
            let r = if is_ulog {
                ulog_read(&p).map(|r| r.0.len())
            } else {
                df_read(&p).map(|r| r.0.len())
            };
            if let Err(e) = r {
                assert!(
                    e.contains("offset") || e.contains("not a") || e.contains("incompatible"),
                    "flip at {at}: {e}"
                );
            }
        }
    }
}

fn ulog(build: impl FnOnce(&mut ULogWriter<Vec<u8>>)) -> Vec<u8> {
    let mut w = ULogWriter::new(Vec::new(), 0).unwrap();
    build(&mut w);
    w.finish().unwrap()
}

#[test]
fn a_format_that_contains_itself_or_outgrows_a_message_is_refused_at_its_subscription() {
    let cyclic = ulog(|w| {
        w.format("a:uint64_t timestamp;b x;").unwrap();
        w.format("b:a y;").unwrap();
        w.subscribe(1, 0, "a").unwrap();
    });
    let e = ulog_read(&write("cyclic.ulg", &cyclic)).unwrap_err();
    assert!(e.contains("contains itself") && e.contains("offset"), "{e}");
    let huge = ulog(|w| {
        w.format("a:uint64_t timestamp;b[65535] x;").unwrap();
        w.format("b:c[65535] y;").unwrap();
        w.format("c:double[65535] z;").unwrap();
        w.subscribe(1, 0, "a").unwrap();
    });
    assert!(
        ulog_read(&write("huge.ulg", &huge))
            .unwrap_err()
            .contains("larger than a message")
    );
    // Small in bytes and in size, but 60,000 one-byte structures to a format, many times
    // over: the field budget, proportional to the file, refuses it.
    let wide = ulog(|w| {
        w.format("s:uint8_t v;").unwrap();
        for i in 0..2000 {
            w.format(&format!("t{i}:uint64_t timestamp;s[60000] x;"))
                .unwrap();
        }
        for i in 0..2000u16 {
            w.subscribe(i, 0, &format!("t{i}")).unwrap();
        }
    });
    let e = ulog_read(&write("wide.ulg", &wide)).unwrap_err();
    assert!(e.contains("more than a log of this size can state"), "{e}");
}

#[test]
fn flag_bits_that_lie_are_refused() {
    let mut flags = [0u8; 40];
    flags[8] = 1; // data appended
    flags[16..24].copy_from_slice(&(1u64 << 63).to_le_bytes());
    let mut bytes = ulog(|_| {});
    // Replace the writer's flag bits (after the 16-byte header and the 3-byte message header).
    bytes[19..59].copy_from_slice(&flags);
    let e = ulog_read(&write("offsets.ulg", &bytes)).unwrap_err();
    assert!(e.contains("appended-data offsets"), "{e}");
    let mut unknown = bytes.clone();
    unknown[19..59].copy_from_slice(&[0; 40]);
    unknown[19 + 9] = 4;
    assert!(
        ulog_read(&write("incompat.ulg", &unknown))
            .unwrap_err()
            .contains("incompatible flags")
    );
}

#[test]
fn data_that_no_subscription_made_or_of_the_wrong_size_is_damage() {
    let orphan = ulog(|w| {
        w.format("a:uint64_t timestamp;float x;").unwrap();
        w.subscribe(1, 0, "a").unwrap();
        w.data(1, &[0; 12]).unwrap();
        w.data(9, &[0; 12]).unwrap();
    });
    let e = ulog_read(&write("orphan.ulg", &orphan)).unwrap_err();
    assert!(
        e.contains("message id 9") && e.contains("after 1 messages"),
        "{e}"
    );
    let short = ulog(|w| {
        w.format("a:uint64_t timestamp;float x;").unwrap();
        w.subscribe(1, 0, "a").unwrap();
        w.data(1, &[0; 11]).unwrap();
    });
    assert!(
        ulog_read(&write("short.ulg", &short))
            .unwrap_err()
            .contains("of 11 bytes")
    );
}

fn dataflash(build: impl FnOnce(&mut DataFlashWriter<Vec<u8>>)) -> Vec<u8> {
    let mut w = DataFlashWriter::new(Vec::new()).unwrap();
    build(&mut w);
    w.finish().unwrap()
}

#[test]
fn a_dataflash_format_that_lies_about_itself_is_refused() {
    use Value::{Num, Text};
    // An FMT whose stated length disagrees with its fields.
    let lying = dataflash(|w| {
        w.message(
            128,
            &[
                Num(50.0),
                Num(250.0),
                Text("IMU"),
                Text("Qf"),
                Text("TimeUS,V"),
            ],
        )
        .unwrap();
    });
    let e = df_read(&write("lying.bin", &lying)).unwrap_err();
    assert!(e.contains("states a length of 250"), "{e}");
    // An FMT that restates FMT itself with another layout.
    let recursive = dataflash(|w| {
        w.message(
            128,
            &[
                Num(128.0),
                Num(17.0),
                Text("FMT"),
                Text("BBnQ"),
                Text("Type,Length,Name,X"),
            ],
        )
        .unwrap();
    });
    assert!(
        df_read(&write("fmt.bin", &recursive))
            .unwrap_err()
            .contains("restates FMT")
    );
    // A message of a type that no FMT stated.
    let unknown = dataflash(|w| w.raw(&[0xA3, 0x95, 77, 1, 2, 3]).unwrap());
    assert!(
        df_read(&write("unknown.bin", &unknown))
            .unwrap_err()
            .contains("type 77")
    );
    // Garbage where a message should start.
    let garbage = dataflash(|w| w.raw(b"garbage").unwrap());
    assert!(
        df_read(&write("garbage.bin", &garbage))
            .unwrap_err()
            .contains("where a message should start")
    );
}
