//! `GET /api/v1/sessions/{id}/stream`: the WebSocket of one viewer (subprotocol `pbf.v1`).
//!
//! Hello first, then the session's latest binary frames (a slow viewer skips frames: it reads
//! from a `watch` cell, never a queue), stats at most 10 times a second, and state and params
//! changes as they happen. A viewer that acknowledges frames (`ack`) is paced: at most
//! [`FRAMES_IN_FLIGHT`] unacknowledged, so that one that draws slowly is not sent frames
//! faster than it draws them, which its socket and its message queue would hold as a lag.
//! Any other message from the viewer gets an error message back.

use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use futures_util::{SinkExt, StreamExt};
use serde::Deserialize;

use super::error::{ApiError, ErrorCode};
use super::session::{Event, Session};
use super::state::AppState;
use pbf_proto::messages::Message as Wire;
use pbf_proto::{Channel, Encoding, ViewerMessage, FRAMES_IN_FLIGHT};

/// The largest message (and frame) a viewer may send, bytes. Viewers say little (an `ack` is
/// some 30 bytes), so anything larger than a short text is refused by the library before it
/// is buffered: without a bound it buffered up to 64 MiB per viewer.
pub const MAX_VIEWER_MESSAGE: usize = 4096;
/// How often an idle stream pings its viewer.
pub const PING_EVERY: Duration = Duration::from_secs(15);
/// A viewer that has sent nothing (not even the pong a browser answers a ping with) for this
/// long is dropped: it is gone, or stalled.
pub const VIEWER_SILENCE: Duration = Duration::from_secs(45);
/// A viewer that does not take a message within this long (its socket's buffer full: it
/// does not read) is dropped, so that stalled clients cannot hold the `--max-viewers` places.
pub const SEND_DEADLINE: Duration = Duration::from_secs(10);

/// Query parameters of the stream.
#[derive(Deserialize, Default)]
pub struct StreamQuery {
    /// `f32` (default) or `q16`.
    #[serde(default)]
    pub encoding: Option<String>,
    /// `speed` or `stretch` adds that per-particle channel (PROTOCOL.md 4.4).
    #[serde(default)]
    pub channel: Option<String>,
    /// `1` or `true` adds the speed channel: the same as `channel=speed`.
    #[serde(default)]
    pub speed: Option<String>,
    /// The bearer token, for browsers that cannot set headers on a WebSocket.
    #[serde(default)]
    pub token: Option<String>,
}

/// Upgrades to the stream, after checking the session, the token and the viewer limit.
pub async fn stream(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(query): Query<StreamQuery>,
    upgrade: WebSocketUpgrade,
) -> Result<Response, ApiError> {
    // The token, when the server has one, was checked by the guard (`?token=` here).
    let session = state.manager.get(&id)?;
    let encoding = match query.encoding.as_deref() {
        None => Encoding::F32,
        Some(text) => text.parse::<Encoding>().map_err(|_| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                ErrorCode::InvalidParameter,
                format!("encoding = {text:?}: allowed f32 or q16"),
            )
            .with_field("encoding")
        })?,
    };
    let channel = channel_of(&query)?;
    let limit = state.config.limits.max_viewers;
    // Count the viewer now, so that the limit holds across concurrent upgrades.
    if session.viewers.fetch_add(1, Ordering::SeqCst) >= limit {
        session.viewers.fetch_sub(1, Ordering::SeqCst);
        return Err(ApiError::limit(format!(
            "session {id} has {limit} viewers, the limit (--max-viewers)"
        ))
        .with_field("viewers"));
    }
    let shutdown = state.shutdown.clone();
    let metrics = state.metrics.clone();
    Ok(upgrade
        .max_message_size(MAX_VIEWER_MESSAGE)
        .max_frame_size(MAX_VIEWER_MESSAGE)
        .protocols([pbf_proto::SUBPROTOCOL])
        .on_failed_upgrade({
            let session = session.clone();
            move |_| {
                session.viewers.fetch_sub(1, Ordering::SeqCst);
            }
        })
        .on_upgrade(move |socket| async move {
            serve_viewer(
                socket,
                session.clone(),
                encoding,
                channel,
                shutdown,
                metrics,
            )
            .await;
            session.viewers.fetch_sub(1, Ordering::SeqCst);
        }))
}

