//! `GET /api/v1/foxglove`: the Foxglove WebSocket endpoint (ws-protocol), so that Foxglove
//! connects to a running server, shows every session's particles and statistics, and tunes
//! its parameters in its Parameters panel. The messages are `foxglove_wire.rs`.
//!
//! - Each session has two channels: `/sessions/{id}/particles` (`foxglove.PointCloud` in
//!   protobuf, the recordings' schema, from the session's frame cells: encoded once on its
//!   runner for every client) and `/sessions/{id}/stats` (its `StepStats` as JSON, at most 10
//!   a second). They are advertised as sessions appear and unadvertised as they go (the
//!   manager's change counter).
//! - Flow: a subscription sends the latest frame, never a backlog, as the `pbf.v1` stream
//!   does: each reads its session's `watch` cell and waits for the socket before reading again.
//! - Parameters are named `{session}.{field}` (`s1.viscosity`). `setParameters` goes through
//!   the same check as `PATCH .../params`; a refusal comes back as an error status with the
//!   REST API's message. A change made anywhere reaches the clients that subscribed to it.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use axum::extract::ws::{CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use base64::Engine as _;
use futures_util::stream::SplitSink;
use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use tokio::sync::{broadcast, mpsc};
use tokio::task::JoinHandle;

use super::error::{ApiError, ErrorCode};
use super::foxglove_wire::{
    message_data, parameters_of, split_name, Channel, ClientMessage, Level, Parameter,
    ServerMessage, SUBPROTOCOLS,
};
use super::params_change::set_params;
use super::session::{Event, Session};
use super::state::AppState;
use super::stream::{PING_EVERY, SEND_DEADLINE, VIEWER_SILENCE};

/// The largest message a Foxglove client may send, bytes: a `setParameters` of every
/// parameter of many sessions fits many times over.
pub const MAX_CLIENT_MESSAGE: usize = 64 * 1024;

/// Upgrades to the Foxglove protocol after checking the subprotocol and the client limit (the
/// host, the origin and the token were checked by the guard; `?token=` where a client cannot
/// send headers).
pub async fn foxglove(
    State(state): State<AppState>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Result<Response, ApiError> {
    let asked = headers
        .get_all("sec-websocket-protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|p| SUBPROTOCOLS.contains(&p));
    if !asked {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            ErrorCode::InvalidParameter,
            format!(
                "ask for the subprotocol {} or {} (Sec-WebSocket-Protocol)",
                SUBPROTOCOLS[0], SUBPROTOCOLS[1]
            ),
        )
        .with_field("Sec-WebSocket-Protocol"));
    }
    let limit = state.config.limits.max_foxglove_clients;
    let clients = state.foxglove_clients.clone();
    if clients.fetch_add(1, Ordering::SeqCst) >= limit {
        clients.fetch_sub(1, Ordering::SeqCst);
        return Err(ApiError::limit(format!(
            "{limit} Foxglove clients are connected, the limit (--max-foxglove-clients)"
        ))
        .with_field("foxglove_clients"));
    }
    Ok(upgrade
        .max_message_size(MAX_CLIENT_MESSAGE)
        .max_frame_size(MAX_CLIENT_MESSAGE)
        .protocols(SUBPROTOCOLS)
        .on_failed_upgrade({
            let clients = clients.clone();
            move |_| {
                clients.fetch_sub(1, Ordering::SeqCst);
            }
        })
        .on_upgrade(move |socket| async move {
            Connection::new(state, socket).run().await;
            clients.fetch_sub(1, Ordering::SeqCst);
        }))
}

type Sink = Arc<tokio::sync::Mutex<SplitSink<WebSocket, Message>>>;

/// Sends one message, within the send deadline; false when the client is gone or stalled.
async fn send(sink: &Sink, message: Message) -> bool {
    let mut sink = sink.lock().await;
    matches!(
        tokio::time::timeout(SEND_DEADLINE, sink.send(message)).await,
        Ok(Ok(()))
    )
}

