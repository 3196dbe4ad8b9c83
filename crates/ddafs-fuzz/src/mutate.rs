//! The mutators: generic byte mutations, text mutations for TOML and JSON, and MCAP
//! structure mutations (message level, re-encoded with random writer options, and header
//! fields set to boundary values).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The generator every mutator draws from.
pub type FuzzRng = ChaCha8Rng;

/// Integers at type boundaries, little-endian, written over 1, 2, 4 or 8 bytes.
const INTERESTING_U64: &[u64] = &[
    0,
    1,
    2,
    0x7f,
    0x80,
    0xff,
    0x7fff,
    0x8000,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    1 << 32,
    1 << 40,
    1 << 62,
    0x7fff_ffff_ffff_ffff,
    0x8000_0000_0000_0000,
    u64::MAX,
];

/// Floats that break arithmetic, written as f64 or f32 bit patterns.
const INTERESTING_F64: &[f64] = &[
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    5e-324,
    1e-9,
    -1.0,
    1e308,
    f64::MAX,
    4e9,
];

/// Replacements for a number in TOML or JSON text.
pub const TEXT_NUMBERS: &[&str] = &[
    "nan",
    "+nan",
    "-nan",
    "inf",
    "-inf",
    "NaN",
    "Infinity",
    "1e308",
    "1e309",
    "-1e308",
    "1e-320",
    "5e-324",
    "1e-9",
    "-1",
    "-0.0",
    "0",
    "0.0",
    "1",
    "2",
    "4000000000",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "99999999999999999999",
    "-9223372036854775808",
    "0.5000000001",
    "80.0000001",
    "1.0",
    "3",
    "100000",
];

/// Words of ddafs's task files (enum values and keys), spliced into text.
pub const TASK_WORDS: &[&str] = &[
    "grid",
    "particles",
    "polygon",
    "bounding-circle",
    "raster",
    "open-loop",
    "info",
    "first-contact",
    "converged",
    "linear",
    "lut",
    "contact",
    "guarded",
    "length",
    "time",
    "analytic",
    "parry",
    "x",
    "y",
    "yaw",
    "short_side",
    "bounding_radius",
    "exponential",
];

/// Whole lines to insert into a task file.
pub const TASK_LINES: &[&str] = &[
    "initial_region = [0.0, 0.0, 1e-9, 1e-9]",
    "initial_region = [0.0, 0.0, 1000000.0, 1000000.0]",
    "initial_region = [1.0, 1.0, 0.0, 0.0]",
    "initial_region = [nan, 0, 1, 1]",
    "estimator = { kind = \"grid\", spacing = 1e-9 }",
    "estimator = { kind = \"grid\", spacing = { short_side = 1e-12 } }",
    "estimator = { kind = \"particles\", count = 4000000000 }",
    "estimator = { kind = \"particles\", count = 1 }",
    "policy = { kind = \"raster\", pitch = 1e-12 }",
    "policy = { kind = \"open-loop\", standoff = 1e-300, depth = 1e300 }",
    "policy = { kind = \"info\", standoff = 0.1, depth = 0.4, offsets = [0.5, -0.5, 0.0, 0.0, 0.0], angles_deg = [80, -80], modes = 100000 }",
    "policy = { kind = \"info\", standoff = 0.1, depth = 0.4, max_hypotheses = 0, resolution = 1e-12, noise = 1e-12 }",
    "stop = { max_sweeps = 18446744073709551615 }",
    "stop = { max_linear = 1e-300, sigmas = 1e300, min_contacts = 1000000000 }",
    "motion = { kind = \"guarded\", speed = 1e-300 }",
    "trigger = \"converged\"",
    "dofs = []",
    "target_dofs = [\"yaw\"]",
    "[[subtasks]]",
    "tip_radius = 1e300",
    "sigma_p = 1e-300",
    "sigma_n_deg = 1e300",
];

