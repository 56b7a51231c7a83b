//! The messages of the Foxglove WebSocket protocol (ws-protocol, subprotocols
//! `foxglove.sdk.v1` and `foxglove.websocket.v1`) that this server speaks: what it sends and
//! what it reads. Pure data and encoding; the connection is `foxglove.rs`.
//!
//! Text messages are JSON objects with an `op`; the one binary message the server sends,
//! Message Data, is opcode 0x01, the subscription id (u32), a timestamp (u64, ns) and the
//! payload, little-endian.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// The subprotocols the endpoint answers, in order of preference: today's Foxglove app asks
/// for the first, older clients (and `@foxglove/ws-protocol`'s `FoxgloveClient`) the second.
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];

/// Message Data's opcode.
pub const OP_MESSAGE_DATA: u8 = 0x01;

/// A status message's level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// 0: information.
    Info = 0,
    /// 1: a warning (a message the server ignores).
    Warning = 1,
    /// 2: an error (a refused request).
    Error = 2,
}

impl Serialize for Level {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u8(*self as u8)
    }
}

/// A channel as advertised.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct Channel {
    /// The channel's id, stable for a session's topic.
    pub id: u32,
    /// `/sessions/{id}/particles` or `/sessions/{id}/stats`.
    pub topic: String,
    /// The messages' encoding: `protobuf` or `json`.
    pub encoding: &'static str,
    /// `foxglove.PointCloud` or `pbf.StepStats`.
    pub schema_name: &'static str,
    /// The schema: a base64 `FileDescriptorSet` for protobuf, a JSON Schema for JSON.
    pub schema: String,
    /// `protobuf` or `jsonschema`.
    pub schema_encoding: &'static str,
}

/// One parameter's value: `{session}.{field}` and its JSON value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Parameter {
    /// `{session}.{field}`, for example `s1.viscosity`.
    pub name: String,
    /// Its value (absent: unset, which this server refuses).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<Value>,
    /// `float64` for a number that is not an integer, `float64_array` for a vector.
    #[serde(default, rename = "type", skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
}

/// What the server sends as text.
#[derive(Clone, Debug, Serialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ServerMessage {
    /// First on every connection.
    #[serde(rename_all = "camelCase")]
    ServerInfo {
        /// `pbf-server <version>`.
        name: String,
        /// `parameters` and `parametersSubscribe`.
        capabilities: Vec<&'static str>,
        /// Identifies this run of the server (its start, ms since the epoch).
        session_id: String,
    },
    /// Information, a warning or a refusal.
    Status {
        /// 0, 1 or 2.
        level: Level,
        /// What happened; for a refused parameter, the REST API's message (field and range).
        message: String,
    },
    /// New channels.
    Advertise {
        /// The channels.
        channels: Vec<Channel>,
    },
    /// Channels gone.
    #[serde(rename_all = "camelCase")]
    Unadvertise {
        /// Their ids.
        channel_ids: Vec<u32>,
    },
    /// Parameter values: an answer (with the request's `id`) or an update.
    ParameterValues {
        /// The values.
        parameters: Vec<Parameter>,
        /// The request's id, when it gave one.
        #[serde(skip_serializing_if = "Option::is_none")]
        id: Option<String>,
    },
}

/// A subscription asked for.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    /// The client's id for it.
    pub id: u32,
    /// The channel.
    pub channel_id: u32,
}