fn text(message: &ServerMessage) -> Message {
    Message::Text(Utf8Bytes::from(
        serde_json::to_string(message).unwrap_or_default(),
    ))
}

/// A session as this connection sees it.
struct Advertised {
    session: Arc<Session>,
    /// The particles' channel id; the stats' is one more.
    particles: u32,
    /// Forwards the session's parameter changes into the connection's inbox.
    events: JoinHandle<()>,
}

/// What the subscription and event tasks tell the connection.
enum Note {
    /// A session's parameters changed (anywhere): tell the subscribers.
    Params(String, Value),
    /// A send failed: the client is gone or stalled.
    Dead,
}

/// Which parameters a client wants to hear about.
#[derive(Default)]
struct ParamSubscriptions {
    all: bool,
    names: BTreeSet<String>,
}

impl ParamSubscriptions {
    fn wants(&self, name: &str) -> bool {
        self.all || self.names.contains(name)
    }
}

struct Connection {
    state: AppState,
    sink: Sink,
    incoming: futures_util::stream::SplitStream<WebSocket>,
    advertised: BTreeMap<String, Advertised>,
    /// Subscription id -> its task.
    subscriptions: HashMap<u32, JoinHandle<()>>,
    params: ParamSubscriptions,
    /// The values last sent per parameter, so that an update carries what changed.
    sent: HashMap<String, Value>,
    notes: (mpsc::Sender<Note>, mpsc::Receiver<Note>),
}

impl Connection {
    fn new(state: AppState, socket: WebSocket) -> Self {
        let (sink, incoming) = socket.split();
        Self {
            state,
            sink: Arc::new(tokio::sync::Mutex::new(sink)),
            incoming,
            advertised: BTreeMap::new(),
            subscriptions: HashMap::new(),
            params: ParamSubscriptions::default(),
            sent: HashMap::new(),
            notes: mpsc::channel(64),
        }
    }

    async fn say(&self, message: &ServerMessage) -> bool {
        send(&self.sink, text(message)).await
    }

    async fn status(&self, level: Level, message: String) -> bool {
        self.say(&ServerMessage::Status { level, message }).await
    }

    async fn run(mut self) {
        let info = ServerMessage::ServerInfo {
            name: format!("pbf-server {}", env!("CARGO_PKG_VERSION")),
            capabilities: vec!["parameters", "parametersSubscribe"],
            session_id: server_run_id(),
        };
        let mut changes = self.state.manager.watch_changes();
        changes.mark_changed();
        let mut shutdown = self.state.shutdown.clone();
        let mut ping =
            tokio::time::interval_at(tokio::time::Instant::now() + PING_EVERY, PING_EVERY);
        ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_heard = tokio::time::Instant::now();
        if !self.say(&info).await {
            return self.end();
        }
        loop {
            tokio::select! {
                biased;
                _ = shutdown.changed() => {
                    let mut sink = self.sink.lock().await;
                    let _ = tokio::time::timeout(Duration::from_secs(1), sink.send(Message::Close(Some(CloseFrame {
                        code: axum::extract::ws::close_code::AWAY,
                        reason: Utf8Bytes::from_static("server shutting down"),
                    })))).await;
                    break;
                }
                changed = changes.changed() => {
                    if changed.is_err() || !self.sync_channels().await {
                        break;
                    }
                }
                Some(note) = self.notes.1.recv() => match note {
                    Note::Params(id, params) => {
                        if !self.params_changed(&id, &params).await {
                            break;
                        }
                    }
                    Note::Dead => break,
                },
                message = self.incoming.next() => {
                    last_heard = tokio::time::Instant::now();
                    match message {
                        Some(Ok(Message::Text(t))) => {
                            if !self.obey(t.as_str()).await {
                                break;
                            }
                        }
                        Some(Ok(Message::Binary(_))) => {
                            let refused = "this server takes no client messages (no clientPublish)";
                            if !self.status(Level::Error, refused.into()).await {
                                break;
                            }
                        }
                        Some(Ok(Message::Close(_))) | Some(Err(_)) | None => break,
                        Some(Ok(_)) => {}
                    }
                }
                _ = ping.tick() => {
                    if last_heard.elapsed() > VIEWER_SILENCE
                        || !send(&self.sink, Message::Ping(Default::default())).await
                    {
                        break;
                    }
                }
            }
        }
        self.end();
    }