/// The channel the query asks for: `channel=speed|stretch`, or `speed=1` (the older spelling
/// of `channel=speed`). Both, disagreeing, are refused.
fn channel_of(query: &StreamQuery) -> Result<Option<Channel>, ApiError> {
    let invalid = |message: String| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::InvalidParameter,
            message,
        )
        .with_field("channel")
    };
    let named = match query.channel.as_deref() {
        None | Some("") | Some("none") => None,
        Some(text) => Some(text.parse::<Channel>().map_err(|_| {
            invalid(format!(
                "channel = {text:?}: allowed speed, stretch or none"
            ))
        })?),
    };
    let speed = matches!(query.speed.as_deref(), Some("1" | "true"));
    match (named, speed) {
        (Some(Channel::Stretch), true) => Err(invalid(
            "channel = \"stretch\" with speed = 1: a frame carries one channel".into(),
        )),
        (None, true) => Ok(Some(Channel::Speed)),
        (named, _) => Ok(named),
    }
}

async fn serve_viewer(
    socket: WebSocket,
    session: std::sync::Arc<Session>,
    encoding: Encoding,
    channel: Option<Channel>,
    mut shutdown: tokio::sync::watch::Receiver<bool>,
    metrics: std::sync::Arc<super::metrics::Metrics>,
) {
    let publish_every = u64::from(session.snapshot().options.publish_every.max(1));
    let mut last_frame_step: Option<u64> = None;
    let (mut sink, mut incoming) = socket.split();
    let snapshot = session.snapshot();
    let (container, focus) = {
        let scene = session.scene.lock().unwrap_or_else(|p| p.into_inner());
        (scene.container.clone(), scene.focus)
    };
    let hello = Wire::Hello {
        protocol: pbf_proto::PROTOCOL_VERSION,
        session: session.id.clone(),
        particles: snapshot.particles,
        params: snapshot.params.clone(),
        container,
        focus,
        encoding,
    };
    if send_json(&mut sink, &hello).await.is_err() {
        return;
    }
    let mut frames = session.frames.subscribe(encoding, channel);
    frames.mark_changed();
    let mut events = session.events.subscribe();
    let mut deleted = session.deleted.subscribe();
    let mut stats_tick = tokio::time::interval(Duration::from_millis(100));
    stats_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last_stats_step = u64::MAX;
    let mut ping = tokio::time::interval_at(tokio::time::Instant::now() + PING_EVERY, PING_EVERY);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut last_heard = tokio::time::Instant::now();
    // Frames sent on this connection, and the count the viewer last acknowledged (none: it
    // does not acknowledge, and is sent whatever its socket takes).
    let mut frames_sent: u64 = 0;
    let mut frames_acked: Option<u64> = None;
    loop {
        let may_send = frames_acked.is_none_or(|acked| frames_sent - acked < FRAMES_IN_FLIGHT);
        tokio::select! {
            // In this order: at shutdown the runners stop right after the signal, so a stream
            // that was busy sending can find the signal, the deletion and its closed frame
            // cell all ready at once; an unbiased pick then told some viewers "session
            // deleted" instead of "server shutting down" (seen under load).
            biased;
            _ = shutdown.changed() => {
                close_within(&mut sink, "server shutting down").await;
                return;
            }
            _ = deleted.changed() => {
                close_within(&mut sink, "session deleted").await;
                return;
            }
            // A paced viewer's next frame waits for its ack; the cell keeps the latest.
            changed = frames.changed(), if may_send => {
                if changed.is_err() {
                    close_within(&mut sink, "session deleted").await;
                    return;
                }
                let bytes = frames.borrow_and_update().clone();
                if bytes.is_empty() {
                    continue;
                }
                let step = pbf_proto::FrameHeader::parse(&bytes).map(|h| h.step).ok();
                // Frames published between the last one sent and this one were skipped.
                let skipped = match (last_frame_step, step) {
                    (Some(last), Some(now)) if now > last => ((now - last) / publish_every).saturating_sub(1),
                    _ => 0,
                };
                last_frame_step = step.or(last_frame_step);
                let size = bytes.len();
                if send_within(&mut sink, Message::Binary(bytes)).await.is_err() {
                    return;
                }
                frames_sent += 1;
                metrics.observe_frame(size, skipped);
            }
            event = events.recv() => {
                let message = match event {
                    Ok(Event::State(state, reason)) => Wire::State {
                        state: format!("{state:?}").to_lowercase(),
                        reason,
                    },
                    Ok(Event::Params(params)) => Wire::Params { params },
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => {
                        close_within(&mut sink, "session deleted").await;
                        return;
                    }
                };
                if send_json(&mut sink, &message).await.is_err() {
                    return;
                }
            }
            _ = stats_tick.tick() => {
                let s = session.snapshot();
                if s.step != last_stats_step {
                    last_stats_step = s.step;
                    if send_json(&mut sink, &stats_message(&s)).await.is_err() {
                        return;
                    }
                }
            }
            _ = ping.tick() => {
                if last_heard.elapsed() > VIEWER_SILENCE {
                    close_within(&mut sink, "viewer silent: no pong").await;
                    return;
                }
                if send_within(&mut sink, Message::Ping(Default::default())).await.is_err() {
                    return;
                }
            }
            received = incoming.next() => {
                last_heard = tokio::time::Instant::now();
                match received {
                    None | Some(Err(_)) | Some(Ok(Message::Close(_))) => return,
                    Some(Ok(Message::Text(text))) => {
                        if let Some(error) = take_viewer_text(&text, frames_sent, &mut frames_acked) {
                            if send_json(&mut sink, &error).await.is_err() {
                                return;
                            }
                        }
                    }
                    Some(Ok(Message::Binary(_))) => {
                        let error = Wire::Error {
                            code: "unexpected_message".into(),
                            message: "the stream takes no binary messages from viewers".into(),
                        };
                        if send_json(&mut sink, &error).await.is_err() {
                            return;
                        }
                    }
                    Some(Ok(_)) => {} // ping and pong are answered by the library
                }
            }
        }
    }
}