/// What a client sends as text (the operations this server knows).
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
pub enum ClientMessage {
    /// Start sending channels.
    Subscribe {
        /// What to send.
        subscriptions: Vec<Subscription>,
    },
    /// Stop sending them.
    #[serde(rename_all = "camelCase")]
    Unsubscribe {
        /// The subscriptions' ids.
        subscription_ids: Vec<u32>,
    },
    /// Ask for parameter values (none named: all).
    #[serde(rename_all = "camelCase")]
    GetParameters {
        /// The names.
        #[serde(default)]
        parameter_names: Vec<String>,
        /// Echoed in the answer.
        #[serde(default)]
        id: Option<String>,
    },
    /// Change parameters.
    SetParameters {
        /// The new values.
        parameters: Vec<Parameter>,
        /// When given, the values after the change are sent back with it.
        #[serde(default)]
        id: Option<String>,
    },
    /// Be told of changes (none named: of every parameter).
    #[serde(rename_all = "camelCase")]
    SubscribeParameterUpdates {
        /// The names.
        #[serde(default)]
        parameter_names: Vec<String>,
    },
    /// Stop being told (none named: of any).
    #[serde(rename_all = "camelCase")]
    UnsubscribeParameterUpdates {
        /// The names.
        #[serde(default)]
        parameter_names: Vec<String>,
    },
}

/// A Message Data frame: opcode, subscription id, timestamp (ns), payload.
pub fn message_data(subscription: u32, timestamp_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(13 + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&timestamp_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// A session's parameters as Foxglove parameters named `{session}.{field}`: numbers that are
/// not integers typed `float64`, vectors `float64_array`, integers and strings as they are.
pub fn parameters_of(session: &str, params: &Value) -> Vec<Parameter> {
    let Some(fields) = params.as_object() else {
        return Vec::new();
    };
    fields
        .iter()
        .map(|(field, value)| Parameter {
            name: format!("{session}.{field}"),
            kind: match value {
                Value::Number(n) if !(n.is_u64() || n.is_i64()) => Some("float64".into()),
                Value::Array(_) => Some("float64_array".into()),
                _ => None,
            },
            value: Some(value.clone()),
        })
        .collect()
}

/// `{session}.{field}` split at its last dot (field names have none; a session id might).
pub fn split_name(name: &str) -> Option<(&str, &str)> {
    name.rsplit_once('.')
        .filter(|(session, field)| !session.is_empty() && !field.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn message_data_is_opcode_id_time_payload() {
        let bytes = message_data(7, 0x0102_0304_0506_0708, b"abc");
        assert_eq!(
            bytes,
            [1, 7, 0, 0, 0, 8, 7, 6, 5, 4, 3, 2, 1, b'a', b'b', b'c']
        );
    }

    #[test]
    fn parameters_are_named_and_typed() {
        let params = json!({"iterations": 4, "viscosity": 0.5, "gravity": [0.0, -9.81, 0.0],
                            "rheology": "newtonian"});
        let named = parameters_of("s1", &params);
        let kind = |name: &str| {
            named
                .iter()
                .find(|p| p.name == name)
                .map(|p| p.kind.clone())
                .unwrap()
        };
        assert_eq!(kind("s1.iterations"), None);
        assert_eq!(kind("s1.viscosity").as_deref(), Some("float64"));
        assert_eq!(kind("s1.gravity").as_deref(), Some("float64_array"));
        assert_eq!(kind("s1.rheology"), None);
        assert_eq!(split_name("s1.viscosity"), Some(("s1", "viscosity")));
        assert_eq!(
            split_name("my.run.viscosity"),
            Some(("my.run", "viscosity"))
        );
        assert_eq!(split_name("viscosity"), None);
        assert_eq!(split_name(".viscosity"), None);
    }

    #[test]
    fn client_messages_parse_and_server_messages_are_camel_case() {
        let m: ClientMessage =
            serde_json::from_str(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3}]}"#)
                .unwrap();
        assert!(
            matches!(m, ClientMessage::Subscribe { subscriptions } if subscriptions[0].channel_id == 3)
        );
        let text = serde_json::to_value(ServerMessage::Unadvertise {
            channel_ids: vec![1],
        })
        .unwrap();
        assert_eq!(text, json!({"op": "unadvertise", "channelIds": [1]}));
        let status = serde_json::to_value(ServerMessage::Status {
            level: Level::Error,
            message: "no".into(),
        })
        .unwrap();
        assert_eq!(status, json!({"op": "status", "level": 2, "message": "no"}));
    }
}
