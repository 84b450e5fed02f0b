//! The layout of every MCAP record, checked before the `mcap` crate parses one.
//!
//! The crate believes a record's inner lengths: it reserves what a string's prefix states
//! before it reads the string (a prefix of 4 GiB in a 60-byte record reserves 4 GiB) and
//! slices an attachment by its stated lengths (a short one panics). [`check`] walks the
//! record's fields as the MCAP specification lays them out and refuses any length that
//! overruns its record, so that what the crate then parses is bounded by bytes that exist.

use mcap::records::op;

/// Refuses a record body whose inner lengths overrun it. Records of an unknown opcode are
/// passed: the specification lets readers skip them, and nothing here parses them.
pub fn check(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut f = Fields {
        record: name(opcode),
        body,
        at: 0,
    };
    match opcode {
        op::HEADER => {
            f.string("profile")?;
            f.string("library")?;
        }
        op::FOOTER => f.fixed(20, "body")?,
        op::SCHEMA => {
            f.fixed(2, "id")?;
            f.string("name")?;
            f.string("encoding")?;
            f.prefixed(4, "data")?;
        }
        op::CHANNEL => {
            f.fixed(4, "ids")?;
            f.string("topic")?;
            f.string("message encoding")?;
            f.string_map("metadata")?;
        }
        op::MESSAGE => f.fixed(22, "header")?,
        op::CHUNK => {
            f.fixed(28, "times, size and CRC")?;
            f.string("compression")?;
            f.prefixed(8, "compressed data")?;
        }
        op::MESSAGE_INDEX => {
            f.fixed(2, "channel id")?;
            f.array(16, "entries")?;
        }
        op::CHUNK_INDEX => {
            f.fixed(32, "times and offsets")?;
            f.array(10, "message index offsets")?;
            f.fixed(8, "message index length")?;
            f.string("compression")?;
            f.fixed(16, "sizes")?;
        }
        op::ATTACHMENT => {
            f.fixed(16, "times")?;
            f.string("name")?;
            f.string("media type")?;
            f.prefixed(8, "data")?;
            f.fixed(4, "CRC")?;
        }
        op::ATTACHMENT_INDEX => {
            f.fixed(40, "offsets, times and size")?;
            f.string("name")?;
            f.string("media type")?;
        }
        op::STATISTICS => {
            f.fixed(42, "counts and times")?;
            f.array(10, "channel message counts")?;
        }
        op::METADATA => {
            f.string("name")?;
            f.string_map("metadata")?;
        }
        op::METADATA_INDEX => {
            f.fixed(16, "offset and length")?;
            f.string("name")?;
        }
        op::SUMMARY_OFFSET => f.fixed(17, "body")?,
        op::DATA_END => f.fixed(4, "CRC")?,
        _ => {}
    }
    Ok(())
}

/// The specification's name of the record of OPCODE, for messages.
pub fn name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "Message Index",
        op::CHUNK_INDEX => "Chunk Index",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "Attachment Index",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "Metadata Index",
        op::SUMMARY_OFFSET => "Summary Offset",
        op::DATA_END => "Data End",
        _ => "unknown",
    }
}

/// The records of BYTES, a run of whole records, each [`check`]ed: at byte BASE of the file,
/// or at byte BASE of the inflated chunk CHUNK (counted from 1). A record that overruns BYTES
/// or its own layout is an error naming its place, and the last item.
pub struct Records<'a> {
    bytes: &'a [u8],
    at: usize,
    base: u64,
    chunk: Option<u64>,
}

impl<'a> Records<'a> {
    pub fn new(bytes: &'a [u8], base: u64, chunk: Option<u64>) -> Records<'a> {
        Records {
            bytes,
            at: 0,
            base,
            chunk,
        }
    }

    fn place(&self) -> String {
        let at = self.base.saturating_add(self.at as u64);
        match self.chunk {
            Some(n) => format!("byte {at} of chunk {n}"),
            None => format!("byte {at}"),
        }
    }

    fn next_record(&mut self) -> Result<(u8, &'a [u8]), String> {
        let Some(head) = self.bytes.get(self.at..self.at + 9) else {
            return Err(format!(
                "a record at {} is cut off within its opcode and length",
                self.place()
            ));
        };
        let opcode = head[0];
        let mut len = [0u8; 8];
        len.copy_from_slice(&head[1..9]);
        let len = u64::from_le_bytes(len);
        let left = (self.bytes.len() - self.at - 9) as u64;
        if len > left {
            return Err(format!(
                "the {} record at {} states {len} bytes where {left} remain",
                name(opcode),
                self.place()
            ));
        }
        let body = &self.bytes[self.at + 9..self.at + 9 + len as usize];
        check(opcode, body).map_err(|e| format!("{e} (the record at {})", self.place()))?;
        self.at += 9 + len as usize;
        Ok((opcode, body))
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<(u8, &'a [u8]), String>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.at >= self.bytes.len() {
            return None;
        }
        let item = self.next_record();
        if item.is_err() {
            self.at = self.bytes.len();
        }
        Some(item)
    }
}

/// A walk over one record's fields.
struct Fields<'a> {
    record: &'static str,
    body: &'a [u8],
    at: usize,
}

impl<'a> Fields<'a> {
    fn left(&self) -> usize {
        self.body.len() - self.at
    }

    fn short(&self, field: &str, need: u64) -> String {
        format!(
            "a {} record's {field} needs {need} bytes where {} remain",
            self.record,
            self.left()
        )
    }

