//! The binary particle frame of the stream (normative spec: `proto/PROTOCOL.md`).
//!
//! A frame is a fixed 64-byte little-endian header followed by the particle positions, as
//! `f32` x 3 or as `u16` x 3 quantized inside the frame's bounding box, and optionally one `u8`
//! per particle of one [`Channel`]: the speed, or the conformation model's stretch. [`encode`] writes a frame in one pass into a buffer of exactly its size;
//! [`decode`] checks every header field and the length and gives the positions back.
//!
//! The encoder's arithmetic is specified in binary32 (`f32`) so that any encoder following
//! PROTOCOL.md writes the same bytes: q16 uses `s = 65535 / (max - min)` per axis and
//! `q = floor((v - min) * s + 0.5)`; a channel `k = 255 / scale` and
//! `q = floor(min(value * k, 255) + 0.5)`.
//!
//! ```
//! use glam::Vec3A;
//! use pbf_proto::frame::{decode, encode, Channel, Encoding};
//!
//! let positions = [Vec3A::new(0.0, 0.0, 0.0), Vec3A::new(1.0, 2.0, 3.0)];
//! let speeds = [0.5, 2.0];
//! let bytes = encode(7, 0.112, &positions, Some((Channel::Speed, &speeds)), Encoding::Q16);
//! assert_eq!(bytes.len(), 64 + 2 * 6 + 2);
//! let frame = decode(&bytes).unwrap();
//! assert_eq!(frame.header.step, 7);
//! assert_eq!(frame.positions[1], [1.0, 2.0, 3.0]); // the box's corners are exact
//! ```

use std::fmt;
use std::str::FromStr;

use glam::Vec3A;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The first four bytes of every frame.
pub const MAGIC: [u8; 4] = *b"PBFF";
/// The frame layout version this module writes and the only one it reads.
pub const FRAME_VERSION: u16 = 1;
/// Frame kind 1: particle positions (the only kind of version 1).
pub const KIND_PARTICLES: u8 = 1;
/// Flag bit 0: a speed channel (one `u8` per particle) follows the positions.
pub const FLAG_SPEED: u8 = 0b0000_0001;
/// Flag bit 1: a stretch channel (one `u8` per particle) follows the positions. At most one of
/// bits 0 and 1 is set: a frame carries one channel.
pub const FLAG_STRETCH: u8 = 0b0000_0010;
/// Length of the fixed header, bytes; the payload starts at this offset.
pub const HEADER_LEN: usize = 64;
/// The largest quantized coordinate: `u16::MAX`, which stands for the box's upper corner.
pub const Q16_STEPS: f32 = 65535.0;
/// The largest quantized channel value: `u8::MAX`, which stands for the frame's channel scale.
pub const CHANNEL_STEPS: f32 = 255.0;

// Header offsets (PROTOCOL.md, "Header").
const OFF_VERSION: usize = 4;
const OFF_KIND: usize = 6;
const OFF_FLAGS: usize = 7;
const OFF_STEP: usize = 8;
const OFF_TIME: usize = 16;
const OFF_COUNT: usize = 24;
const OFF_ENCODING: usize = 28;
const OFF_RESERVED_A: usize = 29;
const OFF_MIN: usize = 32;
const OFF_MAX: usize = 44;
const OFF_CHANNEL_SCALE: usize = 56;
const OFF_RESERVED_B: usize = 60;

/// How positions are written in a frame's payload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// Header code 0: x, y, z as little-endian `f32`, 12 bytes per particle, exact.
    #[default]
    F32,
    /// Header code 1: x, y, z as little-endian `u16` quantized inside the frame's bounding box,
    /// 6 bytes per particle; error at most (max - min) / 65535 per axis.
    Q16,
}

impl Encoding {
    /// Every encoding, in code order.
    pub const ALL: [Encoding; 2] = [Encoding::F32, Encoding::Q16];

    /// The header's `encoding` byte.
    pub const fn code(self) -> u8 {
        match self {
            Encoding::F32 => 0,
            Encoding::Q16 => 1,
        }
    }

