//! The WitMotion standard serial protocol, as attitude instruments of this class speak it.
//!
//! A frame is 11 bytes: `0x55`, a type byte, four little-endian `i16` words, and a checksum,
//! the low byte of the sum of the first ten. Types: `0x50` time, `0x51` acceleration, `0x52`
//! angular rate, `0x53` angle, `0x54` magnetic field. The fourth word of 0x51 and 0x52 is the
//! temperature in hundredths of a degree. Documented scaling: acceleration `w / 32768 * 16` g,
//! rate `w / 32768 * 2000` deg/s, angle `w / 32768 * 180` deg; the field is in raw units.
//!
//! [`Decoder`] takes bytes as they come, in any pieces, and yields one [`Frame`] per intact
//! frame: after garbage, a dropped byte or a frame whose checksum fails it slides forward one
//! byte and looks for the next header, and it never yields a frame that failed its checksum.
//!
//! ```
//! use gyrocal_records::wit::{Decoder, Frame, encode};
//! let bytes = encode(0x52, [100, -200, 300, 2512]);
//! let mut d = Decoder::default();
//! let mut frames = Vec::new();
//! d.push(&[0xAA, 0x55], |f| frames.push(f)); // garbage, and a header that is not one
//! d.push(&bytes, |f| frames.push(f));
//! d.finish(|f| frames.push(f)); // the end of the input confirms the last frame
//! assert_eq!(frames, [Frame { kind: 0x52, words: [100, -200, 300, 2512] }]);
//! assert_eq!(d.stats().skipped_bytes, 2);
//! ```

/// The first byte of every frame.
pub const HEADER: u8 = 0x55;
/// The kind of the device-time frame.
pub const TIME: u8 = 0x50;
/// The kind of the acceleration frame.
pub const ACCEL: u8 = 0x51;
/// The kind of the angular-rate frame.
pub const RATE: u8 = 0x52;
/// The kind of the angle frame (the instrument's own attitude, not used).
pub const ANGLE: u8 = 0x53;
/// The kind of the magnetic-field frame.
pub const MAG: u8 = 0x54;
/// A frame's length: header, kind, four little-endian words, checksum.
pub const FRAME_LEN: usize = 11;

/// Full scale of the documented conversions.
pub const ACCEL_FULL_SCALE_G: f64 = 16.0;
/// Full scale of the rate words, deg/s.
pub const RATE_FULL_SCALE_DPS: f64 = 2000.0;

/// One intact frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame {
    /// The frame's kind (its second byte).
    pub kind: u8,
    /// Its four signed words, in order.
    pub words: [i16; 4],
}

impl Frame {
    /// The raw bytes of the time frame's payload (YY MM DD hh mm ss, ms low, ms high).
    pub fn bytes(&self) -> [u8; 8] {
        let mut b = [0u8; 8];
        for (i, w) in self.words.iter().enumerate() {
            b[2 * i..2 * i + 2].copy_from_slice(&w.to_le_bytes());
        }
        b
    }

    /// For a time frame: seconds since midnight of the device clock.
    pub fn time_of_day_s(&self) -> Option<f64> {
        if self.kind != TIME {
            return None;
        }
        let b = self.bytes();
        let ms = u16::from_le_bytes([b[6], b[7]]);
        Some(
            f64::from(b[3]) * 3600.0
                + f64::from(b[4]) * 60.0
                + f64::from(b[5])
                + f64::from(ms) / 1000.0,
        )
    }
}

/// A frame's bytes.
pub fn encode(kind: u8, words: [i16; 4]) -> [u8; FRAME_LEN] {
    let mut f = [0u8; FRAME_LEN];
    f[0] = HEADER;
    f[1] = kind;
    for (i, w) in words.iter().enumerate() {
        f[2 + 2 * i..4 + 2 * i].copy_from_slice(&w.to_le_bytes());
    }
    f[10] = checksum(&f[..10]);
    f
}

/// A time frame for seconds since midnight (the date bytes left at zero).
pub fn encode_time(time_of_day_s: f64) -> [u8; FRAME_LEN] {
    let t = time_of_day_s.rem_euclid(86_400.0);
    let (h, m, s) = (
        (t / 3600.0) as u8,
        ((t % 3600.0) / 60.0) as u8,
        (t % 60.0) as u8,
    );
    let ms = ((t.fract()) * 1000.0).round().min(999.0) as u16;
    let b = [0, 0, 0, h, m, s, ms.to_le_bytes()[0], ms.to_le_bytes()[1]];
    let words = [0, 1, 2, 3].map(|i| i16::from_le_bytes([b[2 * i], b[2 * i + 1]]));
    encode(TIME, words)
}

