//! An MCAP fixture with bytes changed where the input says: whatever the read makes of it, the
//! messages it hands over are the original's, in order, bit for bit. A change the chunk CRCs
//! cover is damage (an error), never a different reading.

#![no_main]

use gyrocal_bag::Recording;
use libfuzzer_sys::fuzz_target;

const FIXTURE: &[u8] = include_bytes!("../../testdata/bag/mcap_zstd.mcap");

fn messages(path: &std::path::Path) -> (Vec<(i64, Vec<u8>)>, bool) {
    let mut got = Vec::new();
    let Ok(mut rec) = gyrocal_bag::open(path) else {
        return (got, false);
    };
    let wanted = ["/imu/data".to_string()];
    let ok = rec
        .read(&wanted, &mut |_, _, log_ns, _, data| {
            got.push((log_ns, data.to_vec()));
            Ok(())
        })
        .is_ok();
    (got, ok)
}

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir();
    let original = dir.join(format!("gyrocal-fuzz-crc-a-{}.mcap", std::process::id()));
    let changed = dir.join(format!("gyrocal-fuzz-crc-b-{}.mcap", std::process::id()));
    if std::fs::write(&original, FIXTURE).is_err() {
        return;
    }
    let (want, ok) = messages(&original);
    assert!(ok);
    // Each three bytes of input: an offset (two bytes, scaled to the file) and a mask.
    let mut bytes = FIXTURE.to_vec();
    for c in data.chunks_exact(3) {
        let at = usize::from(u16::from_le_bytes([c[0], c[1]])) * bytes.len() / 65536;
        bytes[at] ^= c[2];
    }
    if std::fs::write(&changed, &bytes).is_err() {
        return;
    }
    let (got, ok) = messages(&changed);
    assert!(got.len() <= want.len());
    assert_eq!(&want[..got.len()], &got[..], "a message changed without an error");
    if ok && !got.is_empty() {
        assert_eq!(got.len(), want.len(), "messages lost without an error");
    }
});