    /// The encoding of a header's `encoding` byte; `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Encoding> {
        match code {
            0 => Some(Encoding::F32),
            1 => Some(Encoding::Q16),
            _ => None,
        }
    }

    /// Payload bytes of one particle's position: 12 for f32, 6 for q16.
    pub const fn position_bytes(self) -> usize {
        match self {
            Encoding::F32 => 12,
            Encoding::Q16 => 6,
        }
    }

    /// The name used in JSON and in the stream's `encoding` query: `"f32"` or `"q16"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Encoding::F32 => "f32",
            Encoding::Q16 => "q16",
        }
    }
}

impl fmt::Display for Encoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the optional per-particle channel after the positions holds (PROTOCOL.md 4.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    /// Flag bit 0: each particle's speed |v|, m/s.
    Speed,
    /// Flag bit 1: each particle's stretch tr(c) - 3, dimensionless, where c is its
    /// conformation tensor (0 at rest, and for a fluid without the conformation model).
    Stretch,
}

impl Channel {
    /// Every channel, in flag-bit order.
    pub const ALL: [Channel; 2] = [Channel::Speed, Channel::Stretch];

    /// The header's flag bit for this channel.
    pub const fn flag(self) -> u8 {
        match self {
            Channel::Speed => FLAG_SPEED,
            Channel::Stretch => FLAG_STRETCH,
        }
    }

    /// The name used in JSON and in the stream's `channel` query: `"speed"` or `"stretch"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Channel::Speed => "speed",
            Channel::Stretch => "stretch",
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Channel {
    type Err = ParseChannelError;

    /// Exactly `"speed"` or `"stretch"` (lowercase, as in JSON).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Channel::ALL
            .into_iter()
            .find(|c| c.as_str() == s)
            .ok_or_else(|| ParseChannelError {
                value: s.to_string(),
            })
    }
}

/// A string that names no [`Channel`].
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown channel {value:?}: expected \"speed\" or \"stretch\"")]
pub struct ParseChannelError {
    /// The refused text.
    pub value: String,
}

/// A string that names no [`Encoding`].
#[derive(Clone, Debug, PartialEq, Eq, Error)]
#[error("unknown encoding {value:?}: expected \"f32\" or \"q16\"")]
pub struct ParseEncodingError {
    /// The refused text.
    pub value: String,
}

impl FromStr for Encoding {
    type Err = ParseEncodingError;

    /// Exactly `"f32"` or `"q16"` (lowercase, as in JSON).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Encoding::ALL
            .into_iter()
            .find(|e| e.as_str() == s)
            .ok_or_else(|| ParseEncodingError {
                value: s.to_string(),
            })
    }
}

/// Why bytes are not a valid frame. Checks run in this order: length of the header, magic,
/// version, kind, reserved flag bits, two channel flags, encoding, reserved bytes, then the
/// payload's length.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum FrameError {
    /// The first four bytes are not `PBFF`.
    #[error("not a particle frame: the first four bytes are not \"PBFF\"")]
    BadMagic,
    /// The header's version is not [`FRAME_VERSION`].
    #[error("unsupported frame version {0}: this decoder reads version {FRAME_VERSION}")]
    UnsupportedVersion(u16),
    /// The header's kind is not [`KIND_PARTICLES`].
    #[error("unknown frame kind {0}: version 1 knows kind 1 (particles)")]
    UnknownKind(u8),
    /// A reserved flag bit (2-7) or a reserved header byte is not zero.
    #[error("reserved header bits are set: flag bits 2-7 and the reserved bytes must be zero")]
    ReservedBitsSet,
    /// Flag bits 0 and 1 are both set: a frame carries at most one channel.
    #[error("flag bits 0 (speed) and 1 (stretch) are both set: a frame carries one channel")]
    TwoChannels,
    /// The header's encoding byte is neither 0 (f32) nor 1 (q16).
    #[error("unknown position encoding {0}: 0 is f32, 1 is q16")]
    UnknownEncoding(u8),
    /// Fewer bytes than the header (64) or than the header's particle count implies.
    #[error("truncated frame: {expected} bytes expected, {actual} present")]
    Truncated {
        /// Bytes the frame needs: 64 for a header, or the whole frame's length.
        expected: usize,
        /// Bytes given.
        actual: usize,
    },
    /// More bytes than the header's particle count implies.
    #[error("trailing bytes after the frame's payload")]
    TrailingBytes,
}

