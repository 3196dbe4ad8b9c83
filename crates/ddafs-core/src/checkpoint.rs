//! Checkpoints: a value's state as bytes, and back.
//!
//! Every checkpoint has the same envelope (little-endian):
//!
//! ```text
//! offset  size  field
//! 0       8     magic  b"DDAFS-CK"
//! 8       2     format version (FORMAT_VERSION)
//! 10      1     kind (Kind)
//! 11      4     payload length n
//! 15      n     payload: the state, CBOR (RFC 8949) through serde
//! 15+n    8     FNV-1a 64 of bytes 0 .. 15+n
//! ```
//!
//! CBOR is self-describing, so the serde attributes of the task types (`default`,
//! `skip_serializing_if`) round-trip, and it stores every `f64` exactly (NaN and ±∞
//! included). Restoring checks the magic, the version, the kind, the length and the
//! checksum before it decodes, then validates the state as a constructor would: arbitrary
//! bytes give a [`DdafsError::CorruptCheckpoint`] or [`DdafsError::CheckpointVersion`],
//! never a panic. No I/O: bytes in, bytes out.

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{DdafsError, Result};

/// The first 8 bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"DDAFS-CK";

/// The envelope and payload format this build writes and reads.
pub const FORMAT_VERSION: u16 = 1;

/// Bytes before the payload: magic, version, kind, length.
pub const HEADER_LEN: usize = 15;

/// Bytes after the payload: the checksum.
pub const TRAILER_LEN: usize = 8;

/// Largest payload accepted (256 MiB), so that a corrupt length cannot drive allocation.
pub const MAX_PAYLOAD: usize = 256 << 20;

/// What a checkpoint holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// A [`Localizer`](crate::Localizer) (`Localizer::checkpoint`).
    Localizer = 1,
    /// A [`GridBelief`](crate::GridBelief).
    GridBelief = 2,
    /// A [`ParticleBelief`](crate::ParticleBelief).
    ParticleBelief = 3,
    /// Any other serde value (the Python bindings' pickles of plain values).
    Value = 4,
    /// A 6-DOF [`Localizer3`](crate::Localizer3) (`Localizer3::checkpoint`).
    Localizer3 = 5,
}

impl Kind {
    /// What the kind is called in error messages.
    pub fn what(self) -> &'static str {
        match self {
            Kind::Localizer => "a Localizer checkpoint",
            Kind::GridBelief => "a GridBelief checkpoint",
            Kind::ParticleBelief => "a ParticleBelief checkpoint",
            Kind::Value => "a ddafs value",
            Kind::Localizer3 => "a 6-DOF Localizer checkpoint",
        }
    }

    fn from_u8(b: u8) -> Option<Self> {
        Some(match b {
            1 => Kind::Localizer,
            2 => Kind::GridBelief,
            3 => Kind::ParticleBelief,
            4 => Kind::Value,
            5 => Kind::Localizer3,
            _ => return None,
        })
    }
}

/// The kind a checkpoint's header announces, without checking the rest of it (its
/// version, length or checksum): `None` for bytes that do not start with [`MAGIC`] or name
/// no known kind. For callers that take more than one kind (a planar or a 6-DOF
/// Localizer's bytes); [`open`] still checks everything.
pub fn kind_of(bytes: &[u8]) -> Option<Kind> {
    if bytes.len() < HEADER_LEN || bytes[..MAGIC.len()] != MAGIC {
        return None;
    }
    Kind::from_u8(bytes[10])
}

/// FNV-1a, 64 bits: the envelope's checksum (it detects corruption, not tampering).
pub fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A [`DdafsError::CorruptCheckpoint`] for `kind`.
pub fn corrupt(kind: Kind, reason: impl Into<String>) -> DdafsError {
    DdafsError::CorruptCheckpoint {
        what: kind.what(),
        reason: reason.into(),
    }
}

