//! The wire types of a session's WebSocket stream: binary particle frames and JSON text
//! messages. Pure encoding and decoding, no I/O: the server sends what this module writes, and
//! the same frame bytes go to every viewer and to the recorder.
//!
//! The normative specification is `proto/PROTOCOL.md`; the tests in `tests/proto_frames.rs`
//! check its worked example byte for byte.
//!
//! # Layout
//! - [`frame`]: the binary frame: [`encode`], [`decode`], [`FrameHeader`], [`Encoding`], [`Channel`],
//!   [`FrameError`].
//! - [`messages`]: the JSON messages, [`Message`], and the protocol's version and
//!   subprotocol name.
//! - [`viewer_messages`]: what a viewer may send, [`ViewerMessage`] (frame acknowledgements).
//! - [`overrides`]: parameters given as a JSON subset over a base set (REST bodies, CLI files).

// Every public item carries a doc comment (with units and defaults where it has them); the
// compiler checks it, clippy's -D warnings makes it an error.
#![warn(missing_docs)]

pub mod frame;
pub mod messages;
pub mod overrides;
pub mod viewer_messages;

pub use frame::{
    decode, encode, encode_into, frame_len, Channel, DecodedFrame, Encoding, FrameError,
    FrameHeader, ParseChannelError, ParseEncodingError, HEADER_LEN,
};
pub use messages::{Message, StageMs, PROTOCOL_VERSION, SUBPROTOCOL};
pub use viewer_messages::{ViewerMessage, FRAMES_IN_FLIGHT};