fn pick<'a, T>(rng: &mut FuzzRng, xs: &'a [T]) -> &'a T {
    &xs[rng.random_range(0..xs.len())]
}

/// One random generic byte mutation of `data` (`others`: the corpus, for splices).
pub fn mutate_bytes(rng: &mut FuzzRng, data: &mut Vec<u8>, others: &[Vec<u8>]) {
    if data.is_empty() {
        data.extend((0..rng.random_range(1..16)).map(|_| rng.random::<u8>()));
        return;
    }
    let len = data.len();
    match rng.random_range(0..11) {
        // Flip a bit.
        0 => {
            let i = rng.random_range(0..len);
            data[i] ^= 1 << rng.random_range(0..8);
        }
        // Set a random byte.
        1 => {
            let i = rng.random_range(0..len);
            data[i] = rng.random();
        }
        // Insert random bytes.
        2 => {
            let i = rng.random_range(0..=len);
            let n = rng.random_range(1..9);
            let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
            data.splice(i..i, bytes);
        }
        // Delete a range.
        3 => {
            let i = rng.random_range(0..len);
            let n = rng.random_range(1..=(len - i).min(64));
            data.drain(i..i + n);
        }
        // Duplicate a range in place.
        4 => {
            let i = rng.random_range(0..len);
            let n = rng.random_range(1..=(len - i).min(256));
            let copy = data[i..i + n].to_vec();
            let at = rng.random_range(0..=data.len());
            data.splice(at..at, copy);
        }
        // Splice: our head, another entry's tail.
        5 => {
            let other = pick(rng, others);
            if !other.is_empty() {
                let a = rng.random_range(0..=len);
                let b = rng.random_range(0..other.len());
                data.truncate(a);
                data.extend_from_slice(&other[b..]);
            }
        }
        // An integer at a type boundary over 1, 2, 4 or 8 bytes.
        6 => {
            let v = *pick(rng, INTERESTING_U64);
            let w = *pick(rng, &[1usize, 2, 4, 8]);
            if len >= w {
                let i = rng.random_range(0..=len - w);
                data[i..i + w].copy_from_slice(&v.to_le_bytes()[..w]);
            }
        }
        // A float that breaks arithmetic, as f64 or f32.
        7 => {
            let v = *pick(rng, INTERESTING_F64);
            let bytes: Vec<u8> = if rng.random() {
                v.to_le_bytes().to_vec()
            } else {
                (v as f32).to_le_bytes().to_vec()
            };
            if len >= bytes.len() {
                let i = rng.random_range(0..=len - bytes.len());
                data[i..i + bytes.len()].copy_from_slice(&bytes);
            }
        }
        // Truncate.
        8 => {
            let n = rng.random_range(0..len);
            data.truncate(n);
        }
        // Add or subtract a small amount to a byte.
        9 => {
            let i = rng.random_range(0..len);
            data[i] =
                data[i].wrapping_add(rng.random_range(1..=16u8).wrapping_mul(if rng.random() {
                    1
                } else {
                    255
                }));
        }
        // Copy a range over another.
        _ => {
            let i = rng.random_range(0..len);
            let n = rng.random_range(1..=(len - i).min(32));
            let j = rng.random_range(0..=len - n);
            let copy = data[i..i + n].to_vec();
            data[j..j + n].copy_from_slice(&copy);
        }
    }
}