/// The fixed header of a frame, as decoded (the magic, version and kind are implied).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameHeader {
    /// Steps the simulation had taken when the frame was taken.
    pub step: u64,
    /// Simulated time, seconds.
    pub time: f64,
    /// Particles in the frame.
    pub count: u32,
    /// How the positions are written.
    pub encoding: Encoding,
    /// The channel that follows the positions, if any (flag bit 0 or 1).
    pub channel: Option<Channel>,
    /// Lower corner of the particles' bounding box [x, y, z], metres (finite coordinates only;
    /// 0 on an axis with none).
    pub bounds_min: [f32; 3],
    /// Upper corner of the particles' bounding box [x, y, z], metres.
    pub bounds_max: [f32; 3],
    /// The value that the channel's 255 stands for (m/s for speed): the frame's largest
    /// finite value. 0 without a channel.
    pub channel_scale: f32,
}

impl FrameHeader {
    /// Payload bytes after the header: positions, then the channel if flagged.
    pub fn payload_len(&self) -> usize {
        self.frame_len() - HEADER_LEN
    }

    /// The whole frame's length, bytes.
    pub fn frame_len(&self) -> usize {
        frame_len(self.count as usize, self.encoding, self.channel.is_some())
    }

    /// The 64 header bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        b[..4].copy_from_slice(&MAGIC);
        b[OFF_VERSION..OFF_VERSION + 2].copy_from_slice(&FRAME_VERSION.to_le_bytes());
        b[OFF_KIND] = KIND_PARTICLES;
        b[OFF_FLAGS] = self.channel.map_or(0, Channel::flag);
        b[OFF_STEP..OFF_STEP + 8].copy_from_slice(&self.step.to_le_bytes());
        b[OFF_TIME..OFF_TIME + 8].copy_from_slice(&self.time.to_le_bytes());
        b[OFF_COUNT..OFF_COUNT + 4].copy_from_slice(&self.count.to_le_bytes());
        b[OFF_ENCODING] = self.encoding.code();
        for a in 0..3 {
            let (lo, hi) = (OFF_MIN + 4 * a, OFF_MAX + 4 * a);
            b[lo..lo + 4].copy_from_slice(&self.bounds_min[a].to_le_bytes());
            b[hi..hi + 4].copy_from_slice(&self.bounds_max[a].to_le_bytes());
        }
        b[OFF_CHANNEL_SCALE..OFF_CHANNEL_SCALE + 4]
            .copy_from_slice(&self.channel_scale.to_le_bytes());
        b
    }

    /// Reads and checks the header at the start of `bytes` (which may hold more: the payload).
    /// Refuses a short header, a wrong magic, another version or kind, set reserved bits or
    /// bytes, and an unknown encoding; does not look at the payload.
    pub fn parse(bytes: &[u8]) -> Result<FrameHeader, FrameError> {
        let Some(b) = bytes.first_chunk::<HEADER_LEN>() else {
            return Err(FrameError::Truncated {
                expected: HEADER_LEN,
                actual: bytes.len(),
            });
        };
        if b[..4] != MAGIC {
            return Err(FrameError::BadMagic);
        }
        let version = u16::from_le_bytes([b[OFF_VERSION], b[OFF_VERSION + 1]]);
        if version != FRAME_VERSION {
            return Err(FrameError::UnsupportedVersion(version));
        }
        if b[OFF_KIND] != KIND_PARTICLES {
            return Err(FrameError::UnknownKind(b[OFF_KIND]));
        }
        let flags = b[OFF_FLAGS];
        if flags & !(FLAG_SPEED | FLAG_STRETCH) != 0 {
            return Err(FrameError::ReservedBitsSet);
        }
        let channel = match (flags & FLAG_SPEED != 0, flags & FLAG_STRETCH != 0) {
            (false, false) => None,
            (true, false) => Some(Channel::Speed),
            (false, true) => Some(Channel::Stretch),
            (true, true) => return Err(FrameError::TwoChannels),
        };
        let encoding = Encoding::from_code(b[OFF_ENCODING])
            .ok_or(FrameError::UnknownEncoding(b[OFF_ENCODING]))?;
        let reserved = b[OFF_RESERVED_A..OFF_MIN]
            .iter()
            .chain(&b[OFF_RESERVED_B..HEADER_LEN]);
        if reserved.copied().any(|r| r != 0) {
            return Err(FrameError::ReservedBitsSet);
        }
        let f32_at = |at: usize| f32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"));
        Ok(FrameHeader {
            step: u64::from_le_bytes(b[OFF_STEP..OFF_STEP + 8].try_into().expect("8 bytes")),
            time: f64::from_le_bytes(b[OFF_TIME..OFF_TIME + 8].try_into().expect("8 bytes")),
            count: u32::from_le_bytes(b[OFF_COUNT..OFF_COUNT + 4].try_into().expect("4 bytes")),
            encoding,
            channel,
            bounds_min: std::array::from_fn(|a| f32_at(OFF_MIN + 4 * a)),
            bounds_max: std::array::from_fn(|a| f32_at(OFF_MAX + 4 * a)),
            channel_scale: f32_at(OFF_CHANNEL_SCALE),
        })
    }
}

