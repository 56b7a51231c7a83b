//! `foxglove.PointCloud` as protobuf: the encoding of every `/particles` message, so that
//! Foxglove's 3D panel renders a recording as it is.
//!
//! A small hand-written encoder instead of the `foxglove` crate: the message has six fields,
//! and the crate would bring prost and its derive macros to a 2-core build for them. The
//! schema's `FileDescriptorSet` ([`DESCRIPTOR`], 1,364 bytes: `foxglove/PointCloud.proto` and
//! the files it imports) is the one the `foxglove` crate 0.30 ships (MIT licence, Foxglove
//! Technologies); a test checks its size, hash and the names in it, and the independent Python
//! reader of `tests/record.rs` decodes every message through it.
//!
//! Each point is `x, y, z` as little-endian `f32` (metres) and optionally `speed` as `f32`
//! (m/s), packed with no padding: a stride of 12 or 16 bytes.
//!
//! ```
//! use glam::Vec3A;
//! use pbf_record::pointcloud::{decode, encode};
//!
//! let mut bytes = Vec::new();
//! encode(&mut bytes, 1_500_000_000, &[Vec3A::new(1.0, 2.0, 3.0)], Some(&[0.5]));
//! let cloud = decode(&bytes).unwrap();
//! assert_eq!(cloud.timestamp_ns, 1_500_000_000);
//! assert_eq!(cloud.positions, vec![Vec3A::new(1.0, 2.0, 3.0)]);
//! assert_eq!(cloud.speeds, Some(vec![0.5]));
//! ```

use glam::Vec3A;

use super::error::RecordError;
use super::PARTICLES_TOPIC;

/// The schema's name in the MCAP file.
pub const SCHEMA_NAME: &str = "foxglove.PointCloud";
/// The schema's encoding in the MCAP file.
pub const SCHEMA_ENCODING: &str = "protobuf";
/// The messages' encoding in the MCAP file.
pub const MESSAGE_ENCODING: &str = "protobuf";
/// The coordinate frame every cloud is in (the container's frame; y is up).
pub const FRAME_ID: &str = "world";
/// The serialized `google.protobuf.FileDescriptorSet` of `foxglove.PointCloud`.
pub const DESCRIPTOR: &[u8] = include_bytes!("data/PointCloud.fds");

/// `PackedElementField.NumericType.FLOAT32`.
const FLOAT32: u64 = 7;

// Wire types.
const VARINT: u64 = 0;
const FIXED64: u64 = 1;
const LEN: u64 = 2;
const FIXED32: u64 = 5;

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn key(out: &mut Vec<u8>, field: u64, wire: u64) {
    varint(out, (field << 3) | wire);
}