/// Byte ranges of the numeric literals in `text` (a digit run with sign, point, exponent).
fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < text.len() {
        let c = text[i];
        let starts = c.is_ascii_digit()
            || ((c == b'-' || c == b'+' || c == b'.')
                && text.get(i + 1).is_some_and(|d| d.is_ascii_digit()));
        let word_before = i > 0 && (text[i - 1].is_ascii_alphanumeric() || text[i - 1] == b'_');
        if starts && !word_before {
            let mut j = i + 1;
            while j < text.len()
                && (text[j].is_ascii_digit()
                    || matches!(text[j], b'.' | b'e' | b'E' | b'_')
                    || ((text[j] == b'-' || text[j] == b'+') && matches!(text[j - 1], b'e' | b'E')))
            {
                j += 1;
            }
            out.push((i, j));
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

fn line_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &c) in text.iter().enumerate() {
        if c == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < text.len() {
        out.push((start, text.len()));
    }
    out
}

/// Byte ranges of `"..."` string contents.
fn string_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut open = None;
    for (i, &c) in text.iter().enumerate() {
        if c == b'"' {
            match open.take() {
                None => open = Some(i + 1),
                Some(s) => out.push((s, i)),
            }
        } else if c == b'\n' {
            open = None;
        }
    }
    out
}

/// One structure-aware mutation of TOML or JSON text: a number replaced by NaN, inf, a huge,
/// negative or zero value; a table or line duplicated, deleted or swapped; a string replaced
/// by another task word; a hostile line inserted. Falls back to a byte mutation.
pub fn mutate_text(rng: &mut FuzzRng, data: &mut Vec<u8>, others: &[Vec<u8>]) {
    match rng.random_range(0..9) {
        0..=2 => {
            let spans = number_spans(data);
            if spans.is_empty() {
                return mutate_bytes(rng, data, others);
            }
            let (a, b) = *pick(rng, &spans);
            let with = pick(rng, TEXT_NUMBERS).as_bytes().to_vec();
            data.splice(a..b, with);
        }
        3 => {
            // Duplicate a [[subtasks]] table (or any line-delimited block from a header on).
            let text = data.clone();
            let headers: Vec<usize> = line_spans(&text)
                .into_iter()
                .filter(|(a, _)| text[*a..].starts_with(b"["))
                .map(|(a, _)| a)
                .collect();
            if headers.is_empty() {
                return mutate_bytes(rng, data, others);
            }
            let i = rng.random_range(0..headers.len());
            let a = headers[i];
            let b = headers.get(i + 1).copied().unwrap_or(text.len());
            let mut block = text[a..b].to_vec();
            if !block.ends_with(b"\n") {
                block.push(b'\n');
            }
            data.extend_from_slice(b"\n");
            data.extend_from_slice(&block);
        }
        4 => {
            let lines = line_spans(data);
            if lines.is_empty() {
                return mutate_bytes(rng, data, others);
            }
            let (a, b) = *pick(rng, &lines);
            match rng.random_range(0..3) {
                0 => {
                    data.drain(a..b);
                }
                1 => {
                    let copy = data[a..b].to_vec();
                    data.splice(a..a, copy);
                }
                _ => {
                    let (c, d) = *pick(rng, &lines);
                    if (c, d) != (a, b) {
                        let (first, second) = if a < c {
                            ((a, b), (c, d))
                        } else {
                            ((c, d), (a, b))
                        };
                        let l1 = data[first.0..first.1].to_vec();
                        let l2 = data[second.0..second.1].to_vec();
                        data.splice(second.0..second.1, l1);
                        data.splice(first.0..first.1, l2);
                    }
                }
            }
        }
        5 => {
            let spans = string_spans(data);
            if spans.is_empty() {
                return mutate_bytes(rng, data, others);
            }
            let (a, b) = *pick(rng, &spans);
            let with = pick(rng, TASK_WORDS).as_bytes().to_vec();
            data.splice(a..b, with);
        }
        6 => {
            let lines = line_spans(data);
            let at = if lines.is_empty() {
                0
            } else {
                pick(rng, &lines).0
            };
            let mut line = pick(rng, TASK_LINES).as_bytes().to_vec();
            line.push(b'\n');
            data.splice(at..at, line);
        }
        7 => {
            // Negate or scale a number by a power of ten.
            let spans = number_spans(data);
            if spans.is_empty() {
                return mutate_bytes(rng, data, others);
            }
            let (a, b) = *pick(rng, &spans);
            let s = String::from_utf8_lossy(&data[a..b]).to_string();
            let with = if rng.random() {
                format!("-{}", s.trim_start_matches(['-', '+']))
            } else {
                format!("{s}e{}", rng.random_range(-40..40))
            };
            data.splice(a..b, with.into_bytes());
        }
        _ => mutate_bytes(rng, data, others),
    }
}

