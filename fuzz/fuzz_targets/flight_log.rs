//! The ULog and DataFlash readers on arbitrary bytes behind a real start: opening and reading
//! every message, each field of each one looked at, must end in a value or an error, never a
//! panic, an abort or a hang.

#![no_main]

use gyrocal_flightlog::dataflash::DataFlash;
use gyrocal_flightlog::ulog::{Event, ULog};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&kind, body)) = data.split_first() else {
        return;
    };
    let mut bytes: Vec<u8> = match kind % 2 {
        // The ULog header with a version and a timestamp.
        0 => b"ULog\x01\x12\x35\x01\0\0\0\0\0\0\0\0".to_vec(),
        // The FMT of FMT, as every DataFlash log starts.
        _ => {
            let mut b = vec![0xA3, 0x95, 128, 128, 89];
            b.extend(b"FMT\0BBnNZ\0\0\0\0\0\0\0\0\0\0\0");
            b.extend(b"Type,Length,Name,Format,Columns");
            b.resize(89, 0);
            b
        }
    };
    bytes.extend_from_slice(body);
    let path = std::env::temp_dir().join(format!("gyrocal-fuzz-flight-{}", std::process::id()));
    if std::fs::write(&path, &bytes).is_err() {
        return;
    }
    if kind % 2 == 0 {
        if let Ok(mut log) = ULog::open(&path) {
            let _ = log.read(&mut |e| {
                if let Event::Data(d) = e {
                    for (_, el) in d.sub.layout.elements() {
                        let _ = el.value(d.payload);
                    }
                }
                Ok(true)
            });
        }
    } else if let Ok(mut log) = DataFlash::open(&path) {
        let _ = log.read(&mut |m| {
            for f in &m.format.fields {
                let _ = if f.is_text() { f.text(m.body).len() as f64 } else { f.value(m.body) };
            }
            let _ = m.format.instance_of(m.body);
            Ok(())
        });
    }
});
