//! OMG CDR as ROS 2 uses it on the wire and in rosbag2: XCDR1, little-endian, with the
//! 4-byte encapsulation header `00 01 00 00` (CDR_LE), every primitive aligned to its own
//! size (at most 8) relative to the first byte after the header.
//!
//! Written by hand (about 200 lines) rather than taken from the `cdr` crate (0.2.4, its last
//! release in 2021): its reader allocates a string's or byte sequence's declared length
//! (`Vec::with_capacity(len)`) before checking it against the input or its size limit, so
//! that a hostile 4-byte length in a bag allocates 4 GiB. Here every declared length is
//! checked against the bytes that remain before anything is allocated, and every error says
//! which field failed at which byte.

use std::fmt;

/// The encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Largest element count a sequence in a message may declare: 64 million. (Every element
/// is at least one byte, and the remaining bytes are checked too; this cap bounds the
/// loops of zero-size element types.)
pub const MAX_SEQUENCE_LEN: u32 = 64 << 20;

/// What went wrong decoding a CDR message: the field and the byte offset (from the start of
/// the message, header included).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CdrError {
    /// The field being read (e.g. `header.frame_id`).
    pub field: String,
    /// Byte offset in the message.
    pub offset: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for CdrError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "CDR field {} at byte {}: {}",
            self.field, self.offset, self.reason
        )
    }
}

impl std::error::Error for CdrError {}

/// Writes one CDR_LE message: the header, then the fields in order with their alignment.
#[derive(Clone, Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A message holding only the encapsulation header.
    pub fn new() -> Self {
        Self {
            buf: CDR_LE_HEADER.to_vec(),
        }
    }

    fn align(&mut self, n: usize) {
        let body = self.buf.len() - 4;
        let pad = (n - body % n) % n;
        self.buf.extend(std::iter::repeat_n(0u8, pad));
    }

    /// A `uint8` or `byte` (and `bool` as 0 or 1).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`: a `uint32` length counting the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// The length of an unbounded sequence (`T[]`), before its elements.
    pub fn seq_len(&mut self, n: usize) {
        self.u32(n as u32);
    }

    /// A `uint8[]`: its length and its bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.seq_len(b.len());
        self.buf.extend_from_slice(b);
    }

    /// The message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR message, checking the header, every alignment and every declared length.