    fn end(&mut self) {
        for (_, task) in self.subscriptions.drain() {
            task.abort();
        }
        for (_, advertised) in std::mem::take(&mut self.advertised) {
            advertised.events.abort();
        }
    }

    /// Advertises the sessions that appeared and unadvertises those that went.
    async fn sync_channels(&mut self) -> bool {
        let now: BTreeMap<String, Arc<Session>> = self
            .state
            .manager
            .all()
            .into_iter()
            .map(|s| (s.id.clone(), s))
            .collect();
        let gone: Vec<String> = self
            .advertised
            .keys()
            .filter(|id| !now.contains_key(*id))
            .cloned()
            .collect();
        let mut channel_ids = Vec::new();
        for id in gone {
            if let Some(a) = self.advertised.remove(&id) {
                a.events.abort();
                channel_ids.extend([a.particles, a.particles + 1]);
            }
        }
        // Subscriptions to a channel that went end with it.
        let ended: Vec<u32> = self
            .subscriptions
            .iter()
            .filter(|(_, task)| task.is_finished())
            .map(|(id, _)| *id)
            .collect();
        for id in ended {
            self.subscriptions.remove(&id);
        }
        if !channel_ids.is_empty() && !self.say(&ServerMessage::Unadvertise { channel_ids }).await {
            return false;
        }
        let mut channels = Vec::new();
        for (id, session) in now {
            if self.advertised.contains_key(&id) {
                continue;
            }
            let particles = self.state.foxglove_channels.first_of(&id);
            channels.extend(channels_of(&id, particles));
            let events = forward_params(&session, self.notes.0.clone());
            self.advertised.insert(
                id,
                Advertised {
                    session,
                    particles,
                    events,
                },
            );
        }
        channels.is_empty() || self.say(&ServerMessage::Advertise { channels }).await
    }

    /// Handles one text message; false when the client is gone.
    async fn obey(&mut self, text: &str) -> bool {
        let message = match serde_json::from_str::<ClientMessage>(text) {
            Ok(message) => message,
            Err(e) => {
                let op = serde_json::from_str::<Value>(text)
                    .ok()
                    .and_then(|v| v["op"].as_str().map(String::from));
                let why = match op {
                    Some(op) => format!("cannot take {op:?}: {e}"),
                    None => format!("not a message of the protocol: {e}"),
                };
                return self.status(Level::Warning, why).await;
            }
        };
        match message {
            ClientMessage::Subscribe { subscriptions } => {
                for s in subscriptions {
                    if self.subscriptions.contains_key(&s.id) {
                        let why = format!("subscription id {} is in use", s.id);
                        if !self.status(Level::Error, why).await {
                            return false;
                        }
                        continue;
                    }
                    let Some((session, stats)) = self.channel(s.channel_id) else {
                        let why = format!("no channel {}", s.channel_id);
                        if !self.status(Level::Error, why).await {
                            return false;
                        }
                        continue;
                    };
                    let task = if stats {
                        tokio::spawn(send_stats(
                            session,
                            s.id,
                            self.sink.clone(),
                            self.notes.0.clone(),
                        ))
                    } else {
                        tokio::spawn(send_clouds(
                            session,
                            s.id,
                            self.sink.clone(),
                            self.notes.0.clone(),
                        ))
                    };
                    self.subscriptions.insert(s.id, task);
                }
                true
            }
            ClientMessage::Unsubscribe { subscription_ids } => {
                for id in subscription_ids {
                    if let Some(task) = self.subscriptions.remove(&id) {
                        task.abort();
                    }
                }
                true
            }
            ClientMessage::GetParameters {
                parameter_names,
                id,
            } => {
                let parameters = self.values(&parameter_names);
                self.say(&ServerMessage::ParameterValues { parameters, id })
                    .await
            }
            ClientMessage::SetParameters { parameters, id } => self.set(parameters, id).await,
            ClientMessage::SubscribeParameterUpdates { parameter_names } => {
                if parameter_names.is_empty() {
                    self.params.all = true;
                }
                for name in parameter_names {
                    self.params.names.insert(name);
                }
                // What they are now, so that an update carries only what changed.
                for p in self.values(&[]) {
                    if let Some(value) = p.value {
                        self.sent.insert(p.name, value);
                    }
                }
                true
            }
            ClientMessage::UnsubscribeParameterUpdates { parameter_names } => {
                if parameter_names.is_empty() {
                    self.params = ParamSubscriptions::default();
                }
                for name in parameter_names {
                    self.params.names.remove(&name);
                }
                true
            }
        }
    }

