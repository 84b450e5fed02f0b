//! The ULog reader against pyulog 1.3.0's parse of the two PX4 logs in testdata/px4
//! (reference/ was written by make_reference.py beside them). Equality is exact: a float
//! field's value widened to f64 against the shortest text that Python gives for the same
//! widening, an integer field and the timestamp as integers.

// A test may unwrap: a failed unwrap is a failed test (the workspace lints forbid it elsewhere).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::Path;

use gyrocal_flightlog::ulog::{End, Event, ULog};

const TOPICS: [&str; 6] = [
    "sensor_combined",
    "sensor_gyro",
    "sensor_accel",
    "sensor_mag",
    "vehicle_magnetometer",
    "vehicle_attitude",
];

/// Every message of the six topics, by (topic, instance): its fields' names (in order) and,
/// per message, each field's value as its reference text would state it.
type Parsed = BTreeMap<(String, u8), (Vec<String>, Vec<Vec<f64>>, Vec<u64>)>;

fn parse(path: &Path) -> (Parsed, ULog) {
    let mut log = ULog::open(path).unwrap();
    let mut out: Parsed = BTreeMap::new();
    let (_, end) = log
        .read(&mut |e| {
            let d = match e {
                Event::Subscribe(s) => return Ok(TOPICS.contains(&s.topic.as_str())),
                Event::Data(d) => d,
            };
            let key = (d.sub.topic.clone(), d.sub.instance);
            let e = out.entry(key).or_insert_with(|| {
                let names = d.sub.layout.elements().into_iter().map(|e| e.0).collect();
                (names, Vec::new(), Vec::new())
            });
            e.1.push(
                d.sub
                    .layout
                    .elements()
                    .iter()
                    .map(|(_, f)| f.value(d.payload))
                    .collect(),
            );
            e.2.push(d.sub.time_us(d.payload));
            Ok(true)
        })
        .unwrap();
    assert_eq!(end, End::Whole, "{}", path.display());
    (out, log)
}

fn check(name: &str) {
    let dir = gyrotest::testdata(format!("px4/reference/{name}"));
    let (parsed, log) = parse(&gyrotest::testdata(format!("px4/{name}.ulg")));
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let file = path.file_stem().unwrap().to_string_lossy().into_owned();
        if file == "params" {
            continue;
        }
        let (topic, instance) = file.rsplit_once('_').unwrap();
        let key = (topic.to_string(), instance.parse::<u8>().unwrap());
        let (names, rows, stamps) = parsed
            .get(&key)
            .unwrap_or_else(|| panic!("{file} not read"));
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let want: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(want.len(), rows.len(), "{file}: message count");
        for h in &header {
            assert!(names.iter().any(|n| n == h), "{file}: field {h} not read");
        }
        for (i, (w, got)) in want.iter().zip(rows).enumerate() {
            assert_eq!(
                stamps[i],
                w[0].parse::<u64>().unwrap(),
                "{file} message {i}: timestamp"
            );
            for (h, cell) in header.iter().zip(w) {
                let j = names.iter().position(|n| n == h).unwrap();
                let r: f64 = cell.parse().unwrap();
                assert_eq!(
                    got[j].to_bits(),
                    r.to_bits(),
                    "{file} message {i}: {h}: {} vs {cell}",
                    got[j]
                );
            }
        }
        seen += 1;
    }
    assert_eq!(
        seen,
        parsed.len(),
        "{name}: topics read that pyulog did not list"
    );
    let text = std::fs::read_to_string(dir.join("params.csv")).unwrap();
    let want: Vec<&str> = text.lines().skip(1).collect();
    assert_eq!(
        want.len(),
        log.parameters().len(),
        "{name}: parameter count"
    );
    for line in want {
        let f: Vec<&str> = line.split(',').collect();
        let p = log.parameters().iter().find(|p| p.name == f[0]).unwrap();
        assert_eq!(p.integer, f[1] == "int32_t", "{}", f[0]);
        assert_eq!(
            p.value.to_bits(),
            f[2].parse::<f64>().unwrap().to_bits(),
            "{}",
            f[0]
        );
    }
}

#[test]
fn every_message_of_the_sitl_log_equals_pyulogs_parse() {
    check("sample_logging_tagged_and_default_params");
}

#[test]
fn the_appended_data_log_equals_pyulogs_parse() {
    check("sample_appended_multiple");
}