/// Wraps a payload in the envelope.
pub fn seal(kind: Kind, payload: &[u8]) -> Result<Vec<u8>> {
    if payload.len() > MAX_PAYLOAD {
        return Err(DdafsError::LimitExceeded {
            name: "checkpoint payload (bytes)".into(),
            value: payload.len() as f64,
            limit: "MAX_PAYLOAD",
            max: MAX_PAYLOAD,
        });
    }
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len() + TRAILER_LEN);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.push(kind as u8);
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
    let h = checksum(&out);
    out.extend_from_slice(&h.to_le_bytes());
    Ok(out)
}

/// The payload of a checkpoint of `kind`, after checking its envelope.
pub fn open(kind: Kind, bytes: &[u8]) -> Result<&[u8]> {
    let what = kind.what();
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
        return Err(corrupt(
            kind,
            "not a ddafs checkpoint (the first 8 bytes are not \"DDAFS-CK\")",
        ));
    }
    if bytes.len() < HEADER_LEN + TRAILER_LEN {
        return Err(corrupt(
            kind,
            format!(
                "truncated: {} bytes, shorter than the {}-byte envelope",
                bytes.len(),
                HEADER_LEN + TRAILER_LEN
            ),
        ));
    }
    let version = u16::from_le_bytes([bytes[8], bytes[9]]);
    if version != FORMAT_VERSION {
        return Err(DdafsError::CheckpointVersion {
            what,
            found: version,
            supported: FORMAT_VERSION,
        });
    }
    let found = bytes[10];
    match Kind::from_u8(found) {
        Some(k) if k == kind => {}
        Some(k) => return Err(corrupt(kind, format!("it holds {}, not {what}", k.what()))),
        None => return Err(corrupt(kind, format!("unknown kind {found}"))),
    }
    let n = u32::from_le_bytes([bytes[11], bytes[12], bytes[13], bytes[14]]) as usize;
    let expected = HEADER_LEN + n + TRAILER_LEN;
    if bytes.len() != expected {
        return Err(corrupt(
            kind,
            format!(
                "{} bytes where the header announces {expected} ({})",
                bytes.len(),
                if bytes.len() < expected {
                    "truncated"
                } else {
                    "trailing bytes"
                }
            ),
        ));
    }
    let body = &bytes[..HEADER_LEN + n];
    let mut stored = [0u8; 8];
    stored.copy_from_slice(&bytes[HEADER_LEN + n..]);
    if checksum(body) != u64::from_le_bytes(stored) {
        return Err(corrupt(kind, "checksum mismatch (the bytes are corrupt)"));
    }
    Ok(&bytes[HEADER_LEN..HEADER_LEN + n])
}

/// `value` as a sealed checkpoint of `kind` (CBOR payload).
pub fn encode<T: Serialize + ?Sized>(kind: Kind, value: &T) -> Result<Vec<u8>> {
    let mut payload = Vec::new();
    ciborium::ser::into_writer(value, &mut payload)
        .map_err(|e| corrupt(kind, format!("cannot encode: {e}")))?;
    seal(kind, &payload)
}

/// The value in a sealed checkpoint of `kind`; it is not validated beyond its serde form.
pub fn decode<T: DeserializeOwned>(kind: Kind, bytes: &[u8]) -> Result<T> {
    let payload = open(kind, bytes)?;
    ciborium::de::from_reader(payload).map_err(|e| corrupt(kind, format!("bad payload: {e}")))
}

/// Checks a sweep read from a checkpoint as [`Sweep::new`](crate::Sweep::new) would.
pub fn check_sweep(s: &crate::Sweep) -> Result<()> {
    crate::Sweep::new(s.start(), s.end(), s.radius()).map(|_| ())
}

/// Checks a contact read from a checkpoint: a finite point, and a finite unit normal (as
/// [`Contact::new`](crate::Contact::new) stores it; it is kept as read, not normalised
/// again, so that a restored value is bit-identical).
pub fn check_contact(c: &crate::Contact) -> Result<()> {
    let p = c.point();
    crate::error::check_finite("contact.point.x", p.x)?;
    crate::error::check_finite("contact.point.y", p.y)?;
    if let Some(n) = c.normal() {
        crate::error::check_finite("contact.normal.x", n.x)?;
        crate::error::check_finite("contact.normal.y", n.y)?;
        if (n.norm() - 1.0).abs() > 1e-9 {
            return Err(DdafsError::InvalidArgument {
                name: "contact.normal",
                reason: format!(
                    "a stored normal must be a unit vector, got |n| = {}",
                    n.norm()
                ),
            });
        }
    }
    Ok(())
}

