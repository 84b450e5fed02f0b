//! A DataFlash log written by the crate's writer (FMT, FMTU, UNIT, MULT, IMU with two
//! instances, MAG, ATT, PARM, and a last message cut in half), read back exactly, and read as
//! pymavlink's DFReader reads the same file (testdata/dataflash/reference, written once by
//! make_reference.py with pymavlink from PyPI).

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use gyrocal_flightlog::dataflash::{DataFlash, End};
use gyrocal_flightlog::write::{DataFlashWriter, Value};

const IMU: u8 = 50;
const MAG: u8 = 51;
const ATT: u8 = 52;
const PARM: u8 = 64;
const FMTU: u8 = 177;
const UNIT: u8 = 178;
const MULT: u8 = 179;

/// The IMU samples: instance i at sample k, rates in rad/s, accelerations in m/s^2, a
/// temperature in deg C; closed forms, so that the read-back check has its own truth.
fn imu(k: usize, i: usize) -> [f64; 7] {
    let t = k as f64 * 0.0025;
    let s = (i as f64 + 1.0) * 0.1;
    [
        s * (t * 7.0).sin(),
        -s * (t * 5.0).cos(),
        0.01 * k as f64,
        0.3 + s,
        -0.2,
        -9.80665 + 0.001 * k as f64,
        35.0 + 0.01 * k as f64 + i as f64,
    ]
}

pub const PARAMS: [(&str, f64); 8] = [
    ("INS_GYROFFS_X", 0.0123),
    ("INS_GYROFFS_Y", -0.004),
    ("INS_GYROFFS_Z", 0.0021),
    ("INS_ACCOFFS_X", 0.05),
    ("INS_ACCSCAL_X", 1.002),
    ("COMPASS_OFS_X", 35.0),
    ("COMPASS_DIA_X", 1.01),
    ("INS_TCAL1_ENABLE", 1.0),
];

