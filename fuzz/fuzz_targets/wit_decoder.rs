//! The WitMotion frame decoder on arbitrary bytes: it must never panic, must give the same
//! frames and counts whatever pieces the bytes arrive in, and must account for every byte.

#![no_main]

use gyrocal::wit::{Decoder, FRAME_LEN, Frame, Stats};
use libfuzzer_sys::fuzz_target;

fn decode(bytes: &[u8], piece: usize) -> (Vec<Frame>, Stats) {
    let mut d = Decoder::default();
    let mut out = Vec::new();
    for c in bytes.chunks(piece.max(1)) {
        d.push(c, |f| out.push(f));
    }
    d.finish(|f| out.push(f));
    (out, d.stats())
}

fuzz_target!(|data: &[u8]| {
    // The first byte chooses the piece size; the rest is the line.
    let Some((&p, bytes)) = data.split_first() else {
        return;
    };
    let whole = decode(bytes, bytes.len());
    let split = decode(bytes, usize::from(p % 64) + 1);
    assert_eq!(whole, split);
    let s = whole.1;
    assert_eq!(s.frames * FRAME_LEN as u64 + s.skipped_bytes, bytes.len() as u64);
});