/// Checks an observation read from a checkpoint: its sweep and contact, and no contact on
/// a blocked sweep.
pub fn check_observation(o: &crate::Observation) -> Result<()> {
    check_sweep(&o.travelled)?;
    if let Some(c) = &o.contact {
        check_contact(c)?;
        if o.blocked {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "a blocked sweep carries no contact".into(),
            });
        }
    }
    Ok(())
}

/// Checks a 3-D contact read from a checkpoint: a finite point, and a finite unit normal
/// (kept as read, as [`check_contact`] does).
pub fn check_contact3(c: &crate::models::Contact3) -> Result<()> {
    let p = c.point();
    crate::error::check_finite("contact.point.x", p.x)?;
    crate::error::check_finite("contact.point.y", p.y)?;
    crate::error::check_finite("contact.point.z", p.z)?;
    if let Some(n) = c.normal() {
        crate::error::check_finite("contact.normal.x", n.x)?;
        crate::error::check_finite("contact.normal.y", n.y)?;
        crate::error::check_finite("contact.normal.z", n.z)?;
        if (n.norm() - 1.0).abs() > 1e-9 {
            return Err(DdafsError::InvalidArgument {
                name: "contact.normal",
                reason: format!(
                    "a stored normal must be a unit vector, got |n| = {}",
                    n.norm()
                ),
            });
        }
    }
    Ok(())
}

/// Checks a 3-D observation read from a checkpoint: its sweep (as
/// [`Sweep3::new`](crate::geometry::Sweep3::new) would), its contact, and no contact on a
/// blocked sweep.
pub fn check_observation3(o: &crate::task::Observation3) -> Result<()> {
    let s = &o.travelled;
    crate::geometry::Sweep3::new(s.start(), s.end(), s.radius())?;
    if let Some(c) = &o.contact {
        check_contact3(c)?;
        if o.blocked {
            return Err(DdafsError::InvalidArgument {
                name: "observation",
                reason: "a blocked sweep carries no contact".into(),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_envelope_error() {
        let v = vec![1.5_f64, f64::NEG_INFINITY, -0.0];
        let b = encode(Kind::Value, &v).unwrap();
        let back: Vec<f64> = decode(Kind::Value, &b).unwrap();
        assert_eq!(back[0], 1.5);
        assert_eq!(back[1], f64::NEG_INFINITY);
        assert!(back[2] == 0.0 && back[2].is_sign_negative());

        let e = decode::<Vec<f64>>(Kind::Value, b"hello").unwrap_err();
        assert!(e.to_string().contains("not a ddafs checkpoint"), "{e}");
        let e = decode::<Vec<f64>>(Kind::Value, &b[..b.len() - 1]).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        let mut bad = b.clone();
        bad[HEADER_LEN] ^= 0x40;
        let e = decode::<Vec<f64>>(Kind::Value, &bad).unwrap_err();
        assert!(e.to_string().contains("checksum"), "{e}");
        let mut old = b.clone();
        old[8] = 7;
        let e = decode::<Vec<f64>>(Kind::Value, &old).unwrap_err();
        assert!(
            matches!(
                e,
                DdafsError::CheckpointVersion {
                    found: 7,
                    supported: FORMAT_VERSION,
                    ..
                }
            ),
            "{e}"
        );
        let e = decode::<Vec<f64>>(Kind::GridBelief, &b).unwrap_err();
        assert!(e.to_string().contains("not a GridBelief"), "{e}");
        // A payload with a valid envelope that is not the expected type.
        let s = encode(Kind::Value, "text").unwrap();
        let e = decode::<Vec<f64>>(Kind::Value, &s).unwrap_err();
        assert!(e.to_string().contains("bad payload"), "{e}");
    }
}