    /// The session of channel `id`, and whether it is the stats' channel.
    fn channel(&self, id: u32) -> Option<(Arc<Session>, bool)> {
        self.advertised.values().find_map(|a| {
            (id == a.particles || id == a.particles + 1)
                .then(|| (a.session.clone(), id == a.particles + 1))
        })
    }

    /// The values of `names` (all of every session's when empty); unknown names are left out.
    fn values(&self, names: &[String]) -> Vec<Parameter> {
        let all: Vec<Parameter> = self
            .advertised
            .iter()
            .flat_map(|(id, a)| {
                let params = serde_json::to_value(a.session.snapshot().params).unwrap_or_default();
                parameters_of(id, &params)
            })
            .collect();
        if names.is_empty() {
            return all;
        }
        all.into_iter()
            .filter(|p| names.contains(&p.name))
            .collect()
    }

    /// `setParameters`: one change per session, as one PATCH; each refusal an error status.
    async fn set(&mut self, parameters: Vec<Parameter>, id: Option<String>) -> bool {
        let names: Vec<String> = parameters.iter().map(|p| p.name.clone()).collect();
        let mut by_session: BTreeMap<String, serde_json::Map<String, Value>> = BTreeMap::new();
        for p in parameters {
            let refusal = match (split_name(&p.name), p.value) {
                (None, _) => Some(format!(
                    "parameter {:?}: names are {{session}}.{{field}}, as s1.viscosity",
                    p.name
                )),
                (Some(_), None) => Some(format!(
                    "parameter {}: a session's parameters cannot be unset, only changed",
                    p.name
                )),
                (Some((session, field)), Some(value)) => {
                    by_session
                        .entry(session.to_string())
                        .or_default()
                        .insert(field.to_string(), value);
                    None
                }
            };
            if let Some(why) = refusal {
                if !self.status(Level::Error, why).await {
                    return false;
                }
            }
        }
        for (session_id, fields) in by_session {
            let outcome = match self.state.manager.get(&session_id) {
                Ok(session) => set_params(&session, &Value::Object(fields))
                    .await
                    .map(|_| ()),
                Err(e) => Err(e),
            };
            if let Err(e) = outcome {
                let why = format!("{session_id}: {}", e.message);
                if !self.status(Level::Error, why).await {
                    return false;
                }
            }
        }
        match id {
            Some(id) => {
                let parameters = self.values(&names);
                self.say(&ServerMessage::ParameterValues {
                    parameters,
                    id: Some(id),
                })
                .await
            }
            None => true,
        }
    }