/// A decoded frame: its header, the positions and, when flagged, the channel's values.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFrame {
    /// The frame's header.
    pub header: FrameHeader,
    /// Positions [x, y, z], metres: exact for f32, within (max - min) / 65535 per axis for q16.
    pub positions: Vec<[f32; 3]>,
    /// The channel's values (`q / 255 x channel_scale`, within `channel_scale / 510`), in its
    /// unit (m/s for speed), when the frame has a channel (`header.channel` says which).
    pub values: Option<Vec<f32>>,
}

/// Length in bytes of a frame of `count` particles: 64 + count x (12 for f32, 6 for q16)
/// + count when a channel follows (saturating at `usize::MAX`).
pub fn frame_len(count: usize, encoding: Encoding, channel: bool) -> usize {
    let per_particle = encoding.position_bytes() + usize::from(channel);
    count
        .saturating_mul(per_particle)
        .saturating_add(HEADER_LEN)
}

/// Encodes one frame of `positions` (metres) and, when given, one channel value per particle
/// (m/s for [`Channel::Speed`], dimensionless for [`Channel::Stretch`]).
///
/// The header's bounding box is that of the positions' finite coordinates, per axis (0 on an
/// axis with none, as for 0 particles); the channel scale is the largest finite value (0 when
/// none is above 0). The frame is written in one pass into a buffer allocated at its exact
/// length ([`encode_into`] writes into a buffer kept from an earlier frame).
///
/// Non-finite values are written, never refused (a diverged world still streams): f32 carries
/// them verbatim; q16 writes NaN and -inf as 0 and +inf as 65535 (0 on a degenerate axis); the
/// channel writes NaN and +inf as 255 and negative values as 0 (all bytes are 0 when the
/// scale is 0).
///
/// # Panics
/// If the channel does not hold one value per position, or if there are more than `u32::MAX`
/// particles.
pub fn encode(
    step: u64,
    time: f64,
    positions: &[Vec3A],
    channel: Option<(Channel, &[f32])>,
    encoding: Encoding,
) -> Vec<u8> {
    let mut out = Vec::new();
    encode_into(&mut out, step, time, positions, channel, encoding);
    out
}

