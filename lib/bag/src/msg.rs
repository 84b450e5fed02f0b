//! The three message layouts gyro-bag reads, decoded from ROS 1 serialisation and from CDR.
//!
//! Both encodings lay the fields out in declaration order. ROS 1 packs them with no padding,
//! little-endian, and its header starts with a `uint32 seq`. CDR (ROS 2) starts with a 4-byte
//! encapsulation header that names the byte order, aligns every primitive to its own size
//! (counted from the end of that header) and has no `seq`. Strings are a `uint32` length and
//! the bytes (CDR counts the closing NUL in the length).
//!
//! ```text
//! std_msgs/Header             [seq u32 (ROS 1)] stamp (sec, nsec u32/i32) frame_id string
//! sensor_msgs/Imu             header, orientation 4 f64, covariance 9 f64,
//!                             angular_velocity 3 f64, covariance 9 f64,
//!                             linear_acceleration 3 f64, covariance 9 f64
//! sensor_msgs/MagneticField   header, magnetic_field 3 f64, covariance 9 f64
//! sensor_msgs/Temperature     header, temperature f64, variance f64
//! ```

use std::fmt;

/// The message types gyro-bag decodes, by their ROS 1 names (ROS 2's insert `/msg/`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MsgType {
    /// `sensor_msgs/Imu`: angular velocity and linear acceleration.
    Imu,
    /// `sensor_msgs/MagneticField`.
    MagneticField,
    /// `sensor_msgs/Temperature`.
    Temperature,
}

impl MsgType {
    /// The type's ROS 1 name.
    pub fn name(self) -> &'static str {
        match self {
            MsgType::Imu => "sensor_msgs/Imu",
            MsgType::MagneticField => "sensor_msgs/MagneticField",
            MsgType::Temperature => "sensor_msgs/Temperature",
        }
    }

    /// The type of a ROS 1 (`sensor_msgs/Imu`) or ROS 2 (`sensor_msgs/msg/Imu`) type name.
    pub fn of(type_name: &str) -> Option<MsgType> {
        match type_name.replacen("/msg/", "/", 1).as_str() {
            "sensor_msgs/Imu" => Some(MsgType::Imu),
            "sensor_msgs/MagneticField" => Some(MsgType::MagneticField),
            "sensor_msgs/Temperature" => Some(MsgType::Temperature),
            _ => None,
        }
    }
}

/// How a message's bytes are serialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 1 serialisation: little-endian, unaligned.
    Ros1,
    /// CDR, as ROS 2 writes it: an encapsulation header, then aligned fields.
    Cdr,
}

impl Encoding {
    /// The encoding an MCAP channel or a ROS 2 topic names (`ros1`, `cdr`).
    pub fn of(name: &str) -> Option<Encoding> {
        match name {
            "ros1" => Some(Encoding::Ros1),
            "cdr" => Some(Encoding::Cdr),
            _ => None,
        }
    }
}

/// What one message holds, in the units of the message (rad/s, m/s^2, tesla, deg C).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// The header stamp, in nanoseconds (negative before 1970 is allowed by ROS 2's `int32`).
    pub stamp_ns: i64,
    /// Imu: angular velocity then linear acceleration; MagneticField: the field and zeros;
    /// Temperature: the temperature and zeros.
    pub values: [f64; 6],
    /// Imu: the orientation quaternion as the message states it, x, y, z, w (all zero when
    /// the driver gives none); zeros for the other types.
    pub orientation: [f64; 4],
}

/// Why a message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DecodeError(String);

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A cursor over one message's bytes.
struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where CDR's alignment counts from (after the encapsulation header); unused for ROS 1.
    origin: usize,
    align: bool,
    little: bool,
}

