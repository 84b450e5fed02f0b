//! The WitMotion frame decoder on arbitrary bytes: it must never panic, must give the same
//! frames and counts whatever pieces the bytes arrive in, and must account for every byte.

#![no_main]

use gyrocal_records::wit::{FRAME_LEN, decode_pieces as decode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte chooses the piece size; the rest is the line.
    let Some((&p, bytes)) = data.split_first() else {
        return;
    };
    let whole = decode(bytes, bytes.len());
    let split = decode(bytes, usize::from(p % 64) + 1);
    assert_eq!(whole, split);
    let s = whole.1;
    assert_eq!(
        s.frames * FRAME_LEN as u64 + s.skipped_bytes,
        bytes.len() as u64
    );
});