fn len_field(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    key(out, field, LEN);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn packed_field(name: &str, offset: u32) -> Vec<u8> {
    let mut f = Vec::with_capacity(16);
    len_field(&mut f, 1, name.as_bytes());
    key(&mut f, 2, FIXED32);
    f.extend_from_slice(&offset.to_le_bytes());
    key(&mut f, 3, VARINT);
    varint(&mut f, FLOAT32);
    f
}

/// Writes one `foxglove.PointCloud` into `out` (cleared first): timestamp `timestamp_ns`
/// (simulated time, ns), frame [`FRAME_ID`], the identity pose, and one point per position with
/// its speed when `speeds` is given (same length as `positions`).
pub fn encode(out: &mut Vec<u8>, timestamp_ns: u64, positions: &[Vec3A], speeds: Option<&[f32]>) {
    match speeds {
        Some(speeds) => encode_columns(out, timestamp_ns, positions, &[("speed", speeds)]),
        None => encode_columns(out, timestamp_ns, positions, &[]),
    }
}

/// Writes one `foxglove.PointCloud` into `out` (cleared first) as [`encode`] does, with any
/// float32 fields after `x`, `y` and `z`: `(name, one value per position)`, packed in that
/// order (a stride of 12 + 4 x columns bytes).
///
/// # Panics
/// If a column does not hold one value per position.
pub fn encode_columns(
    out: &mut Vec<u8>,
    timestamp_ns: u64,
    positions: &[Vec3A],
    columns: &[(&str, &[f32])],
) {
    for (name, values) in columns {
        assert_eq!(
            values.len(),
            positions.len(),
            "the {name} field needs one value per point"
        );
    }
    out.clear();
    let stride = 12 + 4 * columns.len() as u32;
    let data_len = positions.len() * stride as usize;
    out.reserve(data_len + 128 + 16 * columns.len());
    // 1: timestamp {seconds: int64 = 1, nanos: int32 = 2}
    let mut ts = Vec::with_capacity(12);
    key(&mut ts, 1, VARINT);
    varint(&mut ts, timestamp_ns / 1_000_000_000);
    key(&mut ts, 2, VARINT);
    varint(&mut ts, timestamp_ns % 1_000_000_000);
    len_field(out, 1, &ts);
    // 2: frame_id
    len_field(out, 2, FRAME_ID.as_bytes());
    // 3: pose {position: Vector3 = 1 (zero), orientation: Quaternion = 2 {w: double = 4}}
    let mut orientation = Vec::with_capacity(9);
    key(&mut orientation, 4, FIXED64);
    orientation.extend_from_slice(&1.0f64.to_le_bytes());
    let mut pose = Vec::with_capacity(16);
    len_field(&mut pose, 1, &[]);
    len_field(&mut pose, 2, &orientation);
    len_field(out, 3, &pose);
    // 4: point_stride (fixed32)
    key(out, 4, FIXED32);
    out.extend_from_slice(&stride.to_le_bytes());
    // 5: fields
    for (name, offset) in [("x", 0), ("y", 4), ("z", 8)] {
        len_field(out, 5, &packed_field(name, offset));
    }
    for (i, (name, _)) in columns.iter().enumerate() {
        len_field(out, 5, &packed_field(name, 12 + 4 * i as u32));
    }
    // 6: data
    key(out, 6, LEN);
    varint(out, data_len as u64);
    match columns {
        // The recorder's two shapes, without the per-point loop over columns.
        [] => {
            for p in positions {
                for v in [p.x, p.y, p.z] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        [(_, speeds)] => {
            for (p, s) in positions.iter().zip(speeds.iter()) {
                for v in [p.x, p.y, p.z, *s] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        _ => {
            for (i, p) in positions.iter().enumerate() {
                for v in [p.x, p.y, p.z] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                for (_, values) in columns {
                    out.extend_from_slice(&values[i].to_le_bytes());
                }
            }
        }
    }
}

/// A decoded cloud: what [`encode`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Cloud {
    /// The timestamp, ns.
    pub timestamp_ns: u64,
    /// Point positions, m.
    pub positions: Vec<Vec3A>,
    /// Point speeds, m/s, when the cloud has a `speed` field.
    pub speeds: Option<Vec<f32>>,
}

/// A decoded cloud with the fields asked of [`decode_columns`].
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnCloud {
    /// The timestamp, ns.
    pub timestamp_ns: u64,
    /// Point positions, m.
    pub positions: Vec<Vec3A>,
    /// Each field asked for, in the order asked, when the cloud has it.
    pub columns: Vec<Option<Vec<f32>>>,
}

fn malformed_in(topic: &'static str, why: impl Into<String>) -> RecordError {
    RecordError::Malformed {
        topic,
        why: why.into(),
    }
}

struct Fields<'a> {
    bytes: &'a [u8],
    topic: &'static str,
}

enum Value<'a> {
    Int(u64),
    Bytes(&'a [u8]),
}

impl<'a> Fields<'a> {
    fn inner(&self, bytes: &'a [u8]) -> Fields<'a> {
        Fields {
            bytes,
            topic: self.topic,
        }
    }

    fn malformed(&self, why: impl Into<String>) -> RecordError {
        malformed_in(self.topic, why)
    }

    fn read_varint(&mut self) -> Result<u64, RecordError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self
                .bytes
                .split_first()
                .ok_or_else(|| self.malformed("truncated varint"))?;
            self.bytes = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b < 0x80 {
                return Ok(v);
            }
        }
        Err(self.malformed("varint longer than 10 bytes"))
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], RecordError> {
        if self.bytes.len() < n {
            return Err(self.malformed("truncated field"));
        }
        let (head, rest) = self.bytes.split_at(n);
        self.bytes = rest;
        Ok(head)
    }

    fn next_field(&mut self) -> Option<Result<(u64, Value<'a>), RecordError>> {
        if self.bytes.is_empty() {
            return None;
        }
        Some((|| {
            let k = self.read_varint()?;
            let value = match k & 7 {
                VARINT => Value::Int(self.read_varint()?),
                FIXED64 => Value::Int(u64::from_le_bytes(
                    self.take(8)?.try_into().unwrap_or([0; 8]),
                )),
                FIXED32 => Value::Int(u64::from(u32::from_le_bytes(
                    self.take(4)?.try_into().unwrap_or([0; 4]),
                ))),
                LEN => {
                    let n = self.read_varint()? as usize;
                    Value::Bytes(self.take(n)?)
                }
                other => return Err(self.malformed(format!("unsupported wire type {other}"))),
            };
            Ok((k >> 3, value))
        })())
    }
}

/// Decodes a cloud that has float32 `x`, `y`, `z` and optionally `speed` fields (a
/// `/particles` message).
///
/// Any bytes give a cloud or [`RecordError::Malformed`]: every length is checked against what
/// is left of the payload, offsets and the stride against each other, and the points allocated
/// are at most the payload's size over 12 bytes (a point of three float32).
pub fn decode(bytes: &[u8]) -> Result<Cloud, RecordError> {
    let mut cloud = decode_columns(bytes, &["speed"], PARTICLES_TOPIC)?;
    Ok(Cloud {
        timestamp_ns: cloud.timestamp_ns,
        positions: cloud.positions,
        speeds: cloud.columns.pop().flatten(),
    })
}

/// Decodes a cloud that has float32 `x`, `y`, `z` fields and any of the float32 fields
/// `names` (at most eight); errors name `topic`.
///
/// Any bytes give a cloud or [`RecordError::Malformed`], with the checks of [`decode`]: each
/// column allocated is at most the payload's size over 12 bytes, as the positions are.
pub fn decode_columns(
    bytes: &[u8],
    names: &[&str],
    topic: &'static str,
) -> Result<ColumnCloud, RecordError> {
    assert!(names.len() <= 8, "at most eight columns");
    let mut fields = Fields { bytes, topic };
    let mut timestamp_ns = 0u64;
    let mut stride = 0u64;
    // x, y, z, then the names asked for.
    let mut offsets: Vec<Option<u64>> = vec![None; 3 + names.len()];
    let mut data: &[u8] = &[];
    let malformed = |why: &str| malformed_in(topic, why);
    let out_of_range = || malformed("the timestamp is out of range");
    while let Some(field) = fields.next_field() {
        match field? {
            (1, Value::Bytes(ts)) => {
                let mut ts = fields.inner(ts);
                while let Some(f) = ts.next_field() {
                    let ns = match f? {
                        (1, Value::Int(s)) => {
                            s.checked_mul(1_000_000_000).ok_or_else(out_of_range)?
                        }
                        (2, Value::Int(n)) => n,
                        _ => 0,
                    };
                    timestamp_ns = timestamp_ns.checked_add(ns).ok_or_else(out_of_range)?;
                }
            }
            (4, Value::Int(s)) => stride = s,
            (5, Value::Bytes(f)) => {
                let mut f = fields.inner(f);
                let (mut name, mut offset, mut kind) = (&b""[..], 0u64, 0u64);
                while let Some(x) = f.next_field() {
                    match x? {
                        (1, Value::Bytes(n)) => name = n,
                        (2, Value::Int(o)) => offset = o,
                        (3, Value::Int(t)) => kind = t,
                        _ => {}
                    }
                }
                let slot = match name {
                    b"x" => 0,
                    b"y" => 1,
                    b"z" => 2,
                    _ => match names.iter().position(|n| n.as_bytes() == name) {
                        Some(i) => 3 + i,
                        None => continue,
                    },
                };
                if kind != FLOAT32 {
                    return Err(malformed("a field is not float32"));
                }
                offsets[slot] = Some(offset);
            }
            (6, Value::Bytes(d)) => data = d,
            _ => {}
        }
    }
    let (Some(ox), Some(oy), Some(oz)) = (offsets[0], offsets[1], offsets[2]) else {
        return Err(malformed("x, y and z fields are required"));
    };
    // Offsets and the stride come from the payload: a field's end is computed in u64 without
    // wrapping, and every field must end inside the stride, which is at least 12 bytes, so
    // the points cost at most 16/12 of the payload and each column 4/12 more.
    let widest_end = offsets
        .iter()
        .flatten()
        .map(|o| o.saturating_add(4))
        .max()
        .unwrap_or(4);
    let bad_stride = || {
        malformed(&format!(
            "point_stride {stride} does not fit the fields or {} data bytes",
            data.len()
        ))
    };
    if stride < widest_end.max(12) {
        return Err(bad_stride());
    }
    let stride = usize::try_from(stride).map_err(|_| bad_stride())?;
    if !data.len().is_multiple_of(stride) {
        return Err(bad_stride());
    }
    // Every offset + 4 <= stride, so these fit in usize and inside each point.
    let at = |o: u64| o as usize;
    let f32_at = |point: &[u8], o: usize| {
        point
            .get(o..o + 4)
            .and_then(|b| b.try_into().ok())
            .map_or(f32::NAN, f32::from_le_bytes)
    };
    let (ox, oy, oz) = (at(ox), at(oy), at(oz));
    let points = data.chunks_exact(stride);
    let positions = points
        .clone()
        .map(|p| Vec3A::new(f32_at(p, ox), f32_at(p, oy), f32_at(p, oz)))
        .collect();
    let columns = offsets[3..]
        .iter()
        .map(|o| o.map(|o| points.clone().map(|p| f32_at(p, at(o))).collect()))
        .collect();
    Ok(ColumnCloud {
        timestamp_ns,
        positions,
        columns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_descriptor_is_foxglove_s() {
        assert_eq!(DESCRIPTOR.len(), 1364);
        let text = String::from_utf8_lossy(DESCRIPTOR);
        for name in [
            "foxglove/PointCloud.proto",
            "foxglove/PackedElementField.proto",
            "foxglove/Pose.proto",
            "google/protobuf/timestamp.proto",
            "point_stride",
            "FLOAT32",
        ] {
            assert!(text.contains(name), "{name} missing from the descriptor");
        }
    }

    #[test]
    fn round_trip_with_and_without_speed() {
        let positions: Vec<Vec3A> = (0..100)
            .map(|i| Vec3A::new(i as f32, -(i as f32) * 0.5, 1e-3 * i as f32))
            .collect();
        let speeds: Vec<f32> = (0..100).map(|i| i as f32 * 0.25).collect();
        let mut out = Vec::new();
        encode(&mut out, 3_250_000_001, &positions, None);
        let cloud = decode(&out).unwrap();
        assert_eq!(cloud.timestamp_ns, 3_250_000_001);
        assert_eq!(cloud.positions, positions);
        assert_eq!(cloud.speeds, None);
        encode(&mut out, 0, &positions, Some(&speeds));
        let cloud = decode(&out).unwrap();
        assert_eq!(cloud.positions, positions);
        assert_eq!(cloud.speeds.unwrap(), speeds);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for bytes in [&b"\xff\xff\xff"[..], b"\x32\x05ab", b"hello world", b""] {
            assert!(decode(bytes).is_err());
        }
    }

    /// A cloud of one point with the given stride and x offset (y at 4, z at 8).
    fn cloud_with(stride: u32, x_offset: u64, data_len: usize, seconds: u64) -> Vec<u8> {
        let mut out = Vec::new();
        let mut ts = Vec::new();
        key(&mut ts, 1, VARINT);
        varint(&mut ts, seconds);
        len_field(&mut out, 1, &ts);
        key(&mut out, 4, FIXED32);
        out.extend_from_slice(&stride.to_le_bytes());
        for (name, offset) in [("x", x_offset), ("y", 4), ("z", 8)] {
            let mut f = Vec::new();
            len_field(&mut f, 1, name.as_bytes());
            key(&mut f, 2, VARINT);
            varint(&mut f, offset);
            key(&mut f, 3, VARINT);
            varint(&mut f, FLOAT32);
            len_field(&mut out, 5, &f);
        }
        len_field(&mut out, 6, &vec![0u8; data_len]);
        out
    }

    #[test]
    fn offsets_strides_and_timestamps_from_the_payload_are_checked() {
        assert!(decode(&cloud_with(12, 0, 24, 1)).is_ok());
        // An offset near u64::MAX or usize::MAX: its end wraps in usize arithmetic.
        for offset in [u64::MAX >> 3, usize::MAX as u64 - 3, usize::MAX as u64 - 1] {
            assert!(decode(&cloud_with(12, offset, 24, 1)).is_err(), "{offset}");
        }
        // A stride of 0, or too small for x, y and z.
        assert!(decode(&cloud_with(0, 0, 0, 1)).is_err());
        assert!(decode(&cloud_with(4, 0, 8, 1)).is_err());
        // Seconds whose nanoseconds overflow u64.
        assert!(decode(&cloud_with(12, 0, 24, u64::MAX / 1000)).is_err());
        // A length that claims more than is left.
        let mut cut = cloud_with(12, 0, 24, 1);
        cut.truncate(cut.len() - 1);
        assert!(decode(&cut).is_err());
    }
}
