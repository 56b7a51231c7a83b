//! The stream's wire formats against their spec (`proto/PROTOCOL.md`): golden bytes of a
//! 2-particle f32 frame and a 2-particle q16 frame with a speed channel (the same bytes as the
//! spec's worked examples), round trips and their error bounds, every `FrameError` from a
//! crafted input, empty and degenerate frames, frame sizes, and the JSON messages' `type` tags.

use glam::Vec3A;
use pbf_proto::frame::{
    decode, encode, frame_len, Channel, Encoding, FrameError, FrameHeader, ParseEncodingError,
    HEADER_LEN,
};
use pbf_proto::messages::{Message, StageMs, PROTOCOL_VERSION, SUBPROTOCOL};
use pbf_sim::{Container, Region, SimParams, StageTimes, StepStats};
use serde_json::{json, Value};

// ---------------------------------------------------------------------------------------------
// Golden frames
// ---------------------------------------------------------------------------------------------

/// `encode(42, 0.672, [(0.25, 1.5, -0.5), (1.0, 0.125, 2.0)], None, Encoding::F32)`.
const GOLDEN_F32: [u8; 88] = [
    // magic "PBFF", version 1, kind 1, flags 0
    0x50, 0x42, 0x46, 0x46, 0x01, 0x00, 0x01, 0x00, //
    // step 42 (u64)
    0x2a, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //
    // time 0.672 s (f64)
    0x1b, 0x2f, 0xdd, 0x24, 0x06, 0x81, 0xe5, 0x3f, //
    // count 2 (u32), encoding 0 (f32), 3 reserved
    0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //
    // bounds min (0.25, 0.125, -0.5)
    0x00, 0x00, 0x80, 0x3e, 0x00, 0x00, 0x00, 0x3e, 0x00, 0x00, 0x00, 0xbf, //
    // bounds max (1.0, 1.5, 2.0)
    0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0xc0, 0x3f, 0x00, 0x00, 0x00, 0x40, //
    // speed scale 0, 4 reserved
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //
    // particle 0: 0.25, 1.5, -0.5
    0x00, 0x00, 0x80, 0x3e, 0x00, 0x00, 0xc0, 0x3f, 0x00, 0x00, 0x00, 0xbf, //
    // particle 1: 1.0, 0.125, 2.0
    0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0x00, 0x3e, 0x00, 0x00, 0x00, 0x40,
];

fn golden_f32_input() -> (u64, f64, [Vec3A; 2]) {
    (
        42,
        0.672,
        [Vec3A::new(0.25, 1.5, -0.5), Vec3A::new(1.0, 0.125, 2.0)],
    )
}

/// `encode(7, 0.112, [(0, 0.5, 1), (2, 1.5, 1)], Some(&[0.75, 3.0]), Encoding::Q16)`: z is a
/// degenerate axis (both particles at z = 1).
const GOLDEN_Q16_SPEED: [u8; 78] = [
    // magic "PBFF", version 1, kind 1, flags 1 (speed channel)
    0x50, 0x42, 0x46, 0x46, 0x01, 0x00, 0x01, 0x01, //
    // step 7 (u64)
    0x07, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //
    // time 0.112 s (f64)
    0x79, 0xe9, 0x26, 0x31, 0x08, 0xac, 0xbc, 0x3f, //
    // count 2 (u32), encoding 1 (q16), 3 reserved
    0x02, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, //
    // bounds min (0, 0.5, 1)
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x3f, 0x00, 0x00, 0x80, 0x3f, //
    // bounds max (2, 1.5, 1)
    0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0xc0, 0x3f, 0x00, 0x00, 0x80, 0x3f, //
    // speed scale 3.0 m/s, 4 reserved
    0x00, 0x00, 0x40, 0x40, 0x00, 0x00, 0x00, 0x00, //
    // particle 0: q = (0, 0, 0); particle 1: q = (65535, 65535, 0)
    0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xff, 0xff, 0xff, 0xff, 0x00, 0x00, //
    // speeds: 0.75 / 3 x 255 = 63.75 -> 64; 3 / 3 x 255 -> 255
    0x40, 0xff,
];

fn golden_q16_input() -> (u64, f64, [Vec3A; 2], [f32; 2]) {
    (
        7,
        0.112,
        [Vec3A::new(0.0, 0.5, 1.0), Vec3A::new(2.0, 1.5, 1.0)],
        [0.75, 3.0],
    )
}

