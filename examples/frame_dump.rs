//! Decodes `pbf.v1` frame files with the reference decoder (`pbf_proto::decode`) and prints
//! one JSON object per file on its own line: header fields, and the positions and channel
//! values as the bits of their f32s, so that another decoder can be compared bit for bit (the
//! Python client's tests do):
//!
//! ```sh
//! cargo run --release --example frame_dump -- frame-1.bin frame-2.bin
//! ```
//!
//! A file that is not a frame prints `{"error": ...}` with the decoder's reason.

fn main() {
    for path in std::env::args().skip(1) {
        let line = match std::fs::read(&path) {
            Err(e) => serde_json::json!({ "error": format!("{path}: {e}") }),
            Ok(bytes) => match pbf_proto::decode(&bytes) {
                Err(e) => serde_json::json!({ "error": format!("{e:?}") }),
                Ok(frame) => serde_json::json!({
                    "step": frame.header.step,
                    "time": frame.header.time,
                    "count": frame.header.count,
                    "encoding": frame.header.encoding.as_str(),
                    "channel": frame.header.channel.map(|c| c.as_str()),
                    "position_bits": frame
                        .positions
                        .iter()
                        .flatten()
                        .map(|v| v.to_bits())
                        .collect::<Vec<u32>>(),
                    "value_bits": frame
                        .values
                        .map(|v| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>()),
                }),
            },
        };
        println!("{line}");
    }
}