/// One message of an MCAP file, owned.
#[derive(Clone, Debug)]
pub struct McapMsg {
    /// Topic.
    pub topic: String,
    /// Schema (name, encoding, data), if any.
    pub schema: Option<(String, String, Vec<u8>)>,
    /// Message encoding.
    pub encoding: String,
    /// Log time, nanoseconds.
    pub log_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// The messages of a valid MCAP file (the seeds), or `None` if it does not read.
pub fn parse_mcap(buf: &[u8]) -> Option<Vec<McapMsg>> {
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(buf).ok()? {
        let m = m.ok()?;
        out.push(McapMsg {
            topic: m.channel.topic.clone(),
            schema: m
                .channel
                .schema
                .as_ref()
                .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec())),
            encoding: m.channel.message_encoding.clone(),
            log_time: m.log_time,
            data: m.data.to_vec(),
        });
    }
    Some(out)
}

/// Writes `msgs` as an MCAP file with random writer options (compression, chunking, CRCs).
pub fn write_mcap(rng: &mut FuzzRng, msgs: &[McapMsg]) -> Vec<u8> {
    let compression = match rng.random_range(0..4) {
        0 => Some(mcap::Compression::Zstd),
        1 => Some(mcap::Compression::Lz4),
        _ => None,
    };
    let crcs = rng.random_bool(0.3);
    let opts = mcap::WriteOptions::new()
        .compression(compression)
        .use_chunks(rng.random_bool(0.8))
        .chunk_size(Some(*pick(rng, &[256u64, 4096, 1 << 20])))
        .calculate_chunk_crcs(crcs)
        .calculate_data_section_crc(crcs)
        .calculate_summary_section_crc(crcs)
        .emit_summary_records(rng.random())
        .emit_message_indexes(rng.random());
    let mut cursor = std::io::Cursor::new(Vec::new());
    let mut channels: BTreeMap<(String, String, Option<String>), Arc<mcap::Channel<'static>>> =
        BTreeMap::new();
    let written = (|| -> mcap::McapResult<()> {
        let mut w = mcap::Writer::with_options(&mut cursor, opts)?;
        for (seq, m) in msgs.iter().enumerate() {
            let key = (
                m.topic.clone(),
                m.encoding.clone(),
                m.schema.as_ref().map(|s| s.0.clone()),
            );
            let next_id = channels.len() as u16 + 1;
            let ch = channels
                .entry(key)
                .or_insert_with(|| {
                    Arc::new(mcap::Channel {
                        id: next_id,
                        topic: m.topic.clone(),
                        schema: m.schema.as_ref().map(|(name, enc, data)| {
                            Arc::new(mcap::Schema {
                                id: next_id,
                                name: name.clone(),
                                encoding: enc.clone(),
                                data: Cow::Owned(data.clone()),
                            })
                        }),
                        message_encoding: m.encoding.clone(),
                        metadata: BTreeMap::new(),
                    })
                })
                .clone();
            w.write(&mcap::Message {
                channel: ch,
                sequence: seq as u32,
                log_time: m.log_time,
                publish_time: m.log_time,
                data: Cow::Borrowed(&m.data),
            })?;
        }
        w.finish()?;
        Ok(())
    })();
    match written {
        Ok(()) => cursor.into_inner(),
        Err(_) => Vec::new(),
    }
}

