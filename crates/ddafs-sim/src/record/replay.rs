//! Reads MCAP logs back and replays their observations through the estimator.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use ddafs_core::task::Estimate;
use ddafs_core::{
    Bounds, Contact, ConvexPolygon, Localizer, Observation, Point2, SubtaskState, Sweep, TaskSpec,
    Vector2,
};
use foxglove::messages::{Grid, Log, PointCloud};
use foxglove::Decode;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use super::topics::*;
use super::RecordError;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Largest MCAP file [`read_log`] reads (it reads the whole file into memory): 1 GiB.
pub const MAX_LOG_BYTES: u64 = 1 << 30;

/// Largest record the reader accepts, a top-level record, a chunk's compressed data or a
/// record inside a chunk: 64 MiB. A declared length above it is refused before anything is
/// allocated for it.
pub const MAX_RECORD_BYTES: u64 = 64 << 20;

/// Largest uncompressed size a chunk may declare: 256 MiB.
pub const MAX_CHUNK_UNCOMPRESSED_BYTES: u64 = 256 << 20;

/// Most uncompressed bytes the chunks of one file may declare together: 2 GiB, and never more
/// than [`MAX_COMPRESSION_RATIO`] times the file's size (but at least [`MAX_RECORD_BYTES`]),
/// so that a small file cannot expand to gigabytes.
pub const MAX_UNCOMPRESSED_BYTES: u64 = 2 << 30;

/// Most a file's chunks may expand, in declared uncompressed bytes per byte of file: 100
/// (ddafs's zstd recordings declare 2 to 2.5 times their file size: 2.1 for an ideal-sensor
/// episode, 2.4 for an arm episode with its 1 kHz wrench stream).
pub const MAX_COMPRESSION_RATIO: u64 = 100;

/// Most messages [`read_log`] keeps from one file: 20 million.
pub const MAX_MESSAGES: usize = 20_000_000;

/// The uncompressed budget of a file of `len` bytes ([`MAX_UNCOMPRESSED_BYTES`]).
fn uncompressed_budget(len: usize) -> u64 {
    (len as u64)
        .saturating_mul(MAX_COMPRESSION_RATIO)
        .clamp(MAX_RECORD_BYTES, MAX_UNCOMPRESSED_BYTES)
}

pub(crate) fn limit_error(
    path: &Path,
    what: String,
    value: u64,
    limit: &'static str,
    max: u64,
) -> RecordError {
    RecordError::LimitExceeded {
        path: path.to_path_buf(),
        what,
        value,
        limit,
        max,
    }
}

const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;

/// Checks that every length prefix of a schema or channel record fits in the record, so that
/// parsing it allocates no more than the record's size. Messages have none.
fn check_record_lengths(opcode: u8, data: &[u8]) -> Result<(), String> {
    struct Fields<'a> {
        data: &'a [u8],
        at: usize,
        end: usize,
        record: &'static str,
    }
    impl Fields<'_> {
        fn skip(&mut self, n: usize, what: &str) -> Result<(), String> {
            if self.end - self.at < n {
                return Err(format!(
                    "a {} record's {what} needs {n} bytes, {} remain in the record",
                    self.record,
                    self.end - self.at
                ));
            }
            self.at += n;
            Ok(())
        }
        /// A u32 length prefix and that many bytes; returns where they start.
        fn prefixed(&mut self, what: &str) -> Result<usize, String> {
            let at = self.at;
            self.skip(4, what)?;
            let b = &self.data[at..at + 4];
            let n = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize;
            let start = self.at;
            self.skip(n, what)?;
            Ok(start)
        }
    }
    let mut f = Fields {
        data,
        at: 0,
        end: data.len(),
        record: "",
    };
    match opcode {
        OP_SCHEMA => {
            f.record = "schema";
            f.skip(2, "id")?;
            f.prefixed("name")?;
            f.prefixed("encoding")?;
            f.prefixed("data")?;
        }
        OP_CHANNEL => {
            f.record = "channel";
            f.skip(4, "ids")?;
            f.prefixed("topic")?;
            f.prefixed("message encoding")?;
            let start = f.prefixed("metadata")?;
            // The metadata map: string pairs within its own length.
            let mut m = Fields {
                data,
                at: start,
                end: f.at,
                record: "channel",
            };
            while m.at < m.end {
                m.prefixed("metadata key")?;
                m.prefixed("metadata value")?;
            }
        }
        _ => {}
    }
    Ok(())
}

/// Where [`scan_records`] ended the data the reader is given, and why.
enum Cut {
    /// A record runs past the end of the file.
    Truncated(String),
    /// A record is malformed in a way the `mcap` reader does not check.
    Corrupt(String),
}

impl Cut {
    fn error(&self, path: &Path, messages: usize) -> RecordError {
        match self {
            Cut::Truncated(reason) => RecordError::Truncated {
                path: path.to_path_buf(),
                messages,
                reason: reason.clone(),
            },
            Cut::Corrupt(reason) => RecordError::Corrupt {
                path: path.to_path_buf(),
                messages,
                reason: reason.clone(),
            },
        }
    }
}

/// In an uncompressed chunk (body `body..end` of `buf`), a record that runs past the
/// chunk's records: `mcap` 0.26 subtracts each record's length from what remains of the
/// chunk without a check (an overflow panic in debug builds, a misread in release ones).
fn uncompressed_chunk_overrun(buf: &[u8], body: usize, end: usize) -> Option<String> {
    let u32_at = |at: usize| -> Option<usize> {
        buf.get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    };
    let u64_at = |at: usize| -> Option<u64> {
        buf.get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    };
    // Start and end times, uncompressed size, CRC, compression, compressed size, records.
    if u32_at(body + 28)? != 0 {
        return None;
    }
    let start = body + 40;
    let size = u64_at(body + 32)?;
    if start > end || size > (end - start) as u64 {
        // The reader refuses this itself (the records overrun the chunk record).
        return None;
    }
    let stop = start + size as usize;
    let mut at = start;
    while at < stop {
        let left = stop - at;
        if left < 9 {
            return Some(format!(
                "a record header at byte {at} needs 9 bytes, {left} remain in the chunk"
            ));
        }
        let len = u64_at(at + 1)?;
        if len > MAX_RECORD_BYTES {
            // The reader refuses this by name, before it subtracts anything.
            return None;
        }
        if len > (left - 9) as u64 {
            return Some(format!(
                "the record at byte {at} declares {len} bytes, {} remain in the chunk",
                left - 9
            ));
        }
        at += 9 + len as usize;
    }
    None
}