    fn fixed(&mut self, n: usize, field: &str) -> Result<(), String> {
        if n > self.left() {
            return Err(self.short(field, n as u64));
        }
        self.at += n;
        Ok(())
    }

    /// A length of WIDTH bytes (4 or 8, little-endian) and as many bytes after it.
    fn prefixed(&mut self, width: usize, field: &str) -> Result<&'a [u8], String> {
        let Some(prefix) = self.body.get(self.at..self.at + width) else {
            return Err(self.short(field, width as u64));
        };
        let mut le = [0u8; 8];
        le[..width].copy_from_slice(prefix);
        let n = u64::from_le_bytes(le);
        self.at += width;
        if n > self.left() as u64 {
            return Err(self.short(field, n));
        }
        let start = self.at;
        self.at += n as usize;
        Ok(&self.body[start..self.at])
    }

    fn string(&mut self, field: &str) -> Result<(), String> {
        self.prefixed(4, field).map(|_| ())
    }

    /// An array or integer map of entries of ENTRY bytes, behind a length in bytes.
    fn array(&mut self, entry: usize, field: &str) -> Result<(), String> {
        let bytes = self.prefixed(4, field)?;
        if bytes.len() % entry != 0 {
            return Err(format!(
                "a {} record's {field} take {} bytes, not a whole number of {entry}-byte entries",
                self.record,
                bytes.len()
            ));
        }
        Ok(())
    }

    /// A map of strings to strings behind a length in bytes; every string lies inside it.
    fn string_map(&mut self, field: &str) -> Result<(), String> {
        let bytes = self.prefixed(4, field)?;
        let mut inner = Fields {
            record: self.record,
            body: bytes,
            at: 0,
        };
        while inner.left() > 0 {
            inner.string(field)?;
            inner.string(field)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn channel(topic_len_prefix: Option<u32>) -> Vec<u8> {
        let mut body = vec![1, 0, 1, 0];
        match topic_len_prefix {
            Some(n) => {
                body.extend_from_slice(&n.to_le_bytes());
                body.extend_from_slice(b"/imu");
            }
            None => body.extend(string("/imu")),
        }
        body.extend(string("cdr"));
        let map = [string("k"), string("v")].concat();
        body.extend_from_slice(&(map.len() as u32).to_le_bytes());
        body.extend(map);
        body
    }

    #[test]
    fn a_well_formed_channel_passes_and_the_crate_parses_it_alike() {
        let body = channel(None);
        check(op::CHANNEL, &body).expect("well formed");
        // The walk and the crate agree on the layout: the crate reads the same fields.
        match mcap::parse_record(op::CHANNEL, &body).expect("parses") {
            mcap::records::Record::Channel(c) => {
                assert_eq!(c.topic, "/imu");
                assert_eq!(c.message_encoding, "cdr");
                assert_eq!(c.metadata.get("k").map(String::as_str), Some("v"));
            }
            other => panic!("not a channel: {other:?}"),
        }
    }

    #[test]
    fn a_string_that_states_more_than_its_record_holds_is_refused_before_parsing() {
        // 0xF5F50004: the topic length the fuzzer made, about 4.1 GB in a record of 40 bytes.
        let e = check(op::CHANNEL, &channel(Some(0xF5F5_0004))).unwrap_err();
        assert!(e.contains("Channel record's topic"), "{e}");
        assert!(e.contains("4126474244"), "{e}");
    }

    #[test]
    fn a_map_entry_that_reaches_past_its_map_is_refused() {
        let mut body = vec![1, 0, 1, 0];
        body.extend(string("/imu"));
        body.extend(string("cdr"));
        // The map says 6 bytes; its first key says 5 of them after its own 4.
        body.extend_from_slice(&6u32.to_le_bytes());
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(b"ab");
        let e = check(op::CHANNEL, &body).unwrap_err();
        assert!(e.contains("metadata"), "{e}");
    }

    #[test]
    fn an_attachment_too_short_for_its_crc_is_refused() {
        // The crate slices `body.len() - 4` and would panic on this record.
        let mut body = vec![0u8; 16];
        body.extend(string("a"));
        body.extend(string("b"));
        body.extend_from_slice(&0u64.to_le_bytes());
        let e = check(op::ATTACHMENT, &body).unwrap_err();
        assert!(e.contains("CRC"), "{e}");
    }

    #[test]
    fn an_index_array_of_partial_entries_is_refused() {
        let mut body = vec![3, 0];
        body.extend_from_slice(&8u32.to_le_bytes());
        body.extend_from_slice(&[0u8; 8]);
        let e = check(op::MESSAGE_INDEX, &body).unwrap_err();
        assert!(e.contains("16-byte entries"), "{e}");
    }

    #[test]
    fn a_run_of_records_is_walked_and_an_overrun_named_by_its_place() {
        let mut bytes = vec![op::DATA_END];
        bytes.extend_from_slice(&4u64.to_le_bytes());
        bytes.extend_from_slice(&[0u8; 4]);
        let seen: Vec<_> = Records::new(&bytes, 100, None)
            .map(|r| r.map(|(op, body)| (op, body.len())))
            .collect();
        assert_eq!(seen, vec![Ok((op::DATA_END, 4))]);
        bytes.push(op::CHANNEL);
        bytes.extend_from_slice(&1000u64.to_le_bytes());
        let mut records = Records::new(&bytes, 100, Some(2));
        assert!(records.next().is_some_and(|r| r.is_ok()));
        let e = records.next().and_then(|r| r.err()).expect("an overrun");
        assert!(e.contains("Channel record at byte 113 of chunk 2"), "{e}");
        assert!(records.next().is_none(), "nothing after an error");
    }
}