fn fixture() -> Vec<u8> {
    use Value::{Num, Text};
    let mut w = DataFlashWriter::new(Vec::new()).unwrap();
    w.format(UNIT, "UNIT", "QbZ", "TimeUS,Id,Label").unwrap();
    w.format(MULT, "MULT", "Qbd", "TimeUS,Id,Mult").unwrap();
    w.format(FMTU, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds")
        .unwrap();
    w.format(PARM, "PARM", "QNff", "TimeUS,Name,Value,Default")
        .unwrap();
    w.format(
        IMU,
        "IMU",
        "QBffffffIIfBBHH",
        "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
    )
    .unwrap();
    w.format(
        MAG,
        "MAG",
        "QBhhhhhhhhhBI",
        "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S",
    )
    .unwrap();
    w.format(
        ATT,
        "ATT",
        "QccccCCCCB",
        "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF",
    )
    .unwrap();
    for (id, label) in [
        ('s', "s"),
        ('#', "instance"),
        ('E', "rad/s"),
        ('o', "m/s/s"),
        ('O', "degC"),
        ('G', "Gauss"),
        ('d', "deg"),
        ('z', "Hz"),
        ('-', ""),
    ] {
        w.message(UNIT, &[Num(0.0), Num(f64::from(id as u8)), Text(label)])
            .unwrap();
    }
    for (id, m) in [
        ('F', 1e-6),
        ('0', 1.0),
        ('C', 1e-3),
        ('B', 1e-2),
        ('-', 0.0),
    ] {
        w.message(MULT, &[Num(0.0), Num(f64::from(id as u8)), Num(m)])
            .unwrap();
    }
    for (t, u, m) in [
        (IMU, "s#EEEooo--O--zz", "F-000000-------"),
        (MAG, "s#GGGGGGGGG--", "F-CCCCCCCCC--"),
        (ATT, "sddddhhdh-", "FBBBBBBBB-"),
    ] {
        w.message(FMTU, &[Num(0.0), Num(f64::from(t)), Text(u), Text(m)])
            .unwrap();
    }
    for (name, v) in PARAMS {
        w.message(PARM, &[Num(1000.0), Text(name), Num(v), Num(0.0)])
            .unwrap();
    }
    for k in 0..40 {
        let us = 2_000_000.0 + k as f64 * 2500.0;
        for i in 0..2 {
            let v = imu(k, i);
            let mut vals = vec![Num(us), Num(i as f64)];
            vals.extend(v[..6].iter().map(|&x| Num(x)));
            vals.extend([
                Num(0.0),
                Num(0.0),
                Num(v[6]),
                Num(1.0),
                Num(1.0),
                Num(400.0),
                Num(400.0),
            ]);
            w.message(IMU, &vals).unwrap();
        }
        if k % 10 == 0 {
            let m = [200.0 + k as f64, -150.0, 420.0 - k as f64];
            w.message(
                MAG,
                &[
                    Num(us),
                    Num(0.0),
                    Num(m[0]),
                    Num(m[1]),
                    Num(m[2]),
                    Num(10.0),
                    Num(-5.0),
                    Num(3.0),
                    Num(0.0),
                    Num(0.0),
                    Num(0.0),
                    Num(1.0),
                    Num(us),
                ],
            )
            .unwrap();
            let a = [
                1.5,
                1.25 + 0.01 * k as f64,
                -2.5,
                3.0,
                90.0,
                92.5 + k as f64,
                0.0,
                0.0,
                0.0,
            ];
            let mut vals = vec![Num(us)];
            vals.extend(a.iter().map(|&x| Num(x)));
            w.message(ATT, &vals).unwrap();
        }
    }
    // A flight cut at power-off: the first 20 bytes of one more IMU message.
    let last = w.encode(IMU, &[Num(9e6), Num(0.0), Num(1.0)]);
    w.raw(&last[..20]).unwrap();
    w.finish().unwrap()
}

fn path() -> std::path::PathBuf {
    gyrotest::testdata("dataflash/fixture.bin")
}

/// The committed file is the writer's: what pymavlink read is what the other tests write.
#[test]
fn the_committed_fixture_is_what_the_writer_writes() {
    let bytes = fixture();
    if std::env::var_os("GYROCAL_UPDATE_FIXTURES").is_some() {
        std::fs::write(path(), &bytes).unwrap();
    }
    assert!(
        std::fs::read(path()).unwrap() == bytes,
        "testdata/dataflash/fixture.bin differs from the writer's output (GYROCAL_UPDATE_FIXTURES=1 rewrites it; then run make_reference.py)"
    );
}

/// Every IMU value comes back as the f32 that the closed form rounds to, the MAG counts as
/// integers, the ATT centidegrees as degrees, the parameters, the instances from FMTU, and
/// the cut last message as the end, not as damage.
#[test]
fn a_written_log_reads_back_exactly() {
    let mut log = DataFlash::open(&path()).unwrap();
    let mut imus = [0usize; 2];
    let mut params = Vec::new();
    let end = log
        .read(&mut |m| {
            let f = |n: &str| m.format.field(n).unwrap().value(m.body);
            match m.format.name.as_str() {
                "IMU" => {
                    let i = usize::from(m.format.instance_of(m.body));
                    let want = imu(imus[i], i);
                    let got = ["GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ", "T"].map(f);
                    for (g, w) in got.iter().zip(want) {
                        assert_eq!(*g, f64::from(w as f32));
                    }
                    assert_eq!(
                        m.format.field("TimeUS").unwrap().unsigned(m.body),
                        2_000_000 + 2500 * imus[i] as u64
                    );
                    imus[i] += 1;
                }
                "ATT" => assert_eq!(f("Roll"), 1.25 + 0.01 * ((f("TimeUS") - 2e6) / 2500.0)),
                "MAG" => assert_eq!(f("MagY"), -150.0),
                "PARM" => params.push((m.format.field("Name").unwrap().text(m.body), f("Value"))),
                _ => {}
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(imus, [40, 40]);
    assert!(matches!(end, End::Cut(_)), "{end:?}");
    let want: Vec<(String, f64)> = PARAMS
        .iter()
        .map(|(n, v)| (n.to_string(), f64::from(*v as f32)))
        .collect();
    assert_eq!(params, want);
    assert_eq!(log.units.get(&b'E').map(String::as_str), Some("rad/s"));
    assert_eq!(log.mults.get(&b'C'), Some(&1e-3));
}

/// pymavlink's values for every message of every type, field by field: numbers exactly (as
/// Python's repr of the same double), text as text.
#[test]
fn the_fixture_reads_as_pymavlink_reads_it() {
    let text =
        std::fs::read_to_string(gyrotest::testdata("dataflash/reference/fixture.csv")).unwrap();
    let mut want = text.lines().skip(1);
    let mut log = DataFlash::open(&path()).unwrap();
    let mut n = 0;
    log.read(&mut |m| {
        if m.format.name == "FMT" {
            return Ok(());
        }
        let line = want
            .next()
            .unwrap_or_else(|| panic!("message {n} ({}) not in the reference", m.format.name));
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[0], m.format.name, "message {n}");
        for (f, cell) in m.format.fields.iter().zip(&cells[1..]) {
            if f.is_text() {
                assert_eq!(f.text(m.body), *cell, "message {n} {}", f.name);
            } else {
                let r: f64 = cell.parse().unwrap();
                assert_eq!(
                    f.value(m.body).to_bits(),
                    r.to_bits(),
                    "message {n} {}: {} vs {cell}",
                    f.name,
                    f.value(m.body)
                );
            }
        }
        n += 1;
        Ok(())
    })
    .unwrap();
    assert!(
        want.next().is_none(),
        "pymavlink read messages that the reader did not"
    );
}