/// Walks the top-level records of `buf` (after the magic) before the MCAP reader sees them:
/// a record or a chunk above a cap is refused here, and a record that runs past the end of
/// the file ends the data the reader is given (the file is truncated there). Returns that
/// end and, for a truncated file, why.
fn scan_records(path: &Path, buf: &[u8]) -> Result<(usize, Option<Cut>), RecordError> {
    const OP_FOOTER: u8 = 0x02;
    const OP_CHUNK: u8 = 0x06;
    let u64_at = |at: usize| -> Option<u64> {
        buf.get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    };
    let budget = uncompressed_budget(buf.len());
    let mut declared: u64 = 0;
    let mut pos = MAGIC.len();
    while pos < buf.len() {
        let (Some(&opcode), Some(len)) = (buf.get(pos), u64_at(pos + 1)) else {
            return Ok((
                pos,
                Some(Cut::Truncated(format!("a record header cut at byte {pos}"))),
            ));
        };
        let body = pos + 9;
        let avail = (buf.len() - body) as u64;
        if len > MAX_RECORD_BYTES {
            return Err(limit_error(
                path,
                format!("record (opcode {opcode:#04x}) at byte {pos} declares a length of"),
                len,
                "MAX_RECORD_BYTES",
                MAX_RECORD_BYTES,
            ));
        }
        if len > avail {
            return Ok((
                pos,
                Some(Cut::Truncated(format!(
                    "the record (opcode {opcode:#04x}) at byte {pos} declares {len} bytes, {avail} remain in the file"
                ))),
            ));
        }
        if opcode == OP_CHUNK {
            // Chunk: start time, end time, uncompressed size, ...
            if let Some(size) = u64_at(body + 16).filter(|_| len >= 24) {
                if size > MAX_CHUNK_UNCOMPRESSED_BYTES {
                    return Err(limit_error(
                        path,
                        format!("chunk at byte {pos} declares an uncompressed size of"),
                        size,
                        "MAX_CHUNK_UNCOMPRESSED_BYTES",
                        MAX_CHUNK_UNCOMPRESSED_BYTES,
                    ));
                }
                declared = declared.saturating_add(size);
                if declared > budget {
                    return Err(limit_error(
                        path,
                        format!(
                            "the chunks up to byte {pos} of this {} byte file declare, uncompressed,",
                            buf.len()
                        ),
                        declared,
                        "MAX_UNCOMPRESSED_BYTES (or MAX_COMPRESSION_RATIO times the file size)",
                        budget,
                    ));
                }
            }
        }
        if opcode == OP_CHUNK {
            if let Some(reason) = uncompressed_chunk_overrun(buf, body, body + len as usize) {
                return Ok((
                    pos,
                    Some(Cut::Corrupt(format!("chunk at byte {pos}: {reason}"))),
                ));
            }
        }
        // `len <= avail` above, so this stays within the buffer.
        pos = body + len as usize;
        if opcode == OP_FOOTER {
            break;
        }
    }
    Ok((buf.len(), None))
}

/// The particle cloud of one `/belief/particles` message.
#[derive(Clone, Debug, PartialEq)]
pub struct CloudFrame {
    /// Log time, nanoseconds of simulated time.
    pub t_ns: u64,
    /// (x, y, yaw, weight) per point.
    pub points: Vec<[f32; 4]>,
}

/// The grid of one `/belief/grid` message.
#[derive(Clone, Debug, PartialEq)]
pub struct GridFrame {
    /// Log time, nanoseconds.
    pub t_ns: u64,
    /// Columns (x).
    pub nx: usize,
    /// Rows (y).
    pub ny: usize,
    /// Lower-left corner (x, y), metres.
    pub origin: [f64; 2],
    /// Cell size (dx, dy), metres.
    pub cell: [f64; 2],
    /// Probabilities, row-major (x fastest).
    pub probabilities: Vec<f32>,
}

/// One `/events` line.
#[derive(Clone, Debug, PartialEq)]
pub struct LogEvent {
    /// Log time, nanoseconds.
    pub t_ns: u64,
    /// The message.
    pub message: String,
}

/// What [`read_log`] found in a file.
#[derive(Clone, Debug, Default)]
pub struct LogContents {
    /// The file.
    pub path: PathBuf,
    /// The setup, if recorded.
    pub setup: Option<SetupMsg>,
    /// `/ddafs/observation`, in order, with their log times.
    pub observations: Vec<(u64, ObservationMsg)>,
    /// `/ddafs/estimate`, in order.
    pub estimates: Vec<(u64, EstimateMsg)>,
    /// `/wrench`, in order.
    pub wrenches: Vec<WrenchMsg>,
    /// `/belief/particles`, in order.
    pub clouds: Vec<CloudFrame>,
    /// `/belief/grid`, in order.
    pub grids: Vec<GridFrame>,
    /// `/events`, in order.
    pub events: Vec<LogEvent>,
    /// The summary, if the recording finished.
    pub summary: Option<SummaryMsg>,
    /// Messages per topic, every topic.
    pub counts: BTreeMap<String, usize>,
    /// `None` if the whole file read cleanly; otherwise why reading stopped early (lenient
    /// reads only).
    pub incomplete: Option<String>,
    /// Read from a rosbag2 bag: the observations come from its guarded moves, without
    /// contacts (replay computes them from `wrenches`).
    pub bag: bool,
}

/// The index of the next message on `topic` (0 for its first), counted in `counts`.
pub(crate) fn next_index(counts: &mut BTreeMap<String, usize>, topic: &str) -> usize {
    let c = counts.entry(topic.to_string()).or_insert(0);
    *c += 1;
    *c - 1
}

