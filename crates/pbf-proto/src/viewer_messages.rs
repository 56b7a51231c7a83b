//! The JSON text messages a viewer may send on the stream (normative spec:
//! `proto/PROTOCOL.md`, section 2): one so far, `ack`.
//!
//! ```
//! use pbf_proto::ViewerMessage;
//!
//! let ack: ViewerMessage = serde_json::from_str(r#"{"type":"ack","frames":3}"#).unwrap();
//! assert_eq!(ack, ViewerMessage::Ack { frames: 3 });
//! ```

use serde::{Deserialize, Serialize};

/// A viewer's message to the server.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ViewerMessage {
    /// The viewer has taken the first `frames` binary frames of this connection (drawn the
    /// last of them, or dropped it for a newer one). A viewer that acknowledges is paced: the
    /// server keeps at most [`FRAMES_IN_FLIGHT`] frames unacknowledged, and sends the latest
    /// frame when one is acknowledged, so a viewer that draws slowly sees the present, not a
    /// queue of the past. A viewer that never acknowledges is sent every frame its socket
    /// takes, as before.
    Ack {
        /// Binary frames taken since the connection opened, counting from 1.
        frames: u64,
    },
}

/// The most frames a paced viewer has unacknowledged: one drawn while the next travels.
pub const FRAMES_IN_FLIGHT: u64 = 2;