/// [`encode`] into `out`, emptied first: a buffer kept from an earlier frame is written
/// again without a new allocation. Why: a frame of a million particles is 12 MB, and a new
/// buffer that size is memory the system must map afresh, page by page; on the 2-core VM
/// this project is tested on, a 4M-particle frame took 51 ms to encode into a new buffer
/// per frame and 12 ms into a kept one (`cargo bench --bench solver -- encode_frame`).
///
/// # Panics
/// As [`encode`].
pub fn encode_into(
    out: &mut Vec<u8>,
    step: u64,
    time: f64,
    positions: &[Vec3A],
    channel: Option<(Channel, &[f32])>,
    encoding: Encoding,
) {
    let count = u32::try_from(positions.len()).expect("at most u32::MAX particles per frame");
    if let Some((which, values)) = channel {
        assert_eq!(
            values.len(),
            positions.len(),
            "the {which} channel needs one value per particle"
        );
    }
    let (lo, hi) = bounding_box(positions);
    let channel_scale = channel.map_or(0.0, |(_, values)| max_finite(values));
    let header = FrameHeader {
        step,
        time,
        count,
        encoding,
        channel: channel.map(|(which, _)| which),
        bounds_min: lo.to_array(),
        bounds_max: hi.to_array(),
        channel_scale,
    };
    let len = header.frame_len();
    out.clear();
    out.reserve_exact(len);
    out.extend_from_slice(&header.to_bytes());
    match encoding {
        Encoding::F32 => write_f32(out, positions),
        Encoding::Q16 => write_q16(out, positions, lo, hi),
    }
    if let Some((_, values)) = channel {
        write_channel(out, values, channel_scale);
    }
    debug_assert_eq!(out.len(), len);
}

/// Decodes and checks one whole frame: the header ([`FrameHeader::parse`]), then a payload of
/// exactly the length its count, encoding and flags imply.
pub fn decode(bytes: &[u8]) -> Result<DecodedFrame, FrameError> {
    let header = FrameHeader::parse(bytes)?;
    let expected = header.frame_len();
    if bytes.len() < expected {
        return Err(FrameError::Truncated {
            expected,
            actual: bytes.len(),
        });
    }
    if bytes.len() > expected {
        return Err(FrameError::TrailingBytes);
    }
    let n = header.count as usize;
    let split = HEADER_LEN + n * header.encoding.position_bytes();
    let (position_bytes, channel_bytes) = (&bytes[HEADER_LEN..split], &bytes[split..]);
    let positions = match header.encoding {
        Encoding::F32 => position_bytes
            .chunks_exact(12)
            .map(|c| {
                std::array::from_fn(|a| {
                    f32::from_le_bytes(c[4 * a..4 * a + 4].try_into().expect("4 bytes"))
                })
            })
            .collect(),
        Encoding::Q16 => {
            // In f64, so that the decoded value is the nearest f32 to min + q x step.
            let lo = header.bounds_min.map(f64::from);
            let step: [f64; 3] = std::array::from_fn(|a| {
                (f64::from(header.bounds_max[a]) - lo[a]) / f64::from(Q16_STEPS)
            });
            position_bytes
                .chunks_exact(6)
                .map(|c| {
                    std::array::from_fn(|a| {
                        let q = u16::from_le_bytes([c[2 * a], c[2 * a + 1]]);
                        (lo[a] + f64::from(q) * step[a]) as f32
                    })
                })
                .collect()
        }
    };
    let values = header.channel.is_some().then(|| {
        let unit = f64::from(header.channel_scale) / f64::from(CHANNEL_STEPS);
        channel_bytes
            .iter()
            .map(|&q| (f64::from(q) * unit) as f32)
            .collect()
    });
    Ok(DecodedFrame {
        header,
        positions,
        values,
    })
}