/// Message `index` of `topic` decoded from JSON; an error naming the message for another
/// encoding or a body that does not parse.
pub(crate) fn decode_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    topic: &str,
    index: usize,
    encoding: &str,
    data: &[u8],
) -> Result<T, RecordError> {
    if encoding != "json" {
        return Err(bad(
            path,
            topic,
            index,
            format!("message encoding {encoding:?}, expected \"json\""),
        ));
    }
    serde_json::from_slice(data).map_err(|e| bad(path, topic, index, e))
}

/// Message `index` of `topic` decoded as the protobuf schema `name`; an error naming the
/// message for another encoding or schema, or a body that does not decode.
pub(crate) fn decode_proto<T: Decode>(
    path: &Path,
    topic: &str,
    index: usize,
    encoding: &str,
    schema: &str,
    name: &str,
    data: &[u8],
) -> Result<T, RecordError> {
    if encoding != "protobuf" || schema != name {
        return Err(bad(
            path,
            topic,
            index,
            format!("expected protobuf {name}, got {encoding} {schema}"),
        ));
    }
    T::decode(data).map_err(|e| bad(path, topic, index, e))
}

pub(crate) fn bad(path: &Path, topic: &str, index: usize, reason: impl ToString) -> RecordError {
    RecordError::BadMessage {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index,
        reason: reason.to_string(),
    }
}

fn classify(path: &Path, messages: usize, e: &McapError) -> RecordError {
    let reason = e.to_string();
    let truncated = match e {
        McapError::UnexpectedEof | McapError::BadFooter => true,
        McapError::Parse(inner) => {
            let s = format!("{inner:?}");
            s.contains("UnexpectedEof") || s.contains("failed to fill whole buffer")
        }
        McapError::Io(io) => io.kind() == std::io::ErrorKind::UnexpectedEof,
        _ => false,
    };
    if truncated {
        RecordError::Truncated {
            path: path.to_path_buf(),
            messages,
            reason,
        }
    } else {
        RecordError::Corrupt {
            path: path.to_path_buf(),
            messages,
            reason,
        }
    }
}

/// Raw messages of a file: (topic, schema name, encoding, log time, data).
pub(crate) type Raw = (String, String, String, u64, Vec<u8>);

/// Every message of an MCAP file in memory, after the checks against the caps; with
/// `lenient`, what came before damage and why reading stopped.
pub(crate) fn raw_messages(
    path: &Path,
    buf: &[u8],
    lenient: bool,
) -> Result<(Vec<Raw>, Option<String>), RecordError> {
    if buf.len() < MAGIC.len() || &buf[..MAGIC.len()] != MAGIC {
        let head: Vec<String> = buf.iter().take(8).map(|b| format!("{b:02x}")).collect();
        return Err(RecordError::NotMcap {
            path: path.to_path_buf(),
            reason: if buf.is_empty() {
                "the file is empty".into()
            } else {
                format!("it starts with bytes {}", head.join(" "))
            },
        });
    }
    let (data_end, cut) = scan_records(path, buf)?;
    let full = buf;
    let buf = &buf[..data_end];
    let run = || -> Result<(Vec<Raw>, Option<String>), RecordError> {
        // The reader refuses records longer than this instead of allocating for a corrupt
        // length field (MAX_RECORD_BYTES).
        let limit = MAX_RECORD_BYTES.min(uncompressed_budget(full.len())) as usize;
        let options = LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_record_length_limit(limit);
        let mut reader = LinearReader::new_with_options(options);
        let mut rest = buf;
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut channels: HashMap<u16, (String, String, String)> = HashMap::new();
        let mut out = Vec::new();
        let mut stop = None;
        let mut fail = |e: RecordError| -> Result<(), RecordError> {
            if lenient {
                stop = Some(e.to_string());
                Ok(())
            } else {
                Err(e)
            }
        };
        while let Some(event) = reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let n = need.min(rest.len());
                    reader.insert(n).copy_from_slice(&rest[..n]);
                    reader.notify_read(n);
                    rest = &rest[n..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    // Only schemas, channels and messages matter here. The mcap crate reserves
                    // a string's declared length before reading it, so their length prefixes
                    // are checked against the record first.
                    if !matches!(opcode, OP_SCHEMA | OP_CHANNEL | OP_MESSAGE) {
                        continue;
                    }
                    if let Err(reason) = check_record_lengths(opcode, data) {
                        fail(RecordError::Corrupt {
                            path: path.to_path_buf(),
                            messages: out.len(),
                            reason,
                        })?;
                        break;
                    }
                    match mcap::parse_record(opcode, data) {
                        Ok(Record::Schema { header, .. }) => {
                            schemas.insert(header.id, header.name);
                        }
                        Ok(Record::Channel(c)) => {
                            let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                            channels.insert(c.id, (c.topic, schema, c.message_encoding));
                        }
                        Ok(Record::Message { .. }) if out.len() >= MAX_MESSAGES => {
                            return Err(limit_error(
                                path,
                                "the number of messages reached".into(),
                                out.len() as u64,
                                "MAX_MESSAGES",
                                MAX_MESSAGES as u64,
                            ));
                        }
                        Ok(Record::Message { header, data }) => {
                            let Some((topic, schema, enc)) = channels.get(&header.channel_id)
                            else {
                                let e = RecordError::Corrupt {
                                    path: path.to_path_buf(),
                                    messages: out.len(),
                                    reason: format!(
                                        "a message on unknown channel {}",
                                        header.channel_id
                                    ),
                                };
                                fail(e)?;
                                break;
                            };
                            out.push((
                                topic.clone(),
                                schema.clone(),
                                enc.clone(),
                                header.log_time,
                                data.into_owned(),
                            ));
                        }
                        Ok(_) => {}
                        Err(e) => {
                            let e = classify(path, out.len(), &e);
                            fail(e)?;
                            break;
                        }
                    }
                }
                Err(McapError::RecordTooLarge { opcode, len }) => {
                    return Err(limit_error(
                        path,
                        format!(
                            "a record (opcode {opcode:#04x}) inside a chunk declares a length of"
                        ),
                        len,
                        "MAX_RECORD_BYTES",
                        limit as u64,
                    ));
                }
                Err(McapError::ChunkTooLarge(len)) => {
                    return Err(limit_error(
                        path,
                        "a chunk needs a buffer of".into(),
                        len,
                        "MAX_RECORD_BYTES",
                        limit as u64,
                    ));
                }
                Err(e) => {
                    let mut e = classify(path, out.len(), &e);
                    if let (RecordError::Truncated { .. }, Some(cut)) = (&e, &cut) {
                        // The data ends where the scan cut it: say why.
                        e = cut.error(path, out.len());
                    }
                    fail(e)?;
                    break;
                }
            }
        }
        if let (Some(cut), None) = (&cut, &stop) {
            // The data ends where the scan cut it.
            let err = cut.error(path, out.len());
            if !lenient {
                return Err(err);
            }
            stop = Some(err.to_string());
        }
        // A recording killed mid-episode has no data-end record: the stream just ends.
        if stop.is_none() && !buf.ends_with(MAGIC) {
            let err = RecordError::Truncated {
                path: path.to_path_buf(),
                messages: out.len(),
                reason: "the file has no footer (it does not end with the MCAP magic)".into(),
            };
            if !lenient {
                return Err(err);
            }
            stop = Some(err.to_string());
        }
        Ok((out, stop))
    };
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)) {
        Ok(r) => r,
        Err(_) => Err(RecordError::Corrupt {
            path: path.to_path_buf(),
            messages: 0,
            reason: "the MCAP reader failed on a malformed record".into(),
        }),
    }
}