fn checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |s, b| s.wrapping_add(*b))
}

/// The largest change of the temperature word (hundredths of a degree) between consecutive
/// acceleration or rate frames that [`Decoder`] accepts in a frame confirmed only by its place:
/// 5 deg C, far more than an instrument's temperature moves in a few frames, and 1.5 % of the
/// word's range, so that a window of garbage passes it about once in 65.
pub const TEMP_STEP: i32 = 500;

/// Counts kept by a [`Decoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Frames decoded.
    pub frames: u64,
    /// Frames refused for their checksum.
    pub bad_checksums: u64,
    /// Bytes dropped while looking for a frame.
    pub skipped_bytes: u64,
}

/// The streaming frame decoder.
///
/// An 8-bit checksum passes one damaged or misaligned frame in 256: a frame that lost a byte
/// reads the next frame's header as its checksum, garbage inside a frame makes a new 11-byte
/// window, and garbage holds chance headers. So a frame that passes its checksum is taken only
/// when something else confirms it:
/// - the next frame's header follows it (or the input ends there): a false frame must then
///   also be followed by 0x55;
/// - or damage follows it, but it is an acceleration or rate frame that starts exactly where
///   the last frame taken ended (the stream was in step), its temperature word is within
///   [`TEMP_STEP`] of the last one taken, and no other frame that passes its checksum overlaps
///   it. A frame that lost a byte is overlapped by the next frame, whose header it swallowed;
///   a window made of part of a frame and garbage carries a temperature that jumps (the sim
///   test in `e2e/tests/serial_lab.rs` met one at -55.86 deg C among readings of 25).
///
/// So an intact acceleration or rate frame is lost only when damage lies on both sides of it,
/// when its checksum byte is 0x55 and damage follows (it then reads exactly like a frame that
/// lost a byte), or when a chance frame inside it passes its checksum; other kinds are lost
/// when damage follows them. A live stream's latest frame waits for the first byte of the
/// next one (a few milliseconds at 200 Hz).
#[derive(Debug, Clone, Default)]
pub struct Decoder {
    buf: Vec<u8>,
    /// Bytes of the input moved past (taken as frames or skipped).
    consumed: u64,
    /// Where, in the whole input, the last frame taken ended.
    last_end: Option<u64>,
    /// The temperature word of the last acceleration or rate frame taken.
    last_temp: Option<i16>,
    pending: Option<Pending>,
    frames: u64,
    bad_checksums: u64,
}

/// A frame in step that damage follows, waiting for the scan to pass its end.
#[derive(Debug, Clone)]
struct Pending {
    frame: Frame,
    /// Its end, as an index into `buf`.
    end: usize,
    /// Chance headers inside it whose checksum failed: not counted if it is taken.
    bad_inside: u64,
}

fn intact(f: &[u8]) -> bool {
    checksum(&f[..10]) == f[10] && (TIME..=MAG).contains(&f[1])
}

fn frame_at(f: &[u8]) -> Frame {
    let words = [0, 1, 2, 3].map(|k| i16::from_le_bytes([f[2 + 2 * k], f[3 + 2 * k]]));
    Frame { kind: f[1], words }
}