/// The bounding box of the finite coordinates, per axis; `(0, 0)` on an axis with none.
fn bounding_box(positions: &[Vec3A]) -> (Vec3A, Vec3A) {
    if positions.is_empty() {
        return (Vec3A::ZERO, Vec3A::ZERO);
    }
    // Fast path: four-lane min and max, plus a finiteness probe: p x 0 is 0 for a finite
    // coordinate and NaN for an infinite or NaN one, and NaN survives every later addition.
    // Four independent accumulators, so that the loop is not bound by one chain's latency.
    let mut lo = [Vec3A::INFINITY; 4];
    let mut hi = [Vec3A::NEG_INFINITY; 4];
    let mut probe = [Vec3A::ZERO; 4];
    let chunks = positions.chunks_exact(4);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (j, &p) in chunk.iter().enumerate() {
            lo[j] = lo[j].min(p);
            hi[j] = hi[j].max(p);
            probe[j] += p * 0.0;
        }
    }
    for &p in rest {
        lo[0] = lo[0].min(p);
        hi[0] = hi[0].max(p);
        probe[0] += p * 0.0;
    }
    if (probe[0] + probe[1] + probe[2] + probe[3]) == Vec3A::ZERO {
        let lo = lo[0].min(lo[1]).min(lo[2].min(lo[3]));
        let hi = hi[0].max(hi[1]).max(hi[2].max(hi[3]));
        return (lo, hi);
    }
    // Some coordinate is not finite: skip those, axis by axis.
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in positions {
        for a in 0..3 {
            let v = p[a];
            if v.is_finite() {
                lo[a] = lo[a].min(v);
                hi[a] = hi[a].max(v);
            }
        }
    }
    for a in 0..3 {
        if lo[a] > hi[a] {
            (lo[a], hi[a]) = (0.0, 0.0);
        }
    }
    (Vec3A::from(lo), Vec3A::from(hi))
}

/// The largest finite value, 0 when there is none above 0.
fn max_finite(values: &[f32]) -> f32 {
    // Eight independent lanes; NaN and +inf fail the comparisons and are skipped.
    let keep = |acc: f32, v: f32| if v > acc && v < f32::INFINITY { v } else { acc };
    let mut acc = [0.0f32; 8];
    let chunks = values.chunks_exact(8);
    let rest = chunks.remainder();
    for chunk in chunks {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a = keep(*a, v);
        }
    }
    let acc = rest.iter().fold(acc, |mut acc, &v| {
        acc[0] = keep(acc[0], v);
        acc
    });
    acc.into_iter().fold(0.0, keep)
}

fn write_f32(out: &mut Vec<u8>, positions: &[Vec3A]) {
    for p in positions {
        let mut b = [0u8; 12];
        b[0..4].copy_from_slice(&p.x.to_le_bytes());
        b[4..8].copy_from_slice(&p.y.to_le_bytes());
        b[8..12].copy_from_slice(&p.z.to_le_bytes());
        out.extend_from_slice(&b);
    }
}

fn write_q16(out: &mut Vec<u8>, positions: &[Vec3A], lo: Vec3A, hi: Vec3A) {
    let extent = hi - lo;
    // s = 65535 / (max - min) per axis in binary32; 0 on a degenerate axis.
    let scale = Vec3A::from(std::array::from_fn::<f32, 3, _>(|a| {
        if extent[a] > 0.0 {
            Q16_STEPS / extent[a]
        } else {
            0.0
        }
    }));
    let half = Vec3A::splat(0.5);
    for &p in positions {
        // floor(x + 0.5) of a value in [0, 65535]; `as` truncates, saturates and maps NaN to 0.
        let t = (p - lo) * scale + half;
        let mut b = [0u8; 6];
        b[0..2].copy_from_slice(&(t.x as u16).to_le_bytes());
        b[2..4].copy_from_slice(&(t.y as u16).to_le_bytes());
        b[4..6].copy_from_slice(&(t.z as u16).to_le_bytes());
        out.extend_from_slice(&b);
    }
}