pub(crate) fn f32_at(d: &[u8], off: usize) -> Option<f32> {
    d.get(off..off + 4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn cloud(path: &Path, index: usize, t_ns: u64, pc: &PointCloud) -> Result<CloudFrame, RecordError> {
    let off = |name: &str| {
        pc.fields
            .iter()
            .find(|f| f.name == name && f.r#type == 7)
            .map(|f| f.offset as usize)
    };
    let (Some(x), Some(y), Some(yaw), Some(w)) = (off("x"), off("y"), off("yaw"), off("weight"))
    else {
        return Err(bad(
            path,
            PARTICLES,
            index,
            "needs float32 fields x, y, yaw, weight",
        ));
    };
    let stride = pc.point_stride as usize;
    // Every field within the stride, checked before allocating a point per stride.
    if [x, y, yaw, w].iter().any(|&o| o.saturating_add(4) > stride) {
        return Err(bad(
            path,
            PARTICLES,
            index,
            format!("a field offset runs past the point stride {stride}"),
        ));
    }
    if stride == 0 || !pc.data.len().is_multiple_of(stride) {
        return Err(bad(
            path,
            PARTICLES,
            index,
            "data is not a whole number of points",
        ));
    }
    let mut points = Vec::with_capacity(pc.data.len() / stride);
    for p in pc.data.chunks(stride) {
        match (f32_at(p, x), f32_at(p, y), f32_at(p, yaw), f32_at(p, w)) {
            (Some(a), Some(b), Some(c), Some(d)) => points.push([a, b, c, d]),
            _ => {
                return Err(bad(
                    path,
                    PARTICLES,
                    index,
                    "field offset beyond the point stride",
                ))
            }
        }
    }
    Ok(CloudFrame { t_ns, points })
}

pub(crate) fn grid(
    path: &Path,
    index: usize,
    t_ns: u64,
    g: &Grid,
) -> Result<GridFrame, RecordError> {
    let nx = g.column_count as usize;
    let rs = g.row_stride as usize;
    let cs = g.cell_stride as usize;
    let off = g
        .fields
        .iter()
        .find(|f| f.name == "probability" && f.r#type == 7)
        .map(|f| f.offset as usize);
    let Some(off) = off else {
        return Err(bad(path, GRID, index, "needs a float32 field probability"));
    };
    if nx == 0 || rs == 0 || cs == 0 || !g.data.len().is_multiple_of(rs) {
        return Err(bad(path, GRID, index, "inconsistent grid size and strides"));
    }
    // Cells hold a float32 and rows do not overlap, so the cells fit in the data: checked
    // before allocating nx × ny of them.
    if off.saturating_add(4) > cs || nx.checked_mul(cs).is_none_or(|row| row > rs) {
        return Err(bad(
            path,
            GRID,
            index,
            format!("{nx} columns of stride {cs} (field at {off}) do not fit the row stride {rs}"),
        ));
    }
    let ny = g.data.len() / rs;
    let mut probabilities = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let Some(v) = f32_at(&g.data, iy * rs + ix * cs + off) else {
                return Err(bad(path, GRID, index, "cell beyond the data"));
            };
            probabilities.push(v);
        }
    }
    let p = g.pose.and_then(|p| p.position).unwrap_or_default();
    let c = g.cell_size.unwrap_or_default();
    Ok(GridFrame {
        t_ns,
        nx,
        ny,
        origin: [p.x, p.y],
        cell: [c.x, c.y],
        probabilities,
    })
}

/// Reads every message of an MCAP file that ddafs knows, checking chunk CRCs.
///
/// With `lenient`, a truncated or damaged file yields what was read before the damage
/// (every complete chunk of an interrupted recording) and says why in
/// [`LogContents::incomplete`]; otherwise it is an error. Messages that do not decode are
/// errors either way.
///
/// Files above [`MAX_LOG_BYTES`], and records, chunks or message counts above the other caps
/// of this module, give [`RecordError::LimitExceeded`] (lenient or not).
pub fn read_log(path: &Path, lenient: bool) -> Result<LogContents, RecordError> {
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_LOG_BYTES {
        return Err(limit_error(
            path,
            "the file's size".into(),
            size,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        ));
    }
    let buf = std::fs::read(path).map_err(io)?;
    read_log_bytes(path, &buf, lenient)
}

/// [`read_log`] of a file already in memory; `path` only names it in errors.
pub fn read_log_bytes(path: &Path, buf: &[u8], lenient: bool) -> Result<LogContents, RecordError> {
    if buf.len() as u64 > MAX_LOG_BYTES {
        return Err(limit_error(
            path,
            "the file's size".into(),
            buf.len() as u64,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        ));
    }
    let (raw, incomplete) = raw_messages(path, buf, lenient)?;
    log_from_raw(path, raw, incomplete)
}

/// Whether a `/ddafs/setup` message is a 6-DOF recording's (`"dofs": 6`).
pub(crate) fn is_setup3(encoding: &str, data: &[u8]) -> bool {
    #[derive(serde::Deserialize)]
    struct Dofs {
        #[serde(default)]
        dofs: Option<u32>,
    }
    encoding == "json"
        && serde_json::from_slice::<Dofs>(data)
            .is_ok_and(|d| d.dofs == Some(super::topics3::DOFS_6))
}

/// The messages ddafs knows among `raw`, decoded.
fn log_from_raw(
    path: &Path,
    raw: Vec<Raw>,
    incomplete: Option<String>,
) -> Result<LogContents, RecordError> {
    let mut log = LogContents {
        path: path.to_path_buf(),
        incomplete,
        ..Default::default()
    };
    for (topic, schema, encoding, t, data) in raw {
        let index = next_index(&mut log.counts, &topic);
        macro_rules! json {
            () => {
                decode_json(path, &topic, index, &encoding, &data)?
            };
        }
        macro_rules! proto {
            ($t:ty, $name:expr) => {
                decode_proto::<$t>(path, &topic, index, &encoding, &schema, $name, &data)?
            };
        }
        match topic.as_str() {
            SETUP if is_setup3(&encoding, &data) => {
                return Err(RecordError::SpatialLog {
                    path: path.to_path_buf(),
                })
            }
            SETUP => log.setup = Some(json!()),
            OBSERVATION => log.observations.push((t, json!())),
            ESTIMATE_JSON => log.estimates.push((t, json!())),
            WRENCH => log.wrenches.push(json!()),
            SUMMARY => log.summary = Some(json!()),
            PARTICLES => {
                let pc = proto!(PointCloud, "foxglove.PointCloud");
                log.clouds.push(cloud(path, index, t, &pc)?);
            }
            GRID => {
                let g = proto!(Grid, "foxglove.Grid");
                log.grids.push(grid(path, index, t, &g)?);
            }
            EVENTS => {
                let l = proto!(Log, "foxglove.Log");
                log.events.push(LogEvent {
                    t_ns: t,
                    message: l.message,
                });
            }
            _ => {}
        }
    }
    Ok(log)
}

/// What replay uses besides the log; each `None` is taken from the log's `/ddafs/setup`.
#[derive(Clone, Debug, Default)]
pub struct ReplayOptions {
    /// The task to run (e.g. another particle count).
    pub task: Option<TaskSpec>,
    /// The object polygon.
    pub shape: Option<ConvexPolygon>,
    /// The table.
    pub table: Option<Bounds>,
    /// The estimator's seed (0 when neither given nor recorded).
    pub seed: Option<u64>,
    /// Use the complete chunks of a truncated or damaged file instead of failing.
    pub lenient: bool,
    /// Compute each sweep's contact from its `/wrench` samples (force, torque and reported
    /// tip) with this arm's stop threshold, averaging window and sensor geometry
    /// ([`ArmConfig::contact_from_stream`](crate::arm::ArmConfig::contact_from_stream)),
    /// instead of taking the contact recorded in `/ddafs/observation`: a log of raw wrenches
    /// from a robot then needs no contacts of its own.
    pub contacts_from_wrenches: Option<crate::arm::ArmConfig>,
    /// Where a rosbag2 bag keeps the wrench, the tool's pose and the guarded moves (used
    /// when the log is a bag: a directory, or an MCAP file of CDR messages). A bag's
    /// contacts are always computed from its wrenches, with `contacts_from_wrenches`'s arm
    /// settings if given, else the arm's defaults.
    pub bag: super::rosbag::BagOptions,
}

/// The outcome of a replay.
#[derive(Clone, Debug)]
pub struct ReplayResult {
    /// The estimate after the last observation replayed.
    pub estimate: Estimate,
    /// Observations the estimator took (or refused, once).
    pub observations_used: usize,
    /// Observations in the log.
    pub observations_in_log: usize,
    /// Where the task stands at the end.
    pub state: SubtaskState,
    /// Whether the estimator wanted more sweeps than the log has.
    pub log_exhausted: bool,
    /// The estimator refused an observation (every hypothesis ruled out), with why.
    pub lost: Option<String>,
    /// Observations whose recorded planned sweep differs from the one the estimator planned
    /// (0 when replaying a recording with its own task).
    pub plan_mismatches: usize,
    /// The recorded final estimate, if the log has one.
    pub recorded: Option<EstimateMsg>,
    /// Whether the replayed estimate equals the recorded one bit for bit (position, yaw,
    /// covariance); `None` without a recorded estimate.
    pub matches_recording: Option<bool>,
    /// The seed the estimator ran with.
    pub seed: u64,
    /// The task's name.
    pub task_name: String,
}

fn sweep_of(path: &Path, i: usize, s: &SweepMsg, radius: f64) -> Result<Sweep, RecordError> {
    let r = s.radius.unwrap_or(radius);
    Sweep::new(
        Point2::new(s.start[0], s.start[1]),
        Point2::new(s.end[0], s.end[1]),
        r,
    )
    .map_err(|e| bad(path, OBSERVATION, i, e))
}

fn observation_of(
    path: &Path,
    i: usize,
    o: &ObservationMsg,
    radius: f64,
) -> Result<Observation, RecordError> {
    let travelled = sweep_of(path, i, &o.travelled, radius)?;
    let contact = match &o.contact {
        None => None,
        Some(c) => {
            let p = Point2::new(c.point[0], c.point[1]);
            let n = c.normal.map(|n| Vector2::new(n[0], n[1]));
            let checked = Contact::new(p, n).map_err(|e| bad(path, OBSERVATION, i, e))?;
            // A recorded normal is already the unit vector the estimator saw: keep its bits
            // (normalising again could move the last one). Others are normalised.
            match n {
                Some(v) if (v.norm() - 1.0).abs() <= 1e-12 => Some(
                    serde_json::from_value::<Contact>(serde_json::json!({
                        "point": [p.x, p.y],
                        "normal": [v.x, v.y],
                    }))
                    .unwrap_or(checked),
                ),
                _ => Some(checked),
            }
        }
    };
    Ok(Observation {
        travelled,
        contact,
        blocked: o.blocked,
    })
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// Replays `log` through a fresh [`Localizer`]: for each observation in order,
/// `next_action()` then `observe()`, until the log or the task ends.
pub fn replay(log: &LogContents, opts: &ReplayOptions) -> Result<ReplayResult, RecordError> {
    let path = log.path.as_path();
    let setup = log.setup.as_ref();
    let mut task = match (&opts.task, setup) {
        (Some(t), _) => t.clone(),
        (None, Some(s)) => s.task.clone(),
        (None, None) => {
            return Err(RecordError::MissingSetup {
                path: path.to_path_buf(),
                what: "the task (--task FILE)",
            })
        }
    };
    // Observations replayed under another task or seed (or a robot's log) answer other
    // plans than this one's: the Localizer's checks against the plan are for live loops.
    let own_plan =
        opts.task.is_none() && setup.is_some_and(|s| opts.seed.is_none_or(|seed| seed == s.seed));
    if !own_plan {
        task.checks.enabled = false;
    }
    let est_err = |source| RecordError::Estimator {
        path: path.to_path_buf(),
        source,
    };
    let shape = match (&opts.shape, setup) {
        (Some(s), _) => s.clone(),
        (None, Some(s)) => {
            ConvexPolygon::new(s.shape.iter().map(|v| Point2::new(v[0], v[1])).collect())
                .map_err(est_err)?
        }
        (None, None) => {
            return Err(RecordError::MissingSetup {
                path: path.to_path_buf(),
                what: "the object polygon (--rectangle or --polygon)",
            })
        }
    };
    let table = match (opts.table, setup) {
        (Some(t), _) => t,
        (None, Some(s)) => {
            Bounds::new(s.table[0], s.table[1], s.table[2], s.table[3]).map_err(est_err)?
        }
        (None, None) => {
            return Err(RecordError::MissingSetup {
                path: path.to_path_buf(),
                what: "the table (--table X0 Y0 X1 Y1)",
            })
        }
    };
    let seed = opts.seed.or(setup.map(|s| s.seed)).unwrap_or(0);
    if log.observations.is_empty() {
        return Err(RecordError::MissingTopic {
            path: path.to_path_buf(),
            topic: OBSERVATION,
            reason: "replay runs the estimator on these observations",
        });
    }
    if let Some(cfg) = &opts.contacts_from_wrenches {
        cfg.validate().map_err(est_err)?;
        if log.wrenches.is_empty() {
            return Err(RecordError::MissingTopic {
                path: path.to_path_buf(),
                topic: super::topics::WRENCH,
                reason: "contacts from wrenches need the FT stream",
            });
        }
    }
    let mut loc = Localizer::new(&task, &shape, table, seed).map_err(est_err)?;
    let radius = task.tip_radius;
    let mut used = 0;
    let mut lost = None;
    let mut mismatches = 0;
    let mut exhausted = true;
    for (i, (_, o)) in log.observations.iter().enumerate() {
        let Some(action) = loc.next_action() else {
            exhausted = false;
            break;
        };
        let mut obs = observation_of(path, i, o, radius)?;
        if let (Some(cfg), false) = (&opts.contacts_from_wrenches, obs.blocked) {
            let samples: Vec<crate::episode::WrenchSample> = log
                .wrenches
                .iter()
                .filter(|w| w.sweep == i)
                .map(|w| crate::episode::WrenchSample {
                    t: w.t,
                    sweep: w.sweep,
                    force: w.force,
                    torque: w.torque,
                    tip: w.tip,
                })
                .collect();
            if samples.is_empty() {
                return Err(bad(
                    path,
                    super::topics::WRENCH,
                    i,
                    format!("no samples for sweep {i}, so no contact can be computed for it"),
                ));
            }
            obs.contact = cfg
                .contact_from_stream(&samples, radius)
                .map_err(|e| bad(path, super::topics::WRENCH, i, e))?;
        }
        if let Some(p) = &o.planned {
            let planned = sweep_of(path, i, p, radius)?;
            if planned != action.sweep {
                mismatches += 1;
            }
        }
        used += 1;
        if let Err(e) = loc.observe(&obs) {
            lost = Some(e.to_string());
            exhausted = false;
            break;
        }
    }
    if exhausted {
        exhausted = loc.next_action().is_some();
    }
    let estimate = loc.estimate();
    let recorded = log
        .summary
        .as_ref()
        .map(|s| s.estimate.clone())
        .or_else(|| log.estimates.last().map(|(_, e)| e.clone()));
    let matches_recording = recorded.as_ref().map(|r| {
        let c = estimate.covariance;
        same(r.x, estimate.x)
            && same(r.y, estimate.y)
            && match (r.yaw, estimate.yaw) {
                (Some(a), Some(b)) => same(a, b),
                (None, None) => true,
                _ => false,
            }
            && (0..9).all(|k| same(r.covariance[k], c[(k / 3, k % 3)]))
    });
    Ok(ReplayResult {
        estimate,
        observations_used: used,
        observations_in_log: log.observations.len(),
        state: loc.subtask(),
        log_exhausted: exhausted,
        lost,
        plan_mismatches: mismatches,
        recorded,
        matches_recording,
        seed,
        task_name: task.name.clone(),
    })
}

/// [`read_log`] then [`replay`]; a rosbag2 bag (a directory with `metadata.yaml`, or an
/// MCAP file whose messages are CDR) is read with [`super::rosbag::read_bag`] instead, its
/// contacts computed from its wrenches.
pub fn replay_file(
    path: &Path,
    opts: &ReplayOptions,
) -> Result<(LogContents, ReplayResult), RecordError> {
    let log = read_any(path, opts)?;
    let r = if log.bag {
        let mut o = opts.clone();
        o.contacts_from_wrenches = Some(
            opts.contacts_from_wrenches
                .or(opts.bag.arm)
                .unwrap_or_default(),
        );
        replay(&log, &o)?
    } else if opts.bag.arm.is_some() && opts.contacts_from_wrenches.is_none() {
        return Err(RecordError::InvalidOption {
            name: "arm",
            reason: format!(
                "{} is not a rosbag2 bag: arm settings apply to contacts from wrenches (--contacts-from-wrenches, contacts_from_wrenches=True) or to a bag",
                path.display()
            ),
        });
    } else {
        replay(&log, opts)?
    };
    Ok((log, r))
}

/// A ddafs log or a rosbag2 bag, read for replay.
fn read_any(path: &Path, opts: &ReplayOptions) -> Result<LogContents, RecordError> {
    if path.is_dir() {
        let mut log = super::rosbag::read_bag(path, &opts.bag, opts.lenient)?.log;
        log.bag = true;
        return Ok(log);
    }
    let io = |source| RecordError::Io {
        path: path.to_path_buf(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    if size > MAX_LOG_BYTES {
        return Err(limit_error(
            path,
            "the file's size".into(),
            size,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        ));
    }
    let buf = std::fs::read(path).map_err(io)?;
    read_any_bytes(path, &buf, opts)
}

/// [`replay_file`]'s reading of a file already in memory: a bag if its messages are CDR.
pub fn read_any_bytes(
    path: &Path,
    buf: &[u8],
    opts: &ReplayOptions,
) -> Result<LogContents, RecordError> {
    let (raw, incomplete) = raw_messages(path, buf, opts.lenient)?;
    if super::rosbag::is_cdr(&raw) {
        let mut log = super::rosbag::bag_from_messages(path, &raw, incomplete, &opts.bag)?.log;
        log.bag = true;
        return Ok(log);
    }
    log_from_raw(path, raw, incomplete)
}

#[cfg(test)]
mod tests {
    //! Hostile files and messages: each is refused with an error naming the limit or the
    //! problem, before anything of the declared size is allocated.

    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend_from_slice(&(body.len() as u64).to_le_bytes());
        r.extend_from_slice(body);
        r
    }

    fn header() -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        // Header: profile "", library "x".
        let mut h = 0u32.to_le_bytes().to_vec();
        h.extend_from_slice(&1u32.to_le_bytes());
        h.push(b'x');
        b.extend(record(0x01, &h));
        b
    }

    fn chunk(uncompressed_size: u64, compression: &str, records: &[u8]) -> Vec<u8> {
        let mut c = Vec::new();
        c.extend_from_slice(&0u64.to_le_bytes());
        c.extend_from_slice(&0u64.to_le_bytes());
        c.extend_from_slice(&uncompressed_size.to_le_bytes());
        c.extend_from_slice(&0u32.to_le_bytes());
        c.extend_from_slice(&(compression.len() as u32).to_le_bytes());
        c.extend_from_slice(compression.as_bytes());
        c.extend_from_slice(&(records.len() as u64).to_le_bytes());
        c.extend_from_slice(records);
        record(0x06, &c)
    }

    fn read(bytes: &[u8], lenient: bool) -> Result<LogContents, RecordError> {
        read_log_bytes(Path::new("hostile.mcap"), bytes, lenient)
    }

    #[test]
    fn a_chunk_declaring_a_terabyte_uncompressed_is_refused_by_name() {
        let mut b = header();
        b.extend(chunk(1 << 40, "zstd", &[0x28, 0xb5, 0x2f, 0xfd]));
        b.extend(MAGIC);
        for lenient in [false, true] {
            let e = read(&b, lenient).unwrap_err();
            assert!(
                matches!(e, RecordError::LimitExceeded { value, .. } if value == 1 << 40),
                "{e}"
            );
            let s = e.to_string();
            assert!(
                s.contains("MAX_CHUNK_UNCOMPRESSED_BYTES") && s.contains("1099511627776"),
                "{s}"
            );
            assert!(s.contains("hostile.mcap"), "{s}");
        }
    }

    #[test]
    fn chunks_expanding_far_beyond_the_file_are_refused() {
        // Each chunk under the per-chunk cap, together far above 100 times the file.
        let mut b = header();
        for _ in 0..3 {
            b.extend(chunk(MAX_CHUNK_UNCOMPRESSED_BYTES, "zstd", &[0; 8]));
        }
        b.extend(MAGIC);
        let e = read(&b, true).unwrap_err();
        assert!(e.to_string().contains("MAX_UNCOMPRESSED_BYTES"), "{e}");
        assert!(
            matches!(e, RecordError::LimitExceeded { max, .. } if max == MAX_RECORD_BYTES),
            "{e}"
        );
    }

    #[test]
    fn a_record_length_past_the_end_of_the_file_is_a_truncation() {
        let mut b = header();
        let mut r = vec![0x05];
        r.extend_from_slice(&(1u64 << 20).to_le_bytes());
        r.extend_from_slice(&[0; 30]);
        b.extend(r);
        let e = read(&b, false).unwrap_err();
        assert!(matches!(e, RecordError::Truncated { .. }), "{e}");
        assert!(
            e.to_string().contains("declares 1048576 bytes, 30 remain"),
            "{e}"
        );
        let log = read(&b, true).unwrap();
        assert!(log.incomplete.unwrap().contains("1048576"));
        // Beyond the record cap it is refused by name.
        let mut b = header();
        let mut r = vec![0x05];
        r.extend_from_slice(&u64::MAX.to_le_bytes());
        b.extend(r);
        let e = read(&b, true).unwrap_err();
        assert!(e.to_string().contains("MAX_RECORD_BYTES"), "{e}");
    }

    #[test]
    fn a_record_inside_a_chunk_declaring_a_huge_length_is_refused() {
        let mut inner = vec![0x05];
        inner.extend_from_slice(&(1u64 << 40).to_le_bytes());
        inner.extend_from_slice(&[0; 22]);
        let mut b = header();
        b.extend(chunk(inner.len() as u64, "", &inner));
        b.extend(MAGIC);
        let e = read(&b, false).unwrap_err();
        assert!(e.to_string().contains("MAX_RECORD_BYTES"), "{e}");
        assert!(e.to_string().contains("1099511627776"), "{e}");
    }

    #[test]
    fn a_record_overrunning_an_uncompressed_chunk_is_corrupt() {
        // Found by ddafs-fuzz (dev profile): mcap subtracted the record's length from the
        // chunk's remaining size unchecked, an overflow panic ddafs could only catch.
        let mut inner = vec![0x05];
        inner.extend_from_slice(&40u64.to_le_bytes());
        inner.extend_from_slice(&[0; 22]);
        let mut b = header();
        let first = b.len();
        b.extend(chunk(inner.len() as u64, "", &inner));
        b.extend(MAGIC);
        let e = read(&b, false).unwrap_err();
        let s = e.to_string();
        assert!(matches!(e, RecordError::Corrupt { .. }), "{s}");
        assert!(
            s.contains(&format!("chunk at byte {first}: the record at byte"))
                && s.contains("declares 40 bytes, 22 remain in the chunk"),
            "{s}"
        );
        assert!(!s.contains("failed on a malformed record"), "{s}");
        // Lenient: what came before the chunk, and why it stopped.
        let log = read(&b, true).unwrap();
        assert!(log.incomplete.unwrap().contains("remain in the chunk"));
        // A header cut by the chunk's end, likewise.
        let mut b = header();
        b.extend(chunk(4, "", &[0x05, 1, 0, 0]));
        b.extend(MAGIC);
        let e = read(&b, false).unwrap_err();
        assert!(
            e.to_string()
                .contains("needs 9 bytes, 4 remain in the chunk"),
            "{e}"
        );
    }

    #[test]
    fn a_channel_whose_topic_declares_gigabytes_is_corrupt_not_allocated() {
        // Found by ddafs-fuzz: mcap reserves a string's declared length before reading it.
        let mut c = 1u16.to_le_bytes().to_vec();
        c.extend_from_slice(&0u16.to_le_bytes());
        c.extend_from_slice(&0x8000_0003u32.to_le_bytes());
        c.extend_from_slice(b"/ddafs");
        let mut b = header();
        b.extend(record(0x04, &c));
        b.extend(MAGIC);
        let e = read(&b, false).unwrap_err();
        assert!(matches!(e, RecordError::Corrupt { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("channel record's topic needs 2147483651 bytes"),
            "{e}"
        );
        // A schema's data, and a metadata value, likewise.
        let mut s = 1u16.to_le_bytes().to_vec();
        s.extend_from_slice(&1u32.to_le_bytes());
        s.push(b'n');
        s.extend_from_slice(&0u32.to_le_bytes());
        s.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(check_record_lengths(OP_SCHEMA, &s)
            .unwrap_err()
            .contains("schema record's data"));
        let mut c = vec![0; 4];
        c.extend_from_slice(&0u32.to_le_bytes());
        c.extend_from_slice(&0u32.to_le_bytes());
        c.extend_from_slice(&9u32.to_le_bytes());
        c.extend_from_slice(&1u32.to_le_bytes());
        c.push(b'k');
        c.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = check_record_lengths(OP_CHANNEL, &c).unwrap_err();
        assert!(e.contains("metadata value"), "{e}");
    }

    #[test]
    fn a_file_above_the_size_cap_is_refused_before_reading() {
        let e = limit_error(
            Path::new("big.mcap"),
            "the file's size".into(),
            MAX_LOG_BYTES + 1,
            "MAX_LOG_BYTES",
            MAX_LOG_BYTES,
        );
        assert_eq!(
            e.to_string(),
            format!(
                "big.mcap: the file's size {}, above the limit MAX_LOG_BYTES = {}",
                MAX_LOG_BYTES + 1,
                MAX_LOG_BYTES
            )
        );
    }

    #[test]
    fn grids_and_clouds_whose_sizes_exceed_their_data_are_refused() {
        use foxglove::messages::PackedElementField;
        let field = |name: &str, offset: u32| PackedElementField {
            name: name.into(),
            offset,
            r#type: 7,
        };
        // 4e9 columns over 8 bytes of data: before the fix, a capacity of 4e9 × rows.
        let g = Grid {
            column_count: 4_000_000_000,
            row_stride: 8,
            cell_stride: 4,
            fields: vec![field("probability", 0)],
            data: vec![0; 8].into(),
            ..Default::default()
        };
        let e = grid(Path::new("g.mcap"), 0, 0, &g).unwrap_err();
        assert!(e.to_string().contains("do not fit the row stride 8"), "{e}");
        let ok = Grid {
            column_count: 2,
            ..g.clone()
        };
        assert_eq!(
            grid(Path::new("g.mcap"), 0, 0, &ok)
                .unwrap()
                .probabilities
                .len(),
            2
        );
        // A stride of 1 byte with float32 fields: before, 16 bytes allocated per data byte.
        let pc = PointCloud {
            point_stride: 1,
            fields: vec![
                field("x", 0),
                field("y", 4),
                field("yaw", 8),
                field("weight", 12),
            ],
            data: vec![0; 64].into(),
            ..Default::default()
        };
        let e = cloud(Path::new("c.mcap"), 0, 0, &pc).unwrap_err();
        assert!(e.to_string().contains("past the point stride 1"), "{e}");
        let ok = PointCloud {
            point_stride: 16,
            ..pc
        };
        assert_eq!(
            cloud(Path::new("c.mcap"), 0, 0, &ok).unwrap().points.len(),
            4
        );
    }
}