/// Takes a viewer's text message: an `ack` of at most `frames_sent` frames raises
/// `frames_acked` (acks only grow: a late one says nothing new); anything else is answered
/// with the error returned.
fn take_viewer_text(text: &str, frames_sent: u64, frames_acked: &mut Option<u64>) -> Option<Wire> {
    let (code, message) = match serde_json::from_str::<ViewerMessage>(text) {
        Ok(ViewerMessage::Ack { frames }) if frames <= frames_sent => {
            *frames_acked = Some(frames_acked.map_or(frames, |a| a.max(frames)));
            return None;
        }
        Ok(ViewerMessage::Ack { frames }) => (
            "bad_ack",
            format!("ack of {frames} frames, but {frames_sent} were sent on this connection"),
        ),
        Err(_) => (
            "unexpected_message",
            format!(
                "the stream takes only {{\"type\":\"ack\",\"frames\":N}} from viewers (got {} bytes of text); use the REST API",
                text.len()
            ),
        ),
    };
    Some(Wire::Error {
        code: code.into(),
        message,
    })
}

fn stats_message(s: &super::session::Snapshot) -> Wire {
    Wire::stats(&s.stats, s.steps_per_s, s.lag_s)
}

async fn send_json<S>(sink: &mut S, message: &Wire) -> Result<(), ()>
where
    S: SinkExt<Message> + Unpin,
{
    let text = serde_json::to_string(message).map_err(|_| ())?;
    send_within(sink, Message::Text(text.into())).await
}

/// Sends the close frame with `reason`, waiting at most a second for a viewer that does not
/// read: a shutdown or a deletion must not wait on it.
async fn close_within<S>(sink: &mut S, reason: &'static str)
where
    S: SinkExt<Message> + Unpin,
{
    let frame = Message::Close(Some(CloseFrame {
        code: axum::extract::ws::close_code::AWAY,
        reason: Utf8Bytes::from_static(reason),
    }));
    let _ = tokio::time::timeout(Duration::from_secs(1), sink.send(frame)).await;
}

/// Sends one message, or gives up after [`SEND_DEADLINE`] (the viewer does not read).
async fn send_within<S>(sink: &mut S, message: Message) -> Result<(), ()>
where
    S: SinkExt<Message> + Unpin,
{
    match tokio::time::timeout(SEND_DEADLINE, sink.send(message)).await {
        Ok(Ok(())) => Ok(()),
        _ => Err(()),
    }
}