#[test]
fn golden_f32_frame() {
    let (step, time, positions) = golden_f32_input();
    let bytes = encode(step, time, &positions, None, Encoding::F32);
    assert_eq!(bytes, GOLDEN_F32);
    let frame = decode(&GOLDEN_F32).unwrap();
    assert_eq!(
        frame.header,
        FrameHeader {
            step: 42,
            time: 0.672,
            count: 2,
            encoding: Encoding::F32,
            channel: None,
            bounds_min: [0.25, 0.125, -0.5],
            bounds_max: [1.0, 1.5, 2.0],
            channel_scale: 0.0,
        }
    );
    assert_eq!(frame.positions, [[0.25, 1.5, -0.5], [1.0, 0.125, 2.0]]);
    assert_eq!(frame.values, None);
}

#[test]
fn golden_q16_frame_with_speed() {
    let (step, time, positions, speeds) = golden_q16_input();
    let bytes = encode(
        step,
        time,
        &positions,
        Some((Channel::Speed, &speeds[..])),
        Encoding::Q16,
    );
    assert_eq!(bytes, GOLDEN_Q16_SPEED);
    let frame = decode(&GOLDEN_Q16_SPEED).unwrap();
    assert_eq!(
        frame.header,
        FrameHeader {
            step: 7,
            time: 0.112,
            count: 2,
            encoding: Encoding::Q16,
            channel: Some(Channel::Speed),
            bounds_min: [0.0, 0.5, 1.0],
            bounds_max: [2.0, 1.5, 1.0],
            channel_scale: 3.0,
        }
    );
    // The box's corners and a degenerate axis decode exactly.
    assert_eq!(frame.positions, [[0.0, 0.5, 1.0], [2.0, 1.5, 1.0]]);
    let decoded = frame.values.unwrap();
    assert_eq!(decoded[1], 3.0);
    assert!((decoded[0] - 0.75).abs() <= 3.0 / 255.0, "{decoded:?}");
}

/// The hex dump after `marker` in PROTOCOL.md, as bytes (`0040: 00 11 …` lines up to the
/// closing fence; the offset column is checked too).
fn spec_example(marker: &str) -> Vec<u8> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/proto/PROTOCOL.md");
    let spec = std::fs::read_to_string(path).expect("proto/PROTOCOL.md");
    let at = spec
        .find(marker)
        .unwrap_or_else(|| panic!("{marker} in PROTOCOL.md"));
    let block = &spec[at..];
    let start = block
        .find("```text\n")
        .expect("a text block after the marker")
        + 8;
    let end = start + block[start..].find("```").expect("a closed block");
    let mut bytes = Vec::new();
    for line in block[start..end].lines() {
        let (offset, hex) = line.split_once(':').expect("`offset: bytes` lines");
        assert_eq!(
            usize::from_str_radix(offset.trim(), 16).expect("hex offset"),
            bytes.len(),
            "offset column of {line:?}"
        );
        for byte in hex.split_whitespace() {
            bytes.push(u8::from_str_radix(byte, 16).expect("hex byte"));
        }
    }
    bytes
}

#[test]
fn the_specs_worked_examples_are_the_encoders_bytes() {
    assert_eq!(spec_example("<!-- example: f32 -->"), GOLDEN_F32);
    assert_eq!(spec_example("<!-- example: q16 -->"), GOLDEN_Q16_SPEED);
}

// ---------------------------------------------------------------------------------------------
// Round trips
// ---------------------------------------------------------------------------------------------

/// A deterministic cloud of `n` particles in an off-centre box, and speeds in [0, 4) m/s.
fn cloud(n: usize) -> (Vec<Vec3A>, Vec<f32>) {
    let mut state = 0x9E37_79B9_7F4A_7C15_u64;
    let mut unit = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let positions = (0..n)
        .map(|_| {
            Vec3A::new(
                -1.3 + 5.5 * unit(),
                0.02 + 2.0 * unit(),
                -3.0 + 0.7 * unit(),
            )
        })
        .collect();
    let speeds = (0..n).map(|_| 4.0 * unit()).collect();
    (positions, speeds)
}