/// Sets a top-level record's length, or a chunk's declared uncompressed or compressed size,
/// to a boundary value.
fn mutate_mcap_header(rng: &mut FuzzRng, data: &mut [u8]) -> bool {
    let mut records = Vec::new();
    let mut pos = 8;
    while pos + 9 <= data.len() {
        let len = u64::from_le_bytes(data[pos + 1..pos + 9].try_into().unwrap_or([0; 8]));
        records.push((pos, data[pos]));
        let Some(next) = (pos as u64 + 9).checked_add(len) else {
            break;
        };
        if next > data.len() as u64 {
            break;
        }
        pos = next as usize;
    }
    if records.is_empty() {
        return false;
    }
    let (at, opcode) = *pick(rng, &records);
    let v = *pick(rng, INTERESTING_U64);
    let field = if opcode == 0x06 && rng.random() {
        // A chunk's uncompressed size (body offset 16) or, after the compression string,
        // its compressed size.
        if rng.random() {
            at + 9 + 16
        } else {
            let clen = data
                .get(at + 9 + 28..at + 9 + 32)
                .map(|b| u32::from_le_bytes(b.try_into().unwrap_or([0; 4])) as usize)
                .unwrap_or(0);
            at + 9 + 32 + clen
        }
    } else {
        at + 1
    };
    match data.get_mut(field..field + 8) {
        Some(slot) => {
            slot.copy_from_slice(&v.to_le_bytes());
            true
        }
        None => false,
    }
}

/// One MCAP mutation: a message-level change to one of the parsed seeds `seeds`, re-encoded
/// with random writer options; a header field set to a boundary value; or a byte mutation.
pub fn mutate_mcap(
    rng: &mut FuzzRng,
    data: &mut Vec<u8>,
    others: &[Vec<u8>],
    seeds: &[Vec<McapMsg>],
) {
    match rng.random_range(0..10) {
        0..=3 if !seeds.is_empty() => {
            let mut msgs = pick(rng, seeds).clone();
            for _ in 0..rng.random_range(1..4) {
                if msgs.is_empty() {
                    break;
                }
                let i = rng.random_range(0..msgs.len());
                match rng.random_range(0..7) {
                    0..=2 => {
                        let mut payload = std::mem::take(&mut msgs[i].data);
                        if msgs[i].encoding == "json" {
                            mutate_text(rng, &mut payload, others);
                        } else {
                            mutate_bytes(rng, &mut payload, others);
                        }
                        msgs[i].data = payload;
                    }
                    3 => {
                        msgs.remove(i);
                    }
                    4 => {
                        let m = msgs[i].clone();
                        let at = rng.random_range(0..=msgs.len());
                        msgs.insert(at, m);
                    }
                    5 => {
                        // Move a message onto another topic (schema and encoding kept).
                        let j = rng.random_range(0..msgs.len());
                        msgs[i].topic = msgs[j].topic.clone();
                    }
                    _ => {
                        let j = rng.random_range(0..msgs.len());
                        msgs.swap(i, j);
                    }
                }
            }
            *data = write_mcap(rng, &msgs);
        }
        4 | 5 => {
            if !mutate_mcap_header(rng, data) {
                mutate_bytes(rng, data, others);
            }
        }
        _ => mutate_bytes(rng, data, others),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn numbers_are_found_in_toml_text() {
        let t = b"a = 1.5e-3\nb = [-2, +3]\nc = \"x1\"\nd = .5";
        let s: Vec<&[u8]> = number_spans(t).iter().map(|&(a, b)| &t[a..b]).collect();
        assert_eq!(s, vec![&b"1.5e-3"[..], b"-2", b"+3", b".5"]);
    }

    #[test]
    fn text_mutations_change_the_text() {
        let mut rng = FuzzRng::seed_from_u64(1);
        let base = b"name = \"t\"\ncount = 10\n[[subtasks]]\nx = 1\n".to_vec();
        let changed = (0..100)
            .filter(|_| {
                let mut d = base.clone();
                mutate_text(&mut rng, &mut d, std::slice::from_ref(&base));
                d != base
            })
            .count();
        assert!(changed > 80, "{changed}");
    }
}