fn write_channel(out: &mut Vec<u8>, values: &[f32], scale: f32) {
    if scale > 0.0 {
        let k = CHANNEL_STEPS / scale;
        // f32::min maps NaN to 255; `as` saturates negative values to 0.
        out.extend(
            values
                .iter()
                .map(|&s| ((s * k).min(CHANNEL_STEPS) + 0.5) as u8),
        );
    } else {
        // No finite value above 0: every byte is 0 (and decodes to 0 whatever it were).
        out.resize(out.len() + values.len(), 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_written_into_a_kept_buffer_is_the_frame_and_takes_no_new_allocation() {
        let positions: Vec<Vec3A> = (0..100).map(|i| Vec3A::splat(i as f32 * 0.01)).collect();
        let speeds: Vec<f32> = (0..100).map(|i| i as f32).collect();
        let mut kept = encode(1, 0.0, &positions, None, Encoding::F32);
        kept.extend_from_slice(b"stale bytes of the frame before");
        let (address, capacity) = (kept.as_ptr(), kept.capacity());
        let channel = Some((Channel::Speed, &speeds[..]));
        encode_into(&mut kept, 2, 0.5, &positions, channel, Encoding::Q16);
        assert_eq!(kept, encode(2, 0.5, &positions, channel, Encoding::Q16));
        assert_eq!((kept.as_ptr(), kept.capacity()), (address, capacity));
    }

    #[test]
    fn header_offsets_tile_64_bytes() {
        assert_eq!(OFF_RESERVED_A + 3, OFF_MIN);
        assert_eq!(OFF_MIN + 12, OFF_MAX);
        assert_eq!(OFF_MAX + 12, OFF_CHANNEL_SCALE);
        assert_eq!(OFF_CHANNEL_SCALE + 4, OFF_RESERVED_B);
        assert_eq!(OFF_RESERVED_B + 4, HEADER_LEN);
    }

    #[test]
    fn non_finite_coordinates_are_left_out_of_the_box() {
        let positions = [
            Vec3A::new(1.0, f32::NAN, 2.0),
            Vec3A::new(-1.0, 5.0, f32::INFINITY),
            Vec3A::new(0.5, 3.0, -2.0),
        ];
        let (lo, hi) = bounding_box(&positions);
        assert_eq!(lo, Vec3A::new(-1.0, 3.0, -2.0));
        assert_eq!(hi, Vec3A::new(1.0, 5.0, 2.0));
        let nan_only = [Vec3A::splat(f32::NAN)];
        assert_eq!(bounding_box(&nan_only), (Vec3A::ZERO, Vec3A::ZERO));
        let frame = decode(&encode(0, 0.0, &positions, None, Encoding::Q16)).unwrap();
        assert_eq!(
            frame.positions[0][1], 3.0,
            "NaN writes 0, the box's minimum"
        );
        assert_eq!(frame.positions[1][2], 2.0, "+inf writes 65535, the maximum");
    }

    #[test]
    fn non_finite_speeds_are_fast() {
        let positions = [Vec3A::ZERO; 4];
        let speeds = [f32::NAN, f32::INFINITY, -1.0, 2.0];
        let frame = decode(&encode(
            0,
            0.0,
            &positions,
            Some((Channel::Speed, &speeds)),
            Encoding::F32,
        ))
        .unwrap();
        assert_eq!(frame.header.channel_scale, 2.0);
        assert_eq!(frame.values.unwrap(), [2.0, 2.0, 0.0, 2.0]);
    }

    #[test]
    fn a_stretch_channel_is_flag_bit_1_and_both_bits_are_refused() {
        let positions = [Vec3A::ZERO, Vec3A::ONE];
        let bytes = encode(
            3,
            0.5,
            &positions,
            Some((Channel::Stretch, &[0.0, 0.5])),
            Encoding::Q16,
        );
        assert_eq!(bytes[OFF_FLAGS], FLAG_STRETCH);
        let frame = decode(&bytes).unwrap();
        assert_eq!(frame.header.channel, Some(Channel::Stretch));
        assert_eq!(frame.header.channel_scale, 0.5);
        assert_eq!(frame.values.unwrap(), [0.0, 0.5]);
        let mut both = bytes.clone();
        both[OFF_FLAGS] = FLAG_SPEED | FLAG_STRETCH;
        assert_eq!(decode(&both), Err(FrameError::TwoChannels));
        assert_eq!("stretch".parse(), Ok(Channel::Stretch));
        assert!("density".parse::<Channel>().is_err());
    }
}