impl Decoder {
    /// Feeds bytes; `out` gets every intact frame completed by them, in order.
    pub fn push(&mut self, bytes: &[u8], mut out: impl FnMut(Frame)) {
        self.buf.extend_from_slice(bytes);
        let mut i = 0;
        loop {
            if self.pending.as_ref().is_some_and(|p| i >= p.end) {
                self.take_pending(&mut out);
            }
            if self.buf.len() - i < FRAME_LEN {
                break;
            }
            if self.buf[i] != HEADER {
                // Skip to the next possible header in one step.
                i = self.buf[i..]
                    .iter()
                    .position(|&b| b == HEADER)
                    .map_or(self.buf.len(), |p| i + p);
                continue;
            }
            let f = &self.buf[i..i + FRAME_LEN];
            if !intact(f) {
                // Not a frame here: a false header in data, or a damaged frame. Slide one byte.
                if checksum(&f[..10]) != f[10] {
                    self.bad_checksums += 1;
                    if let Some(p) = &mut self.pending {
                        p.bad_inside += 1;
                    }
                }
                i += 1;
                continue;
            }
            let frame = frame_at(f);
            // A frame that overlaps the one pending overrules it.
            self.pending = None;
            match self.buf.get(i + FRAME_LEN) {
                // Wait for the byte that confirms (or not) this boundary.
                None => break,
                Some(&HEADER) => {
                    self.take(frame, self.consumed + (i + FRAME_LEN) as u64, &mut out);
                    i += FRAME_LEN;
                }
                Some(_)
                    if self.last_end == Some(self.consumed + i as u64)
                        && self.plausible(&frame) =>
                {
                    self.pending = Some(Pending {
                        frame,
                        end: i + FRAME_LEN,
                        bad_inside: 0,
                    });
                    i += 1;
                }
                Some(_) => i += 1,
            }
        }
        // Keep only what may still begin a frame.
        let keep_from = self.buf[i..]
            .iter()
            .position(|&b| b == HEADER)
            .map_or(self.buf.len(), |p| i + p);
        if let Some(p) = &mut self.pending {
            if p.end <= keep_from {
                // No header left inside it, so nothing can overlap it.
                self.take_pending(&mut out);
            } else {
                p.end -= keep_from;
            }
        }
        self.consumed += keep_from as u64;
        self.buf.drain(..keep_from);
    }

    /// Whether a frame that only its place confirms carries a temperature that continues the
    /// last one.
    fn plausible(&self, f: &Frame) -> bool {
        matches!(f.kind, ACCEL | RATE)
            && self
                .last_temp
                .is_some_and(|t| (i32::from(f.words[3]) - i32::from(t)).abs() <= TEMP_STEP)
    }

    fn take(&mut self, frame: Frame, end: u64, out: &mut impl FnMut(Frame)) {
        self.frames += 1;
        self.last_end = Some(end);
        if matches!(frame.kind, ACCEL | RATE) {
            self.last_temp = Some(frame.words[3]);
        }
        out(frame);
    }

    fn take_pending(&mut self, out: &mut impl FnMut(Frame)) {
        if let Some(p) = self.pending.take() {
            self.bad_checksums -= p.bad_inside;
            self.take(p.frame, self.consumed + p.end as u64, out);
        }
    }

    /// At the end of the input: a last intact frame still waiting for its confirmation is
    /// taken (nothing can follow it), the rest counted as skipped.
    pub fn finish(&mut self, mut out: impl FnMut(Frame)) {
        let last = self.buf.len() == FRAME_LEN && intact(&self.buf);
        if last {
            // It overlaps any frame still pending, and overrules it.
            self.pending = None;
            let f = frame_at(&self.buf);
            self.take(f, self.consumed + FRAME_LEN as u64, &mut out);
        } else {
            self.take_pending(&mut out);
        }
        self.consumed += self.buf.len() as u64;
        self.buf.clear();
    }

    /// The counts so far.
    pub fn stats(&self) -> Stats {
        Stats {
            frames: self.frames,
            bad_checksums: self.bad_checksums,
            skipped_bytes: self.consumed.saturating_sub(self.frames * FRAME_LEN as u64),
        }
    }

    /// Bytes held that do not yet make a frame (at the end of input, left unused).
    pub fn pending(&self) -> usize {
        self.buf.len()
    }
}

/// The latest acceleration, field and device time, combined with each rate frame into a
/// record (one record per rate frame, as gyro-capture writes them).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Assembler {
    /// The latest acceleration words.
    pub accel: Option<[i16; 3]>,
    /// The latest magnetic-field words.
    pub mag: Option<[i16; 3]>,
    /// The latest temperature word, in hundredths of a degree Celsius.
    pub temp: Option<i16>,
    /// The latest device time, seconds since midnight.
    pub device_time_s: Option<f64>,
}

/// One instrument record, in raw words.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawRecord {
    /// The rate frame's words.
    pub gyro: [i16; 3],
    /// The latest acceleration words, if one came.
    pub accel: Option<[i16; 3]>,
    /// The latest magnetic-field words, if one came.
    pub mag: Option<[i16; 3]>,
    /// The latest temperature, deg C.
    pub temp_c: Option<f64>,
    /// The latest device time, seconds since midnight.
    pub device_time_s: Option<f64>,
}