#[derive(Clone, Debug)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader of `buf`, after checking its encapsulation header: little-endian plain CDR
    /// only (big-endian `00 00` and XCDR2 are refused by name).
    pub fn new(buf: &'a [u8]) -> Result<Self, CdrError> {
        let err = |reason: String| CdrError {
            field: "encapsulation header".into(),
            offset: 0,
            reason,
        };
        let Some(h) = buf.get(..4) else {
            return Err(err(format!(
                "the message has {} bytes, a CDR message needs at least the 4-byte header",
                buf.len()
            )));
        };
        match [h[0], h[1]] {
            [0x00, 0x01] => {}
            [0x00, 0x00] => return Err(err("big-endian CDR (00 00) is not supported".into())),
            [a, b] => {
                return Err(err(format!(
                    "representation {a:02x} {b:02x}, expected 00 01 (little-endian plain CDR)"
                )))
            }
        }
        Ok(Self { buf, at: 4 })
    }

    fn fail(&self, field: &str, reason: impl Into<String>) -> CdrError {
        CdrError {
            field: field.into(),
            offset: self.at,
            reason: reason.into(),
        }
    }

    fn take(&mut self, n: usize, align: usize, field: &str) -> Result<&'a [u8], CdrError> {
        let body = self.at - 4;
        let pad = (align - body % align) % align;
        let left = self.buf.len() - self.at;
        if pad.saturating_add(n) > left {
            return Err(self.fail(
                field,
                format!(
                    "needs {} bytes, {left} remain (a truncated message)",
                    pad.saturating_add(n)
                ),
            ));
        }
        self.at += pad;
        let s = &self.buf[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.at
    }

    /// A `uint8`.
    pub fn u8(&mut self, field: &str) -> Result<u8, CdrError> {
        Ok(self.take(1, 1, field)?[0])
    }

    /// A `bool`: 0 or 1, anything else refused.
    pub fn bool(&mut self, field: &str) -> Result<bool, CdrError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => {
                self.at -= 1;
                Err(self.fail(field, format!("a bool must be 0 or 1, got {v}")))
            }
        }
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &str) -> Result<u32, CdrError> {
        let b = self.take(4, 4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &str) -> Result<i32, CdrError> {
        let b = self.take(4, 4, field)?;
        Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A `float32`.
    pub fn f32(&mut self, field: &str) -> Result<f32, CdrError> {
        let b = self.take(4, 4, field)?;
        Ok(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &str) -> Result<f64, CdrError> {
        let b = self.take(8, 8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    /// A `string`: its declared length (with the NUL) must fit in the message, the last byte
    /// must be the NUL and the rest UTF-8.
    pub fn string(&mut self, field: &str) -> Result<String, CdrError> {
        let n = self.u32(field)? as usize;
        if n == 0 {
            // Some writers send an empty string as length 0 without a NUL.
            return Ok(String::new());
        }
        if n > self.remaining() {
            return Err(self.fail(
                field,
                format!(
                    "a string declares {n} bytes, {} remain in the message",
                    self.remaining()
                ),
            ));
        }
        let b = self.take(n, 1, field)?;
        if b[n - 1] != 0 {
            return Err(self.fail(field, "a string does not end in NUL"));
        }
        String::from_utf8(b[..n - 1].to_vec()).map_err(|e| self.fail(field, e.to_string()))
    }

    /// The length of a sequence of elements of at least `min_size` bytes each, checked
    /// against [`MAX_SEQUENCE_LEN`] and the bytes that remain.
    pub fn seq_len(&mut self, field: &str, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32(field)?;
        if n > MAX_SEQUENCE_LEN {
            return Err(self.fail(
                field,
                format!(
                    "a sequence declares {n} elements, above MAX_SEQUENCE_LEN = {MAX_SEQUENCE_LEN}"
                ),
            ));
        }
        let n = n as usize;
        if n.saturating_mul(min_size.max(1)) > self.remaining() {
            return Err(self.fail(
                field,
                format!(
                    "a sequence declares {n} elements of at least {} bytes, {} bytes remain in the message",
                    min_size.max(1),
                    self.remaining()
                ),
            ));
        }
        Ok(n)
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, field: &str) -> Result<Vec<u8>, CdrError> {
        let n = self.seq_len(field, 1)?;
        Ok(self.take(n, 1, field)?.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_is_relative_to_the_end_of_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.0);
        w.string("ab");
        w.u32(5);
        let b = w.finish();
        // header, u8, 7 bytes of padding, f64, len 3, "ab\0", 1 byte of padding, u32.
        let mut want = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        want.extend_from_slice(&1.0f64.to_le_bytes());
        want.extend_from_slice(&[3, 0, 0, 0, b'a', b'b', 0, 0, 5, 0, 0, 0]);
        assert_eq!(b, want);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.f64("b").unwrap(), 1.0);
        assert_eq!(r.string("c").unwrap(), "ab");
        assert_eq!(r.u32("d").unwrap(), 5);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn hostile_lengths_and_headers_are_refused_by_name() {
        let mut b = CDR_LE_HEADER.to_vec();
        b.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = CdrReader::new(&b).unwrap().string("frame_id").unwrap_err();
        assert_eq!(e.field, "frame_id");
        assert!(
            e.reason.contains("declares 4294967295 bytes, 0 remain"),
            "{e}"
        );
        let e = CdrReader::new(&b).unwrap().bytes("data").unwrap_err();
        assert!(e.reason.contains("MAX_SEQUENCE_LEN"), "{e}");
        let e = CdrReader::new(&[0, 0, 0, 0]).unwrap_err();
        assert!(e.to_string().contains("big-endian"), "{e}");
        let e = CdrReader::new(&[0, 1]).unwrap_err();
        assert!(e.to_string().contains("at least the 4-byte header"), "{e}");
        let e = CdrReader::new(&[0, 1, 0, 0, 1, 2])
            .unwrap()
            .f64("x")
            .unwrap_err();
        assert_eq!(e.offset, 4);
        assert!(e.reason.contains("truncated"), "{e}");
        let e = CdrReader::new(&[0, 1, 0, 0, 2])
            .unwrap()
            .bool("data")
            .unwrap_err();
        assert!(e.reason.contains("0 or 1, got 2"), "{e}");
    }
}