#[test]
fn f32_round_trip_is_exact() {
    let (positions, speeds) = cloud(10_000);
    let bytes = encode(
        1234,
        19.744,
        &positions,
        Some((Channel::Speed, &speeds[..])),
        Encoding::F32,
    );
    let frame = decode(&bytes).unwrap();
    assert_eq!(frame.header.step, 1234);
    assert_eq!(frame.header.time, 19.744);
    assert_eq!(frame.header.count, 10_000);
    let expected: Vec<[f32; 3]> = positions.iter().map(|p| p.to_array()).collect();
    assert_eq!(frame.positions, expected);
    // The box is the cloud's own.
    let lo = positions.iter().fold(Vec3A::INFINITY, |a, &p| a.min(p));
    let hi = positions.iter().fold(Vec3A::NEG_INFINITY, |a, &p| a.max(p));
    assert_eq!(frame.header.bounds_min, lo.to_array());
    assert_eq!(frame.header.bounds_max, hi.to_array());
    let max_speed = speeds.iter().copied().fold(0.0, f32::max);
    assert_eq!(frame.header.channel_scale, max_speed);
    check_speeds(&speeds, &frame.values.unwrap(), max_speed);
}

fn check_speeds(given: &[f32], decoded: &[f32], scale: f32) {
    assert_eq!(given.len(), decoded.len());
    for (s, d) in given.iter().zip(decoded) {
        assert!(
            (s - d).abs() <= scale / 255.0,
            "speed {s} decoded as {d} (scale {scale})"
        );
    }
}

#[test]
fn q16_round_trip_is_within_one_step_per_axis() {
    let (positions, speeds) = cloud(10_000);
    let bytes = encode(
        5,
        0.08,
        &positions,
        Some((Channel::Speed, &speeds[..])),
        Encoding::Q16,
    );
    let frame = decode(&bytes).unwrap();
    let header = frame.header;
    let bound: [f32; 3] =
        std::array::from_fn(|a| (header.bounds_max[a] - header.bounds_min[a]) / 65535.0);
    let mut worst = [0.0f32; 3];
    for (p, d) in positions.iter().zip(&frame.positions) {
        for a in 0..3 {
            let err = (p[a] - d[a]).abs();
            assert!(err <= bound[a], "axis {a}: {} decoded as {}", p[a], d[a]);
            worst[a] = worst[a].max(err);
        }
    }
    // Rounding to nearest: the worst error is about half a step, not a whole one.
    for a in 0..3 {
        assert!(
            worst[a] <= bound[a] * 0.51,
            "axis {a}: {worst:?} vs {bound:?}"
        );
    }
    check_speeds(&speeds, &frame.values.unwrap(), header.channel_scale);
}

#[test]
fn q16_values_follow_the_spec_formula() {
    // x over [0, 1]: q = floor(v x 65535 + 0.5).
    let xs = [0.0f32, 1.0, 0.5, 0.25, 1.0 / 3.0, 0.999_99];
    let positions: Vec<Vec3A> = xs.iter().map(|&x| Vec3A::new(x, 2.0, -x)).collect();
    let bytes = encode(0, 0.0, &positions, None, Encoding::Q16);
    let q: Vec<[u16; 3]> = bytes[HEADER_LEN..]
        .chunks_exact(6)
        .map(|c| std::array::from_fn(|a| u16::from_le_bytes([c[2 * a], c[2 * a + 1]])))
        .collect();
    let expected_x = [0u16, 65535, 32768, 16384, 21845, 65534];
    // z = -x over [-1, 0]: not the mirror image of x, since a half rounds up.
    let expected_z = [65535u16, 0, 32768, 49151, 43690, 1];
    for (i, qi) in q.iter().enumerate() {
        assert_eq!(qi[0], expected_x[i], "x of {}", xs[i]);
        assert_eq!(qi[1], 0, "the degenerate y axis encodes 0");
        assert_eq!(qi[2], expected_z[i], "z of {}", -xs[i]);
    }
}