impl Assembler {
    /// Takes a frame; a rate frame completes a record.
    pub fn frame(&mut self, f: Frame) -> Option<RawRecord> {
        let [a, b, c, d] = f.words;
        match f.kind {
            ACCEL => {
                self.accel = Some([a, b, c]);
                self.temp = Some(d);
            }
            MAG => self.mag = Some([a, b, c]),
            TIME => self.device_time_s = f.time_of_day_s(),
            RATE => {
                self.temp = Some(d);
                return Some(RawRecord {
                    gyro: [a, b, c],
                    accel: self.accel,
                    mag: self.mag,
                    temp_c: self.temp.map(|t| f64::from(t) / 100.0),
                    device_time_s: self.device_time_s,
                });
            }
            _ => {}
        }
        None
    }
}

/// A whole byte string decoded as it would arrive in pieces of `piece` bytes, with the end of
/// the input at its end: every frame and the counts (for tests, fuzzing and replays).
pub fn decode_pieces(bytes: &[u8], piece: usize) -> (Vec<Frame>, Stats) {
    let mut d = Decoder::default();
    let mut out = Vec::new();
    for c in bytes.chunks(piece.max(1)) {
        d.push(c, |f| out.push(f));
    }
    d.finish(|f| out.push(f));
    (out, d.stats())
}

/// The documented conversions.
pub fn rate_dps(w: i16) -> f64 {
    f64::from(w) / 32768.0 * RATE_FULL_SCALE_DPS
}

/// An acceleration word in g.
pub fn accel_g(w: i16) -> f64 {
    f64::from(w) / 32768.0 * ACCEL_FULL_SCALE_G
}