impl<'a> Cursor<'a> {
    /// A cursor at the first field of a message of encoding ENC: after ROS 1's nothing, or
    /// after CDR's encapsulation header, which must be plain CDR of either byte order.
    fn of(enc: Encoding, buf: &'a [u8]) -> Result<Self, DecodeError> {
        match enc {
            Encoding::Ros1 => Ok(Cursor {
                buf,
                pos: 0,
                origin: 0,
                align: false,
                little: true,
            }),
            Encoding::Cdr => {
                let little = match buf.get(..2) {
                    Some([0x00, 0x01]) => true,
                    Some([0x00, 0x00]) => false,
                    Some(h) => {
                        return Err(DecodeError(format!(
                            "CDR encapsulation {:02x}{:02x} is not plain CDR (0000 or 0001)",
                            h[0], h[1]
                        )));
                    }
                    None => return Err(DecodeError("message shorter than its CDR header".into())),
                };
                Ok(Cursor {
                    buf,
                    pos: 4,
                    origin: 4,
                    align: true,
                    little,
                })
            }
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        if self.align {
            let rel = self.pos - self.origin;
            self.pos += (N - rel % N) % N;
        }
        let end = self.pos + N;
        let bytes = self.buf.get(self.pos..end).ok_or_else(|| {
            DecodeError(format!(
                "message ends at byte {} but its layout needs at least {end}",
                self.buf.len()
            ))
        })?;
        self.pos = end;
        // The slice has exactly N bytes.
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn u32(&mut self) -> Result<u32, DecodeError> {
        let b = self.take::<4>()?;
        Ok(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    fn f64(&mut self) -> Result<f64, DecodeError> {
        let b = self.take::<8>()?;
        Ok(if self.little {
            f64::from_le_bytes(b)
        } else {
            f64::from_be_bytes(b)
        })
    }

    /// Skips `n` doubles (a covariance): one alignment, then a bounds check for all of them.
    fn skip_f64(&mut self, n: usize) -> Result<(), DecodeError> {
        if n > 0 {
            self.f64()?;
        }
        let end = self.pos + 8 * (n.saturating_sub(1));
        if end > self.buf.len() {
            return Err(DecodeError(format!(
                "message ends at byte {} but its layout needs at least {end}",
                self.buf.len()
            )));
        }
        self.pos = end;
        Ok(())
    }

    fn vec3(&mut self) -> Result<[f64; 3], DecodeError> {
        Ok([self.f64()?, self.f64()?, self.f64()?])
    }

    fn string(&mut self) -> Result<(), DecodeError> {
        let len = self.u32()? as usize;
        if self
            .pos
            .checked_add(len)
            .is_none_or(|end| end > self.buf.len())
        {
            return Err(DecodeError(format!(
                "frame_id of {len} bytes runs past the message's {} bytes",
                self.buf.len()
            )));
        }
        self.pos += len;
        Ok(())
    }
}

/// Decodes one message of type `ty`.
pub fn decode(ty: MsgType, enc: Encoding, buf: &[u8]) -> Result<Decoded, DecodeError> {
    let mut c = Cursor::of(enc, buf)?;
    if c.buf.len() < c.pos {
        return Err(DecodeError("message shorter than its CDR header".into()));
    }
    if enc == Encoding::Ros1 {
        c.u32()?; // seq
    }
    let sec = c.u32()?;
    let nsec = c.u32()?;
    // ROS 1 stamps are unsigned; ROS 2's seconds are int32.
    let sec = match enc {
        Encoding::Ros1 => i64::from(sec),
        Encoding::Cdr => i64::from(sec as i32),
    };
    if nsec >= 1_000_000_000 {
        return Err(DecodeError(format!(
            "header stamp has {nsec} nanoseconds (must be below 1e9)"
        )));
    }
    let stamp_ns = sec * 1_000_000_000 + i64::from(nsec);
    c.string()?;
    let mut values = [0.0; 6];
    let mut orientation = [0.0; 4];
    match ty {
        MsgType::Imu => {
            for o in &mut orientation {
                *o = c.f64()?;
            }
            c.skip_f64(9)?;
            values[..3].copy_from_slice(&c.vec3()?);
            c.skip_f64(9)?;
            values[3..].copy_from_slice(&c.vec3()?);
            c.skip_f64(9)?;
        }
        MsgType::MagneticField => {
            values[..3].copy_from_slice(&c.vec3()?);
            c.skip_f64(9)?;
        }
        MsgType::Temperature => {
            values[0] = c.f64()?;
            c.f64()?;
        }
    }
    // The bytes end where the type does: ROS 1 exactly, CDR after at most the three bytes of
    // padding a serialiser may add to a multiple of four. More is another type under this
    // one's name, or damage.
    let extra = c.buf.len() - c.pos;
    let allowed = match enc {
        Encoding::Ros1 => 0,
        Encoding::Cdr => 3,
    };
    if extra > allowed {
        return Err(DecodeError(format!(
            "message has {} bytes, {extra} more than a {} holds",
            c.buf.len(),
            ty.name()
        )));
    }
    Ok(Decoded {
        stamp_ns,
        values,
        orientation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ROS 1 Imu laid out by hand from the message definition.
    fn ros1_imu(frame: &str, w: [f64; 3], a: [f64; 3]) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(7u32.to_le_bytes());
        b.extend(12u32.to_le_bytes());
        b.extend(500u32.to_le_bytes());
        b.extend((frame.len() as u32).to_le_bytes());
        b.extend(frame.as_bytes());
        for v in [0.0f64, 0.0, 0.0, 1.0].iter().chain(&[0.0; 9]) {
            b.extend(v.to_le_bytes());
        }
        for v in w.iter().chain(&[0.0f64; 9]).chain(&a).chain(&[0.0; 9]) {
            b.extend(v.to_le_bytes());
        }
        b
    }

    #[test]
    fn ros1_imu_fields_in_order() {
        let b = ros1_imu("imu", [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]);
        let d = decode(MsgType::Imu, Encoding::Ros1, &b).unwrap();
        assert_eq!(d.stamp_ns, 12_000_000_500);
        assert_eq!(d.values, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn short_or_lying_messages_are_errors() {
        let b = ros1_imu("imu", [1.0; 3], [1.0; 3]);
        for cut in [0, 3, 11, 15, 100, b.len() - 1] {
            let e = decode(MsgType::Imu, Encoding::Ros1, &b[..cut]).unwrap_err();
            assert!(e.to_string().contains("byte") || e.to_string().contains("frame_id"));
        }
        // Bytes after the message's last field.
        let mut long = b.clone();
        long.push(0);
        assert!(
            decode(MsgType::Imu, Encoding::Ros1, &long)
                .unwrap_err()
                .to_string()
                .contains("1 more than")
        );
        // A frame_id length that points past the end.
        let mut bad = b.clone();
        bad[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode(MsgType::Imu, Encoding::Ros1, &bad).is_err());
    }

    /// CDR big-endian temperature: header 0000, sec, nsec, frame_id "ab\0" (length 3), then
    /// padding to 8 from the end of the encapsulation header before the doubles.
    #[test]
    fn cdr_alignment_and_byte_order() {
        let mut b = vec![0x00, 0x00, 0, 0];
        b.extend((-2i32).to_be_bytes());
        b.extend(9u32.to_be_bytes());
        b.extend(3u32.to_be_bytes());
        b.extend(b"ab\0");
        // 4 + 4 + 4 + 3 = 15 bytes after the header; the double starts at 16.
        b.push(0);
        b.extend(21.5f64.to_be_bytes());
        b.extend(0.25f64.to_be_bytes());
        let d = decode(MsgType::Temperature, Encoding::Cdr, &b).unwrap();
        assert_eq!(d.stamp_ns, -2_000_000_000 + 9);
        assert_eq!(d.values[0], 21.5);
        b[1] = 0x07;
        assert!(decode(MsgType::Temperature, Encoding::Cdr, &b).is_err());
    }

    #[test]
    fn type_names_of_both_generations() {
        assert_eq!(MsgType::of("sensor_msgs/Imu"), Some(MsgType::Imu));
        assert_eq!(MsgType::of("sensor_msgs/msg/Imu"), Some(MsgType::Imu));
        assert_eq!(
            MsgType::of("sensor_msgs/msg/MagneticField"),
            Some(MsgType::MagneticField)
        );
        assert_eq!(MsgType::of("std_msgs/msg/String"), None);
    }
}