#[test]
fn speed_channel_scale_and_zero_speeds() {
    let positions = [Vec3A::ZERO, Vec3A::ONE, Vec3A::X];
    // The scale is the largest speed and stands for 255.
    let bytes = encode(
        0,
        0.0,
        &positions,
        Some((Channel::Speed, &[1.0, 0.0, 2.0])),
        Encoding::F32,
    );
    assert_eq!(&bytes[bytes.len() - 3..], [128, 0, 255]);
    let frame = decode(&bytes).unwrap();
    assert_eq!(frame.header.channel_scale, 2.0);
    check_speeds(&[1.0, 0.0, 2.0], frame.values.as_ref().unwrap(), 2.0);
    // A world at rest: scale 0, every byte 0, every speed decodes to 0.
    let bytes = encode(
        0,
        0.0,
        &positions,
        Some((Channel::Speed, &[0.0; 3])),
        Encoding::Q16,
    );
    assert_eq!(&bytes[bytes.len() - 3..], [0, 0, 0]);
    let frame = decode(&bytes).unwrap();
    assert_eq!(frame.header.channel, Some(Channel::Speed));
    assert_eq!(frame.header.channel_scale, 0.0);
    assert_eq!(frame.values.unwrap(), [0.0; 3]);
}

#[test]
fn a_frame_of_zero_particles() {
    for encoding in Encoding::ALL {
        for speed in [false, true] {
            let speeds: &[f32] = &[];
            let bytes = encode(
                3,
                0.048,
                &[],
                speed.then_some((Channel::Speed, speeds)),
                encoding,
            );
            assert_eq!(bytes.len(), HEADER_LEN, "{encoding} speed={speed}");
            assert_eq!(bytes.len(), frame_len(0, encoding, speed));
            let frame = decode(&bytes).unwrap();
            assert_eq!(frame.header.count, 0);
            assert_eq!(frame.header.encoding, encoding);
            assert_eq!(frame.header.bounds_min, [0.0; 3]);
            assert_eq!(frame.header.bounds_max, [0.0; 3]);
            assert_eq!(frame.header.channel_scale, 0.0);
            assert!(frame.positions.is_empty());
            assert_eq!(frame.values, speed.then(Vec::new));
        }
    }
}