/// A physical value as the word a frame carries, rounded and saturated.
pub fn word(v: f64) -> i16 {
    v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(chunks: &[&[u8]]) -> (Vec<Frame>, Stats) {
        let mut d = Decoder::default();
        let mut v = Vec::new();
        for c in chunks {
            d.push(c, |f| v.push(f));
        }
        d.finish(|f| v.push(f));
        (v, d.stats())
    }

    #[test]
    fn frames_split_anywhere_are_reassembled() {
        let mut bytes = Vec::new();
        for k in 0..50i16 {
            bytes.extend_from_slice(&encode(RATE, [k, -k, 2 * k, 2500]));
        }
        for split in [1, 3, 10, 11, 12, 64] {
            let chunks: Vec<&[u8]> = bytes.chunks(split).collect();
            let (frames, stats) = decode_all(&chunks);
            assert_eq!(frames.len(), 50, "split {split}");
            assert_eq!(frames[49].words, [49, -49, 98, 2500]);
            assert_eq!(
                stats,
                Stats {
                    frames: 50,
                    bad_checksums: 0,
                    skipped_bytes: 0
                }
            );
        }
    }

    #[test]
    fn a_damaged_frame_is_never_yielded_and_the_next_one_is_found() {
        let good = encode(RATE, [1, 2, 3, 4]);
        let mut bad = encode(RATE, [5, 6, 7, 8]);
        bad[4] ^= 0x10; // a flipped bit
        let mut dropped = encode(RATE, [9, 9, 9, 9]).to_vec();
        dropped.remove(6); // a dropped byte
        let stream = [
            &good[..],
            &bad[..],
            &dropped[..],
            &[0x55, 0x55, 0x00][..],
            &good[..],
        ]
        .concat();
        let (frames, stats) = decode_all(&[&stream]);
        assert_eq!(
            frames,
            [Frame {
                kind: RATE,
                words: [1, 2, 3, 4]
            }; 2]
        );
        assert!(stats.bad_checksums >= 1);
        assert_eq!(stats.frames, 2);
    }

    #[test]
    fn a_frame_that_lost_a_byte_is_refused_even_in_step() {
        // Dropping a byte makes the next header the checksum; when that happens to match, the
        // missing confirmation still refuses it. Build such a case by search.
        for k in 0..2000i16 {
            let mut lost = encode(RATE, [k, 7, 0, 100]).to_vec();
            lost.remove(4);
            let next = encode(RATE, [1, 2, 3, 4]);
            let candidate = [&lost[..], &next[..1]].concat();
            if checksum(&candidate[..10]) != candidate[10] {
                continue;
            }
            let good = encode(RATE, [9, 9, 9, 9]);
            let stream = [&good[..], &lost[..], &next[..], &good[..]].concat();
            let (frames, _) = decode_all(&[&stream]);
            assert!(
                frames
                    .iter()
                    .all(|f| f.words == [9, 9, 9, 9] || f.words == [1, 2, 3, 4]),
                "{frames:?}"
            );
            return;
        }
        panic!("no test case found");
    }

    #[test]
    fn a_false_frame_while_resynchronising_is_refused() {
        // After garbage, bytes that happen to look like a frame with a right checksum, but are
        // not followed by a header, are not taken; the real frame after them is.
        let fake = encode(MAG, [1, 1, 1, 1]);
        let good = encode(RATE, [4, 5, 6, 7]);
        let stream = [
            &[0x13, 0x37][..],
            &fake[..],
            &[0x00][..],
            &good[..],
            &good[..],
        ]
        .concat();
        let (frames, _) = decode_all(&[&stream]);
        assert_eq!(
            frames,
            [Frame {
                kind: RATE,
                words: [4, 5, 6, 7]
            }; 2]
        );
    }

    #[test]
    fn a_frame_in_step_followed_by_damage_is_kept() {
        // Garbage straight after a frame, a frame whose checksum byte was flipped, a frame
        // that lost a byte: the intact frame before each is still taken (the first of all is
        // confirmed by the header after it; the others by their place and temperature word).
        let a = encode(RATE, [1, 1, 1, 1]);
        let b = encode(RATE, [2, 2, 2, 2]);
        let c = encode(RATE, [3, 3, 3, 3]);
        let mut flipped = encode(RATE, [8, 8, 8, 8]);
        flipped[10] ^= 0x01;
        let mut lost = encode(RATE, [9, 9, 9, 9]).to_vec();
        lost.remove(3);
        let stream = [
            &a[..],
            &a[..],
            &[0x00, 0x13, 0x55, 0x7f][..],
            &b[..],
            &flipped[..],
            &c[..],
            &lost[..],
            &a[..],
        ]
        .concat();
        for split in [1, 5, 11, stream.len()] {
            let chunks: Vec<&[u8]> = stream.chunks(split).collect();
            let (frames, stats) = decode_all(&chunks);
            let words: Vec<i16> = frames.iter().map(|f| f.words[0]).collect();
            assert_eq!(words, [1, 1, 2, 3, 1], "split {split}");
            // Skipped: the 4 garbage bytes, the flipped frame, the 10 bytes left of the other.
            assert_eq!(stats.skipped_bytes, 4 + 11 + 10, "split {split}");
            assert_eq!(stats.frames, 5);
        }
    }

    #[test]
    fn a_window_of_frame_and_garbage_is_refused_by_its_temperature() {
        // Garbage inside a frame makes an 11-byte window that passes its checksum once in
        // 256; in step and followed by the rest of the frame, only its temperature word
        // (-55.86 deg C after 25.00) gives it away.
        let good = encode(RATE, [1, 2, 3, 2500]);
        let window = encode(RATE, [17633, 18151, 14008, -5586]);
        let stream = [
            &good[..],
            &good[..],
            &window[..],
            &[0x11, 0x22][..],
            &good[..],
        ]
        .concat();
        let (frames, _) = decode_all(&[&stream]);
        assert_eq!(frames.len(), 3, "{frames:?}");
        assert!(frames.iter().all(|f| f.words == [1, 2, 3, 2500]));
    }

    #[test]
    fn records_carry_the_latest_acceleration_and_field() {
        let mut a = Assembler::default();
        assert!(
            a.frame(Frame {
                kind: ACCEL,
                words: [10, 20, 30, 2550]
            })
            .is_none()
        );
        assert!(
            a.frame(Frame {
                kind: MAG,
                words: [-1, -2, -3, 0]
            })
            .is_none()
        );
        let r = a
            .frame(Frame {
                kind: RATE,
                words: [7, 8, 9, 2512],
            })
            .unwrap();
        assert_eq!(r.gyro, [7, 8, 9]);
        assert_eq!(r.accel, Some([10, 20, 30]));
        assert_eq!(r.mag, Some([-1, -2, -3]));
        assert_eq!(r.temp_c, Some(25.12));
    }

    #[test]
    fn time_frames_round_trip() {
        let f = encode_time(3600.0 * 13.0 + 60.0 * 7.0 + 9.25);
        let (frames, _) = decode_all(&[&f]);
        assert_eq!(frames[0].time_of_day_s(), Some(47229.25));
    }

    #[test]
    fn documented_scaling() {
        assert_eq!(rate_dps(16384), 1000.0);
        assert_eq!(accel_g(-2048), -1.0);
        assert_eq!(word(1e9), i16::MAX);
    }
}