    /// Tells the client of the parameters of session `id` it subscribed to that changed.
    async fn params_changed(&mut self, id: &str, params: &Value) -> bool {
        let changed: Vec<Parameter> = parameters_of(id, params)
            .into_iter()
            .filter(|p| self.params.wants(&p.name) && self.sent.get(&p.name) != p.value.as_ref())
            .collect();
        if changed.is_empty() {
            return true;
        }
        for p in &changed {
            if let Some(value) = &p.value {
                self.sent.insert(p.name.clone(), value.clone());
            }
        }
        self.say(&ServerMessage::ParameterValues {
            parameters: changed,
            id: None,
        })
        .await
    }
}

/// The two channels of session `id`.
fn channels_of(id: &str, particles: u32) -> [Channel; 2] {
    [
        Channel {
            id: particles,
            topic: format!("/sessions/{id}/particles"),
            encoding: pbf_record::pointcloud::MESSAGE_ENCODING,
            schema_name: pbf_record::pointcloud::SCHEMA_NAME,
            schema: base64::engine::general_purpose::STANDARD
                .encode(pbf_record::pointcloud::DESCRIPTOR),
            schema_encoding: pbf_record::pointcloud::SCHEMA_ENCODING,
        },
        Channel {
            id: particles + 1,
            topic: format!("/sessions/{id}/stats"),
            encoding: "json",
            schema_name: "pbf.StepStats",
            schema: pbf_record::STATS_SCHEMA.to_string(),
            schema_encoding: "jsonschema",
        },
    ]
}

/// This run of the server, as `serverInfo.sessionId`: when it started, ms since the epoch.
fn server_run_id() -> String {
    static STARTED: std::sync::OnceLock<u128> = std::sync::OnceLock::new();
    STARTED
        .get_or_init(|| {
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_millis())
                .unwrap_or(0)
        })
        .to_string()
}

/// Hands every parameter change of `session` to the connection.
fn forward_params(session: &Session, notes: mpsc::Sender<Note>) -> JoinHandle<()> {
    let mut events = session.events.subscribe();
    let id = session.id.clone();
    tokio::spawn(async move {
        loop {
            match events.recv().await {
                Ok(Event::Params(params)) => {
                    let value = serde_json::to_value(params).unwrap_or_default();
                    if notes.send(Note::Params(id.clone(), value)).await.is_err() {
                        return;
                    }
                }
                Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            }
        }
    })
}

/// A particles subscription: the latest cloud of the session, whenever it changes; ends when
/// the session does.
async fn send_clouds(
    session: Arc<Session>,
    subscription: u32,
    sink: Sink,
    notes: mpsc::Sender<Note>,
) {
    let mut clouds = session.frames.subscribe_cloud();
    clouds.mark_changed();
    let mut deleted = session.deleted.subscribe();
    drop(session);
    loop {
        tokio::select! {
            changed = clouds.changed() => if changed.is_err() { return },
            _ = deleted.wait_for(|d| *d) => return,
        }
        let cloud = clouds.borrow_and_update().clone();
        if cloud.bytes.is_empty() {
            continue;
        }
        let data = message_data(subscription, cloud.time_ns, &cloud.bytes);
        if !send(&sink, Message::Binary(data.into())).await {
            let _ = notes.send(Note::Dead).await;
            return;
        }
    }
}

/// A stats subscription: the session's statistics at most 10 times a second, when its step
/// advanced.
async fn send_stats(
    session: Arc<Session>,
    subscription: u32,
    sink: Sink,
    notes: mpsc::Sender<Note>,
) {
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut deleted = session.deleted.subscribe();
    let mut last = None;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = deleted.wait_for(|d| *d) => return,
        }
        let snapshot = session.snapshot();
        if last == Some(snapshot.stats.step) {
            continue;
        }
        last = Some(snapshot.stats.step);
        let time_ns = pbf_record::writer::time_ns(snapshot.stats.time);
        let json = serde_json::to_vec(&snapshot.stats).unwrap_or_default();
        if !send(
            &sink,
            Message::Binary(message_data(subscription, time_ns, &json).into()),
        )
        .await
        {
            let _ = notes.send(Note::Dead).await;
            return;
        }
    }
}