#[test]
fn a_degenerate_bounding_box_decodes_to_the_point() {
    let point = Vec3A::new(1.5, -2.0, 3.25);
    let positions = vec![point; 100];
    for encoding in Encoding::ALL {
        let bytes = encode(9, 0.144, &positions, None, encoding);
        let frame = decode(&bytes).unwrap();
        assert_eq!(frame.header.bounds_min, point.to_array());
        assert_eq!(frame.header.bounds_max, point.to_array());
        assert!(frame.positions.iter().all(|p| *p == point.to_array()));
        if encoding == Encoding::Q16 {
            assert!(
                bytes[HEADER_LEN..].iter().all(|&b| b == 0),
                "a degenerate axis encodes 0"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Sizes
// ---------------------------------------------------------------------------------------------

#[test]
fn q16_positions_take_half_the_bytes_of_f32() {
    for n in [1, 2, 1000, 128 * 1024] {
        let (positions, speeds) = cloud(n);
        for speed in [false, true] {
            let channel = speed.then_some((Channel::Speed, &speeds[..]));
            let f = encode(0, 0.0, &positions, channel, Encoding::F32);
            let q = encode(0, 0.0, &positions, channel, Encoding::Q16);
            let speed_bytes = if speed { n } else { 0 };
            assert_eq!(f.len(), HEADER_LEN + 12 * n + speed_bytes);
            assert_eq!(q.len(), HEADER_LEN + 6 * n + speed_bytes);
            assert_eq!(
                2 * (q.len() - HEADER_LEN - speed_bytes),
                f.len() - HEADER_LEN - speed_bytes
            );
            assert_eq!(f.len(), frame_len(n, Encoding::F32, speed));
            assert_eq!(q.len(), frame_len(n, Encoding::Q16, speed));
            // Allocated once at the exact size.
            assert_eq!(f.capacity(), f.len());
            assert_eq!(q.capacity(), q.len());
            assert_eq!(decode(&q).unwrap().header.frame_len(), q.len());
        }
    }
}

#[test]
#[should_panic(expected = "one value per particle")]
fn a_speed_channel_of_the_wrong_length_panics() {
    encode(
        0,
        0.0,
        &[Vec3A::ZERO; 3],
        Some((Channel::Speed, &[1.0, 2.0])),
        Encoding::F32,
    );
}

// ---------------------------------------------------------------------------------------------
// Errors, each from a crafted input
// ---------------------------------------------------------------------------------------------

fn golden_with(offset: usize, value: u8) -> Vec<u8> {
    let mut bytes = GOLDEN_F32.to_vec();
    bytes[offset] = value;
    bytes
}

#[test]
fn bad_magic() {
    assert_eq!(decode(&golden_with(0, b'X')), Err(FrameError::BadMagic));
    assert_eq!(decode(&golden_with(3, b'f')), Err(FrameError::BadMagic));
}

#[test]
fn unsupported_version() {
    assert_eq!(
        decode(&golden_with(4, 2)),
        Err(FrameError::UnsupportedVersion(2))
    );
    assert_eq!(
        decode(&golden_with(5, 1)),
        Err(FrameError::UnsupportedVersion(257))
    );
    assert_eq!(
        decode(&golden_with(4, 0)),
        Err(FrameError::UnsupportedVersion(0))
    );
}

#[test]
fn unknown_kind() {
    assert_eq!(decode(&golden_with(6, 0)), Err(FrameError::UnknownKind(0)));
    assert_eq!(decode(&golden_with(6, 2)), Err(FrameError::UnknownKind(2)));
}

#[test]
fn reserved_bits_set() {
    // Flag bits 2-7 (bit 1 is the stretch channel).
    for bit in 2..8 {
        assert_eq!(
            decode(&golden_with(7, 1 << bit)),
            Err(FrameError::ReservedBitsSet),
            "flag bit {bit}"
        );
    }
    // The reserved bytes after the encoding and after the speed scale.
    for offset in [29, 30, 31, 60, 61, 62, 63] {
        assert_eq!(
            decode(&golden_with(offset, 0x01)),
            Err(FrameError::ReservedBitsSet),
            "reserved byte {offset}"
        );
    }
}

#[test]
fn unknown_encoding() {
    assert_eq!(
        decode(&golden_with(28, 2)),
        Err(FrameError::UnknownEncoding(2))
    );
    assert_eq!(
        decode(&golden_with(28, 0xff)),
        Err(FrameError::UnknownEncoding(255))
    );
}

#[test]
fn truncated_header_and_payload() {
    assert_eq!(
        decode(&[]),
        Err(FrameError::Truncated {
            expected: 64,
            actual: 0
        })
    );
    assert_eq!(
        decode(&GOLDEN_F32[..63]),
        Err(FrameError::Truncated {
            expected: 64,
            actual: 63
        })
    );
    // A whole header but a short payload: the count says 2 particles.
    assert_eq!(
        decode(&GOLDEN_F32[..64]),
        Err(FrameError::Truncated {
            expected: 88,
            actual: 64
        })
    );
    assert_eq!(
        decode(&GOLDEN_F32[..87]),
        Err(FrameError::Truncated {
            expected: 88,
            actual: 87
        })
    );
    // The speed channel counts: the q16 golden frame without its last speed byte.
    assert_eq!(
        decode(&GOLDEN_Q16_SPEED[..77]),
        Err(FrameError::Truncated {
            expected: 78,
            actual: 77
        })
    );
    // A count far beyond the bytes.
    let mut huge = GOLDEN_F32.to_vec();
    huge[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        decode(&huge),
        Err(FrameError::Truncated { actual: 88, .. })
    ));
}

#[test]
fn trailing_bytes() {
    let mut bytes = GOLDEN_F32.to_vec();
    bytes.push(0);
    assert_eq!(decode(&bytes), Err(FrameError::TrailingBytes));
    // Clearing the speed flag leaves the speed bytes trailing.
    let mut bytes = GOLDEN_Q16_SPEED.to_vec();
    bytes[7] = 0;
    assert_eq!(decode(&bytes), Err(FrameError::TrailingBytes));
    // Both channel flags: refused before the length is looked at.
    bytes[7] = 0b11;
    assert_eq!(decode(&bytes), Err(FrameError::TwoChannels));
    // The stretch flag reads the same bytes as a stretch channel.
    bytes[7] = 0b10;
    let stretch = decode(&bytes).unwrap();
    assert_eq!(stretch.header.channel, Some(Channel::Stretch));
    assert_eq!(stretch.values.unwrap()[1], 3.0);
}

#[test]
fn errors_say_what_is_wrong() {
    let messages = [
        (FrameError::BadMagic, "PBFF"),
        (FrameError::UnsupportedVersion(2), "version 2"),
        (FrameError::UnknownKind(9), "kind 9"),
        (FrameError::ReservedBitsSet, "reserved"),
        (FrameError::TwoChannels, "one channel"),
        (FrameError::UnknownEncoding(7), "encoding 7"),
        (
            FrameError::Truncated {
                expected: 88,
                actual: 70,
            },
            "88 bytes expected, 70 present",
        ),
        (FrameError::TrailingBytes, "trailing"),
    ];
    for (error, needle) in messages {
        let text = error.to_string();
        assert!(text.contains(needle), "{text:?} should mention {needle:?}");
    }
}

#[test]
fn the_header_parses_alone() {
    let header = FrameHeader::parse(&GOLDEN_Q16_SPEED[..HEADER_LEN]).unwrap();
    assert_eq!(header.count, 2);
    assert_eq!(header.payload_len(), 14);
    assert_eq!(header.to_bytes()[..], GOLDEN_Q16_SPEED[..HEADER_LEN]);
}

// ---------------------------------------------------------------------------------------------
// Encoding names
// ---------------------------------------------------------------------------------------------

#[test]
fn encoding_names() {
    assert_eq!("f32".parse::<Encoding>(), Ok(Encoding::F32));
    assert_eq!("q16".parse::<Encoding>(), Ok(Encoding::Q16));
    assert_eq!(
        "Q16".parse::<Encoding>(),
        Err(ParseEncodingError {
            value: "Q16".into()
        })
    );
    let error = "f64".parse::<Encoding>().unwrap_err();
    assert!(error.to_string().contains("\"f64\""), "{error}");
    assert_eq!(serde_json::to_value(Encoding::F32).unwrap(), json!("f32"));
    assert_eq!(serde_json::to_value(Encoding::Q16).unwrap(), json!("q16"));
    assert_eq!(
        serde_json::from_value::<Encoding>(json!("q16")).unwrap(),
        Encoding::Q16
    );
    assert!(serde_json::from_value::<Encoding>(json!("u8")).is_err());
    for e in Encoding::ALL {
        assert_eq!(e.to_string().parse::<Encoding>(), Ok(e));
        assert_eq!(Encoding::from_code(e.code()), Some(e));
    }
    assert_eq!(Encoding::from_code(2), None);
}

// ---------------------------------------------------------------------------------------------
// JSON messages
// ---------------------------------------------------------------------------------------------

fn container() -> Container {
    Container {
        min: [0.0; 3],
        max: [1.6, 1.0, 0.8],
        open_top: true,
        friction: 0.1,
        restitution: 0.0,
    }
}

fn stats_message() -> Message {
    Message::Stats {
        step: 120,
        time: 1.92,
        mean_compression: 0.004,
        max_compression: 0.03,
        mean_density_error: -0.02,
        kinetic_energy: 12.5,
        max_speed: 2.25,
        outside: 0,
        steps_per_s: 58.5,
        lag_s: 0.0,
        viscosity_iterations: 14,
        stage_ms: StageMs {
            prediction: 0.5,
            neighbour_search: 2.0,
            constraint_solve: 6.25,
            viscosity: 4.5,
            velocity_and_post: 1.5,
        },
    }
}

fn round_trip(message: &Message, tag: &str) -> Value {
    let value = serde_json::to_value(message).unwrap();
    assert_eq!(value["type"], tag, "{value}");
    assert_eq!(message.type_name(), tag);
    let text = serde_json::to_string(message).unwrap();
    let back: Message = serde_json::from_str(&text).unwrap();
    assert_eq!(&back, message, "{text}");
    value
}

#[test]
fn messages_round_trip_with_their_type_tags() {
    let hello = Message::Hello {
        protocol: PROTOCOL_VERSION,
        session: "s-1".into(),
        particles: 32_768,
        params: SimParams::default(),
        container: container(),
        focus: None,
        encoding: Encoding::Q16,
    };
    let value = round_trip(&hello, "hello");
    assert_eq!(value["protocol"], 1);
    assert_eq!(value["encoding"], "q16");
    assert_eq!(value["params"]["iterations"], 10);
    assert_eq!(value["container"]["max"], json!([1.6f32, 1.0, 0.8f32]));
    // No focus: the field is absent (a version-1 reader sees the hello it always saw).
    assert!(value.get("focus").is_none(), "{value}");
    let focused = Message::Hello {
        protocol: PROTOCOL_VERSION,
        session: "s-2".into(),
        particles: 0,
        params: SimParams::default(),
        container: container(),
        focus: Some(Region {
            min: [0.25, 0.0, 0.25],
            max: [0.5, 0.75, 0.5],
        }),
        encoding: Encoding::F32,
    };
    let value = round_trip(&focused, "hello");
    assert_eq!(value["focus"]["max"], json!([0.5, 0.75, 0.5]));

    let value = round_trip(&stats_message(), "stats");
    assert_eq!(value["step"], 120);
    assert_eq!(value["max_speed"], 2.25);
    assert_eq!(value["stage_ms"]["constraint_solve"], 6.25);

    let paused = Message::State {
        state: "paused".into(),
        reason: None,
    };
    let value = round_trip(&paused, "state");
    assert_eq!(value, json!({"type": "state", "state": "paused"}));
    let failed = Message::State {
        state: "failed".into(),
        reason: Some("a particle left the container".into()),
    };
    let value = round_trip(&failed, "state");
    assert_eq!(value["reason"], "a particle left the container");

    let params = Message::Params {
        params: SimParams {
            iterations: 4,
            ..SimParams::default()
        },
    };
    let value = round_trip(&params, "params");
    assert_eq!(value["params"]["iterations"], 4);

    let error = Message::Error {
        code: "unexpected_message".into(),
        message: "the stream takes no messages from viewers".into(),
    };
    let value = round_trip(&error, "error");
    assert_eq!(
        value,
        json!({
            "type": "error",
            "code": "unexpected_message",
            "message": "the stream takes no messages from viewers"
        })
    );
}

#[test]
fn messages_are_read_as_documented() {
    // A client's view: snake_case type tags, fields at the top level, unknown fields ignored.
    let text = r#"{"type":"state","state":"running","since":"later versions may add fields"}"#;
    assert_eq!(
        serde_json::from_str::<Message>(text).unwrap(),
        Message::State {
            state: "running".into(),
            reason: None
        }
    );
    assert!(serde_json::from_str::<Message>(r#"{"type":"Hello"}"#).is_err());
    assert!(serde_json::from_str::<Message>(r#"{"state":"running"}"#).is_err());
}

#[test]
fn non_finite_stats_are_null_and_read_back_as_nan() {
    let Message::Stats {
        step,
        time,
        max_compression,
        mean_density_error,
        max_speed,
        outside,
        steps_per_s,
        lag_s,
        stage_ms,
        ..
    } = stats_message()
    else {
        unreachable!()
    };
    let diverged = Message::Stats {
        step,
        time,
        mean_compression: f64::NAN,
        max_compression,
        mean_density_error,
        kinetic_energy: f64::INFINITY,
        max_speed,
        outside,
        steps_per_s,
        lag_s,
        viscosity_iterations: 0,
        stage_ms,
    };
    let value = serde_json::to_value(&diverged).unwrap();
    assert_eq!(value["mean_compression"], Value::Null);
    assert_eq!(value["kinetic_energy"], Value::Null);
    let back: Message = serde_json::from_value(value).unwrap();
    let Message::Stats {
        mean_compression,
        kinetic_energy,
        max_speed,
        ..
    } = back
    else {
        panic!("a stats message")
    };
    assert!(mean_compression.is_nan() && kinetic_energy.is_nan());
    assert_eq!(max_speed, 2.25);
}

#[test]
fn a_stats_message_from_step_statistics() {
    let step = StepStats {
        step: 9,
        time: 0.144,
        max_speed: 1.5,
        outside: 0,
        stage_ms: StageTimes {
            prediction: 0.25,
            neighbour_search: 1.0,
            constraint_solve: 3.0,
            viscosity: 2.0,
            velocity_and_post: 0.75,
        },
        viscosity_iterations: 7,
        ..StepStats::default()
    };
    let message = Message::stats(&step, 60.0, 0.125);
    let value = round_trip(&message, "stats");
    assert_eq!(value["step"], 9);
    assert_eq!(value["time"], 0.144);
    assert_eq!(value["steps_per_s"], 60.0);
    assert_eq!(value["lag_s"], 0.125);
    assert_eq!(value["stage_ms"]["neighbour_search"], 1.0);
    assert_eq!(value["stage_ms"]["viscosity"], 2.0);
    assert_eq!(value["viscosity_iterations"], 7);
}

#[test]
fn protocol_constants() {
    assert_eq!(PROTOCOL_VERSION, 1);
    assert_eq!(SUBPROTOCOL, "pbf.v1");
}
